"""Every ``python`` code block of the README and of docs/*.md runs, so the documentation cannot drift.

The blocks of one page run in order in one namespace, in a scratch folder (what they write stays
there).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks(page: Path) -> list[str]:
    return BLOCK.findall(page.read_text(encoding="utf-8"))


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p)], ids=lambda p: p.name)
def test_code_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # a block about the real rig finds its recordings where the tests do (and skips itself without them)
    monkeypatch.setenv("FDTDE_REAL_EHA", os.environ.get("FDTDE_REAL_EHA") or str(ROOT.parent / "shared/data/real-eha"))
    namespace: dict = {"__name__": "__doc_block__"}
    for i, code in enumerate(_blocks(page)):
        exec(compile(code, f"{page.name}[block {i}]", "exec"), namespace)


def test_blocks_are_found():
    assert _blocks(ROOT / "README.md"), "the README's API tour is a python block"
