"""The scripts in examples/ run as a user would run them, and say what they promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize(
    "script,expect",
    [
        ("calibrate_and_detect.py", ["alarm: True", "leak_estimate.png"]),
        ("small_sweep.py", ["leakage", "sweep_delay.png"]),
        ("replay_controllers.py", ["shadow ftc", "twin   pid", "twin_traces.parquet"]),
    ],
)
def test_example_runs(script, expect, tmp_path):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), str(tmp_path / "out")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    for word in expect:
        assert word in proc.stdout, proc.stdout
    assert any((tmp_path / "out").iterdir())
