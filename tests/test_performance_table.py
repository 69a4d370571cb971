"""docs/performance.md's table is what the benchmarks wrote: the render of tests/benchmarks/results.json,
each row recorded by the benchmark it names."""

from __future__ import annotations

import re
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent / "benchmarks"
sys.path.insert(0, str(BENCH))

import perf  # noqa: E402


def test_the_page_is_the_render_of_the_results():
    page = perf.PAGE.read_text(encoding="utf-8")
    table = page.split(perf.BEGIN, 1)[1].split(perf.END, 1)[0].strip()
    assert table == perf.render().strip(), (
        "docs/performance.md's table was edited by hand: run python tests/benchmarks/perf.py"
    )


def test_every_benchmarked_row_is_recorded_by_its_benchmark():
    doc = perf.load()
    ids = [r["id"] for r in doc["rows"]]
    assert len(ids) == len(set(ids))
    missing = []
    for r in doc["rows"]:
        files = re.findall(r"`(test_\w+\.py)`", r["benchmark"])
        if not files:  # measured by hand, by CI or by the suite: said in the row
            continue
        sources = "".join((BENCH / f).read_text(encoding="utf-8") for f in files)
        if f'"{r["id"]}"' not in sources:
            missing.append(f"{r['id']} ({', '.join(files)})")
    assert missing == [], "rows no benchmark records (perf.record(id, ...)): " + ", ".join(missing)


def test_record_refuses_an_unknown_row_and_writes_only_when_asked(monkeypatch, tmp_path, capsys):
    import json
    import shutil

    import pytest

    results, page = tmp_path / "results.json", tmp_path / "performance.md"
    shutil.copy(perf.RESULTS, results)
    shutil.copy(perf.PAGE, page)
    monkeypatch.setattr(perf, "RESULTS", results)
    monkeypatch.setattr(perf, "PAGE", page)
    with pytest.raises(KeyError, match="no row 'nope'"):
        perf.record("nope", "1 s", True)
    monkeypatch.delenv("FDTDE_RECORD_PERF", raising=False)
    perf.record("help", "0.01 s", True)
    assert "[perf] help: 0.01 s" in capsys.readouterr().err
    assert json.loads(results.read_text()) == json.loads(perf.RESULTS.read_text())  # printed, not written
    monkeypatch.setenv("FDTDE_RECORD_PERF", "1")
    perf.record("help", "0.01 s", False)
    row = next(r for r in json.loads(results.read_text())["rows"] if r["id"] == "help")
    assert row["measured"] == "0.01 s" and row["met"] == "no"
    assert "| `fdtde --help` | `test_startup.py` | ≤ 0.3 s | 0.01 s | no |" in page.read_text()
