"""The performance table's one source: ``results.json`` (a row per target), written by the benchmarks.

A benchmark calls :func:`record` with the row's id and what it measured; with ``FDTDE_RECORD_PERF=1``
in the environment the row's ``measured`` and ``met`` cells are replaced (atomically) and the table in
docs/performance.md is rendered again (:func:`write_table`); without it the figure is only printed, so
a benchmark run on another machine changes nothing. A row's ``note`` (why a target is not met, from
its profile) is kept: a benchmark measures, a person explains. ``python tests/benchmarks/perf.py``
renders the table from the file; tests/test_performance_table.py checks that the page is that render.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results.json"
PAGE = HERE.parents[1] / "docs" / "performance.md"
BEGIN, END = "<!-- table: tests/benchmarks/results.json -->", "<!-- end of table -->"


def load() -> dict:
    """The rows (``id, what, benchmark, target, measured, met, note``) and the machine they were measured on."""
    return json.loads(RESULTS.read_text(encoding="utf-8"))


def seconds(benchmark) -> tuple[float, float, str]:
    """A pytest-benchmark's fastest and slowest round [s], and them as text ("4.6-5.4 s")."""
    lo, hi = float(benchmark.stats.stats.min), float(benchmark.stats.stats.max)
    return lo, hi, (f"{lo:.3g} s" if f"{lo:.2g}" == f"{hi:.2g}" else f"{lo:.3g}-{hi:.3g} s")


def record(row: str, measured: str, met: bool | str, *, part: str | None = None) -> None:
    """What a benchmark measured for ``row``: printed, and written to the table with ``FDTDE_RECORD_PERF=1``.

    Parameters
    ----------
    row : str
        The row's id in results.json (an unknown id is an error: the row is defined there first).
    measured : str
        The figure, with its unit ("4.9 s", "3.38 M samples/s, 0.48 GiB").
    met : bool or str
        Whether the target is met ("mostly" where a range straddles it).
    part : str, optional
        One case of a parametrized benchmark (a format, a detector): the row shows every case's
        figure, and is met when every case is.
    """
    doc = load()
    rows = {r["id"]: r for r in doc["rows"]}
    if row not in rows:
        raise KeyError(f"no row {row!r} in {RESULTS.name}: define it there (what, benchmark, target) first")
    met_text = met if isinstance(met, str) else ("yes" if met else "no")
    print(f"\n[perf] {row}: {measured} (target {rows[row]['target']}: {met_text})", file=sys.stderr)
    if os.environ.get("FDTDE_RECORD_PERF") != "1":
        return
    r = rows[row]
    if part is None:
        r.update(measured=measured, met=met_text)
    else:
        r.setdefault("parts", {})[part] = {"measured": measured, "met": met_text}
        mets = {v["met"] for v in r["parts"].values()}
        r["measured"] = ", ".join(f"{k}: {v['measured']}" for k, v in r["parts"].items())
        r["met"] = mets.pop() if len(mets) == 1 else "mostly"
    tmp = RESULTS.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    tmp.replace(RESULTS)
    write_table()


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render(doc: dict | None = None) -> str:
    """The Markdown table of the rows (a row's note follows its figure)."""
    doc = doc or load()
    out = [
        f"Measured on {doc['machine']}.",
        "",
        "| what | benchmark | target | measured | met |",
        "|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        measured = r["measured"] + (f": {r['note']}" if r.get("note") else "")
        out.append(
            "| " + " | ".join(_cell(x) for x in (r["what"], r["benchmark"], r["target"], measured, r["met"])) + " |"
        )
    return "\n".join(out)


def write_table() -> None:
    """Put :func:`render` between the page's markers (written to a temporary file, then renamed)."""
    page = PAGE.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
    if not pattern.search(page):
        raise ValueError(f"{PAGE}: no {BEGIN} ... {END} markers")
    new = pattern.sub(lambda _m: BEGIN + "\n" + render() + "\n" + END, page)
    tmp = PAGE.with_suffix(".md.tmp")
    tmp.write_text(new, encoding="utf-8")
    tmp.replace(PAGE)


if __name__ == "__main__":
    write_table()
    print(f"wrote the table of {PAGE}")
