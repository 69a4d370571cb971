"""Package-level checks: shipped data, docstrings on the public API, error family."""

from __future__ import annotations

import pytest

import fdtde
from fdtde._util.shipped import sample_logs
from fdtde._util.errors import CalibrationError, FdtdeError, InputError, UsageError


def test_error_family_and_exit_codes():
    assert issubclass(InputError, FdtdeError) and InputError.exit_code == 3
    assert UsageError.exit_code == 2 and CalibrationError.exit_code == 4
    e = InputError("bad thing", path="x.mcap")
    assert str(e) == "x.mcap: bad thing"


def test_shipped_samples_calibrate_and_detect(tmp_path):
    logs = sample_logs()
    assert set(logs) == {"healthy-1", "healthy-2", "leak-5e-8"}
    cal = fdtde.calibrate([logs["healthy-1"], logs["healthy-2"]])
    assert fdtde.evaluate(logs["leak-5e-8"], cal).alarm is True
    with pytest.raises(CalibrationError):
        fdtde.calibrate([logs["leak-5e-8"]])


def test_demo_writes_its_report(tmp_path):
    from fdtde.paper.demo import run_demo

    s = run_demo(tmp_path / "demo")
    for f in (
        "summary.md",
        "fig3_residual.png",
        "fig_tracking.png",
        "results.json",
        "calibration.json",
        "calibration-leakage.json",
    ):
        assert (tmp_path / "demo" / f).stat().st_size > 100
    assert s["results"]["healthy-3"]["alarm"] is False and s["results"]["leak-5e-8"]["alarm"] is True
    leak = s["leakage"]["results"]["leak-2.5e-8"]
    assert leak["alarm"] is True and leak["detection_delay_s"] < 0.5
    assert abs(leak["ct_hat"] - 2.5e-8) < 0.3e-8


def test_every_file_the_readme_and_docs_link_to_is_in_the_repository():
    """A link to a report or page that is not committed (reports/ is git-ignored but for the
    reference reports) is a broken front door on a clean clone; CI runs this on one."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    missing = []
    for page in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(((?:\.\./)?(?:reports|docs|examples|pipelines)/[^)#\s]+)", page.read_text()):
            path = (page.parent / target).resolve() if target.startswith("..") or page.parent != root else root / target
            if not path.exists():
                missing.append(f"{page.relative_to(root)} -> {target}")
    assert not missing, missing


def test_import_has_no_side_effects():
    """``import fdtde`` (and its plotting modules) sets no environment variable and no backend."""
    import subprocess
    import sys

    code = (
        "import os, sys; before = dict(os.environ); import fdtde, fdtde.api, fdtde.report.figures, "
        "fdtde.sweeps.output; assert dict(os.environ) == before, 'environment changed'; "
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_top_level_names_are_the_api():
    import fdtde
    import fdtde.api

    assert set(fdtde.__all__) == set(fdtde._OWN) | set(fdtde.api.__all__)
    for name in fdtde.api.__all__:
        assert getattr(fdtde, name) is getattr(fdtde.api, name)
