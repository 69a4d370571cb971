"""A pipeline's duration is kept in one place: the first lines of the report it writes.

Hand-written durations next to a pipeline's command drifted (3 or 5 min for one measured at 295 s);
a test fails if one comes back to the README, docs/ or pipelines/README.md, and each committed
report that a pipeline writes states how long it took.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "pipelines" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: a pipeline's command and, on the same line, a duration (``7.5 min``, ``about 3 minutes``, ``295 s``)
HAND_TIMED = re.compile(r"pipelines[/.][\w./]+[^\n]*?\b\d+(\.\d+)?\s*(min|minutes|s|seconds)\b")


def test_the_check_finds_a_hand_written_duration():
    assert HAND_TIMED.search("python pipelines/robustness.py   # reports/robustness (about 3 minutes)")
    assert HAND_TIMED.search("python -m pipelines.robustness   # reports/robustness (about 3 minutes)")
    assert not HAND_TIMED.search("python -m pipelines.robustness   # reports/robustness (its header says)")


def test_no_page_writes_a_pipelines_duration_by_hand():
    found = [f"{p.name}: {m.group(0)}" for p in PAGES for m in HAND_TIMED.finditer(p.read_text(encoding="utf-8"))]
    assert found == []


def test_each_pipelines_report_states_how_long_it_took():
    for report in ("real-bench", "robustness", "diagnosis", "identification"):
        head = "\n".join((ROOT / "reports" / report / "README.md").read_text(encoding="utf-8").splitlines()[:6])
        assert re.search(r"\(\d+(\.\d+)? (s|min)\b", head), report
