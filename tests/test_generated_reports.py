"""No generated report carries template text (an unrendered ``{...}`` placeholder)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: an f-string placeholder left unrendered: {name}, {name['key'][1]}, {name:.3f}, {a.b}
PLACEHOLDER = re.compile(r"\{[A-Za-z_][\w.]*(\[[^\]\n]*\])*(![rsa])?(:[^{}\n]*)?\}")


def _text_of(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    return re.sub(r"<style>.*?</style>", "", text, flags=re.S) if path.suffix == ".html" else text


def placeholders(folder: Path) -> list[str]:
    out = []
    for p in sorted(folder.rglob("*")):
        if p.suffix in (".md", ".html") and p.is_file():
            out += [f"{p.relative_to(folder)}: {m.group(0)}" for m in PLACEHOLDER.finditer(_text_of(p))]
    return out


def test_the_check_finds_a_placeholder(tmp_path):
    (tmp_path / "README.md").write_text("the same leak costs {ab['bctde-notde'][1]} mm\n")
    (tmp_path / "index.html").write_text("<style>body{font:15px}</style><p>{mu:.3f}</p>")
    assert placeholders(tmp_path) == ["README.md: {ab['bctde-notde'][1]}", "index.html: {mu:.3f}"]


@pytest.mark.parametrize("folder", ["reproduction", "sweeps", "nightly", "robustness", "diagnosis", "identification"])
def test_committed_reports_have_no_template_text(folder):
    assert (ROOT / "reports" / folder).is_dir()
    assert placeholders(ROOT / "reports" / folder) == []


def test_a_freshly_generated_reproduction_has_no_template_text(tmp_path):
    from fdtde.paper.reproduce import run_reproduction

    run_reproduction(tmp_path, n_seeds=2, n_small_seeds=1)
    text = (tmp_path / "README.md").read_text()
    assert "## Summary" in text and "bctde-notde, against" in text
    assert placeholders(tmp_path) == []


def test_the_demo_summary_has_no_template_text(tmp_path):
    from fdtde.paper.demo import run_demo

    run_demo(tmp_path)
    assert placeholders(tmp_path) == []
