"""The README is the front door: short, the two commands, no dates, issue numbers or work history."""

from __future__ import annotations

import re
from pathlib import Path

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")


def test_the_readme_is_short_and_starts_with_the_two_commands():
    assert len(README.splitlines()) <= 130
    quick = README[README.index("## Quick start") :]
    block = quick[quick.index("```sh") + 5 : quick.index("```", quick.index("```sh") + 5)].strip().splitlines()
    assert len(block) == 2 and block[0].endswith("fdtde demo") and "pytest" in block[1]


def test_the_readme_carries_no_dates_issue_numbers_or_history():
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", README)
    assert not re.search(r"\bissue \d+", README, re.IGNORECASE)
    assert not re.search(r"\b(was|were) (filed|measured before)\b|\bthe commit before\b", README)
    assert max(len(line) for line in README.splitlines()) <= 240


def test_the_docs_carry_no_dates_or_issue_numbers():
    # a date of the data (the real rig's runs of 2024-10-18, its folder's name) is not history
    root = Path(__file__).resolve().parents[1]
    found = []
    for page in sorted((root / "docs").glob("*.md")):
        for i, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\b20\d\d-\d\d-\d\d\b", line.replace("2024-10-18", "")) or re.search(
                r"(?<!numba )\bissue[- ]\d+", line, re.IGNORECASE
            ):
                found.append(f"{page.name}:{i}")
    assert found == []
