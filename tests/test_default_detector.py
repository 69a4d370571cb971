"""The detector a calibration uses when none is asked for: auto where the logs allow its check.

The rule (fdtde.calibration.default_detector): auto from 0.25 h of healthy logs in two held-out
groups, the paper's threshold below that, and a sentence saying which and why, in the file and on
the terminal.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

import fdtde
from fdtde.calibration import default_detector as dd


def test_the_rule_needs_two_groups_and_a_quarter_hour():
    assert dd.default_detector(4, 0.3)[0] == "auto"
    name, why = dd.default_detector(1, 10.0)
    assert name == "threshold" and "1 log group" in why and "--detector auto" in why
    name, why = dd.default_detector(20, 0.17, what="log")
    assert name == "threshold" and "0.17 h" in why and "0.25 h" in why
    assert dd.default_detector(2, 0.25, what="day")[1].startswith("the default, auto: 2 held-out day groups")


def test_two_short_logs_get_the_papers_threshold_and_say_why(log_dir, tmp_path):
    cal = fdtde.calibrate([log_dir / "h1.mcap", log_dir / "h2.mcap"])
    assert cal.detector.name == "threshold"
    why = cal.validation["default"]
    assert why.startswith("the paper's threshold") and "0.25 h" in why
    cal.save(tmp_path / "cal.json")
    assert fdtde.load_calibration(tmp_path / "cal.json").validation["default"] == why


def test_where_the_logs_allow_the_check_the_default_is_autos_choice(log_dir, monkeypatch):
    # the rule lowered so that two 30 s logs pass it: the default must then be exactly auto's calibration
    monkeypatch.setattr(dd, "AUTO_MIN_HOURS", 0.01)
    logs = [log_dir / "h1.mcap", log_dir / "h2.mcap"]
    by_default = fdtde.calibrate(logs)
    explicit = fdtde.calibrate(logs, detector="auto")
    assert by_default.validation["default"].startswith("the default, auto")
    assert by_default.detector.name == explicit.detector.name
    assert by_default.mu == pytest.approx(explicit.mu, rel=1e-12)
    assert by_default.validation["selection"] == explicit.validation["selection"]


def test_the_command_prints_which_detector_and_why(log_dir, tmp_path):
    out = tmp_path / "cal.json"
    p = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "calibrate", str(log_dir / "h1.mcap"), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    line = next(x for x in p.stdout.splitlines() if x.startswith("detector:"))
    assert "the paper's threshold" in line and "1 log group" in line
