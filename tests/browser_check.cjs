// Render a report in headless Chromium (Debian's package) and report console errors,
// failed requests and images that did not load, as one JSON line.
const { chromium } = require(process.env.PLAYWRIGHT_CORE || "playwright-core");
(async () => {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-sync",
           "--disable-background-networking", "--disable-component-update"],
  });
  const page = await browser.newPage();
  const errors = [];
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("requestfailed", (r) => errors.push("request failed: " + r.url()));
  const t0 = Date.now();
  await page.goto(process.argv[2], { waitUntil: "load" });
  const loadMs = Date.now() - t0;
  const images = await page.evaluate(() =>
    Array.from(document.images).map((i) => [i.getAttribute("src"), i.complete && i.naturalWidth > 0]));
  console.log(JSON.stringify({ errors, images, load_ms: loadMs }));
  await browser.close();
})().catch((e) => { console.log(JSON.stringify({ errors: [String(e)], images: [], load_ms: -1 })); });
