"""Lint, format, types and the API reference: the checks CI runs through the test command.

``ruff check`` and ``ruff format --check`` on ``fdtde/``, ``mypy`` (settings in pyproject.toml),
and the Sphinx reference built from the numpydoc docstrings with warnings as errors.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_ruff_lint_is_clean():
    proc = _run("ruff", "check", "fdtde")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ruff_format_is_clean():
    proc = _run("ruff", "format", "--check", "fdtde")
    assert proc.returncode == 0, "run `ruff format fdtde`:\n" + proc.stdout + proc.stderr


def test_mypy_is_clean():
    proc = _run("mypy")
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
def test_reference_builds_without_warnings(tmp_path):
    proc = _run("sphinx", "-W", "-q", "-b", "html", "docs/reference", str(tmp_path / "html"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    page = (tmp_path / "html" / "calibration.html").read_text(encoding="utf-8")
    assert "load_calibration" in page and "from_logs.calibrate" in page  # the reference holds the API
