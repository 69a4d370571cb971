"""What the commands print around their results: several logs at once, a closed pipe, a forced calibration."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import fdtde
from fdtde.cli.common import model_fit_text


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300
    )


@pytest.fixture(scope="module")
def calibration(log_dir):
    out = log_dir / "outputs-calibration.json"
    p = _cli("calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "--detector", "leakage", "-o", out)
    assert p.returncode == 0, p.stderr
    return out


def test_detect_and_diagnose_take_several_logs_a_table_and_a_json_list(calibration, log_dir):
    logs = [log_dir / "h3.mcap", log_dir / "leak5.mcap"]
    p = _cli("detect", *logs, "--calibration", calibration)
    assert p.returncode == 0, p.stderr
    table = p.stdout.strip().splitlines()[-3:]
    assert table[0].split()[:2] == ["log", "result"]
    assert "no alarm" in table[1] and "h3.mcap" in table[1] and "ALARM" in table[2] and "leak5.mcap" in table[2]
    p = _cli("detect", *logs, "--calibration", calibration, "--json")
    docs = json.loads(p.stdout)
    assert [d["alarm"] for d in docs] == [False, True] and docs[1]["input"].endswith("leak5.mcap")
    p = _cli("diagnose", *logs, "--calibration", calibration, "--json")
    docs = json.loads(p.stdout)
    assert docs[0]["diagnosis"] == "healthy" and docs[1]["diagnosis"] != "healthy"
    assert [d["path"] for d in docs] == [str(x) for x in logs]
    p = _cli("detect", *logs, "--calibration", calibration, "-o", log_dir / "x.csv")
    assert p.returncode == 2 and "one log" in p.stderr and p.stderr.count("\n") == 1


def test_a_closed_pipe_ends_quietly_with_141(calibration, log_dir):
    """`fdtde detect ... | head -1` once ended 'fdtde: error: Broken pipe', exit 1."""
    code = (
        "import os, sys\n"
        "r, w = os.pipe(); os.close(r); os.dup2(w, 1)\n"  # a reader that went away before the first byte
        "from fdtde.cli import main\n"
        f"sys.exit(main(['detect', {str(log_dir / 'leak5.mcap')!r}, '--calibration', {str(calibration)!r}, '--json']))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 141 and p.stderr == "", p.stderr


def test_a_calibration_forced_below_the_model_fit_floor_says_so_on_every_result(calibration, log_dir):
    cal = fdtde.load_calibration(calibration)
    det = cal.evaluate(log_dir / "h3.mcap")
    assert not det.model_fit["calibration_below_floor"] and "BELOW" not in model_fit_text(det.model_fit)
    cal.model_fit["r2"] = -5305.0  # what --min-model-fit off writes for a model that does not fit
    assert cal.below_model_fit_floor
    det = cal.evaluate(log_dir / "h3.mcap")
    assert det.model_fit["calibration_below_floor"]
    assert "THE CALIBRATION ITSELF IS BELOW THE MODEL-FIT FLOOR" in model_fit_text(det.model_fit)
    forced = log_dir / "forced.json"
    cal.save(forced)
    p = _cli("diagnose", log_dir / "h3.mcap", "--calibration", forced)
    assert "THE CALIBRATION ITSELF IS BELOW THE MODEL-FIT FLOOR" in p.stdout
