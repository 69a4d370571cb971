"""``fdtde report``: a self-contained folder, escaped text, and a headless-Chromium check."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fdtde.report.html import Section, write_report


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def report(tmp_path_factory, log_dir):
    d = tmp_path_factory.mktemp("report")
    cal = d / "cal.json"
    assert _cli("calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "-o", cal).returncode == 0
    files = []
    for name in ("h3", "leak5"):
        p = d / f"detect-{name}.json"
        p.write_text(_cli("detect", log_dir / f"{name}.mcap", "--calibration", cal, "--json").stdout)
        files.append(p)
    p = d / "compare.json"
    p.write_text(_cli("compare", "--scenario", "2", "--json").stdout)
    files.append(p)
    p = d / "replay.json"
    p.write_text(_cli("replay", log_dir / "leak5.mcap", "--mode", "twin", "--controllers", "pid,ftc", "--json").stdout)
    files.append(p)
    files.append(Path(__file__).resolve().parents[1] / "reports" / "sweeps" / "sweep.json")
    out = d / "out"
    proc = _cli("report", *files, "-o", out, "--title", "Night <b>of</b> tests")
    assert proc.returncode == 0, proc.stderr
    return out


def test_folder_is_self_contained(report):
    html = (report / "index.html").read_text()
    for ext in ("http://", "https://", "<script", "@import", "<link"):
        assert ext not in html
    for name in (
        "detect_peaks.png",
        "compare_index1.png",
        "replay_effort.png",
        "sweep_delay.png",
        "detect.csv",
        "summary.md",
    ):
        assert (report / name).stat().st_size > 100
    assert "&lt;b&gt;of&lt;/b&gt;" in html and "<b>of</b>" not in html  # the title was escaped
    assert sum(p.stat().st_size for p in report.iterdir()) < 5_000_000


def test_text_from_logs_is_escaped(tmp_path):
    out = write_report(
        tmp_path / "r",
        "t",
        [Section("<img src=x onerror=alert(1)>", "a & b", ["<th>"], [["<script>alert(1)</script>"]])],
    )
    html = (out / "index.html").read_text()
    assert "<script>alert" not in html and "&lt;script&gt;" in html and "onerror=alert(1)>" not in html


def test_bad_result_files_fail_cleanly(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"hello": 1}')
    proc = _cli("report", bad, "-o", tmp_path / "r")
    assert proc.returncode == 3 and "not a result of" in proc.stderr and not (tmp_path / "r").exists()


def _browser():
    node, chromium = shutil.which("node"), shutil.which("chromium")
    module = os.environ.get("PLAYWRIGHT_CORE")
    if not (node and chromium and module):
        pytest.skip("headless Chromium check needs node, Debian's chromium and PLAYWRIGHT_CORE (set by .ci/run)")
    return node


def test_report_renders_in_headless_chromium(report):
    node = _browser()
    proc = subprocess.run(
        [node, str(Path(__file__).with_name("browser_check.cjs")), (report / "index.html").as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    )
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"report loaded in {result['load_ms']} ms")
    assert result["errors"] == []
    assert result["images"] and all(ok for _, ok in result["images"]), result["images"]
