"""A calibration that proves itself on held-out groups of its healthy data (fdtde.calibration.validation).

Ground truth: on the bench-grade plant, the paper's |δ̂| threshold calibrated on multisine and sine
logs alarms on a pick-and-place log it never saw (its rest and breakaway transients), while the
CUSUM-normalized detector does not; every log is healthy, so every held-out alarm is a false one.
"""

from __future__ import annotations

import json

import numpy as np
import subprocess
import sys

import pytest

import fdtde
from fdtde.calibration.validation import AUTO_ORDER

PROFILES = [("multisine", 0), ("multisine", 1), ("sine", 2), ("pick-and-place", 3)]


@pytest.fixture(scope="module")
def logs():
    return [fdtde.simulate(preset="bench", duration_s=30, seed=i, profile=p, day=d) for i, (p, d) in enumerate(PROFILES)]


def test_held_out_groups_reveal_false_alarms_and_are_stored(logs, tmp_path):
    cal = fdtde.calibrate(logs, detector="threshold")
    v = cal.validation
    assert v["groups"] == 4 and v["group_by"] == "log" and not v["passed"]
    by_group = {f["group"]: f for f in v["folds"]}
    assert [f["alarms"] for f in v["folds"]][-1] > 0 and sum(f["alarms"] for f in v["folds"][:3]) == 0
    assert v["hours"] == pytest.approx(4 * 29.0 / 3600, rel=0.01)  # each log after its 1 s of settling
    assert v["alarms_per_hour"] == pytest.approx(v["alarms"] / v["hours"])
    assert len(by_group) == 4
    cal.save(tmp_path / "c.json")
    assert fdtde.load_calibration(tmp_path / "c.json").validation == json.loads(json.dumps(v))
    with pytest.raises(fdtde.CalibrationError, match="alarms on its own held-out data"):
        fdtde.calibrate(logs, detector="threshold", held_out_alarms="refuse")


def test_groups_follow_the_metadata_or_the_labels(logs):
    v = fdtde.calibrate(logs, detector="cusum", group_by="profile").validation
    assert v["group_by"] == "profile" and sorted(f["group"] for f in v["folds"]) == ["multisine", "pick-and-place", "sine"]
    assert [f["logs"] for f in v["folds"] if f["group"] == "multisine"] == [2]
    v = fdtde.calibrate(logs, detector="cusum", group_by=["a", "a", "b", "b"]).validation
    assert v["group_by"] == "given" and v["groups"] == 2
    one = fdtde.calibrate(logs, detector="cusum", group_by=["x"] * 4).validation
    assert one["groups"] == 0 and one["folds"] == []
    assert fdtde.calibrate(logs, detector="cusum", validate=False).validation == {}
    with pytest.raises(fdtde.UsageError, match="group label"):
        fdtde.calibrate(logs, group_by=["a", "b"])


def test_auto_picks_the_most_sensitive_detector_that_holds_and_says_why(logs):
    cal = fdtde.calibrate(logs, detector="auto")
    v = cal.validation
    assert [c["detector"] for c in v["candidates"]] == list(AUTO_ORDER)
    # every log is healthy: the pick is the first candidate (most sensitive) with no held-out alarm
    quiet = [c["detector"] for c in v["candidates"] if c["alarms"] == 0]
    louder = [c["detector"] for c in v["candidates"][: AUTO_ORDER.index(quiet[0])]]
    assert cal.detector.name == quiet[0] and v["passed"]
    assert v["selection"].startswith(f"{quiet[0]}: the most sensitive detector with no false alarm")
    if louder:  # here (30 s logs) cusum-leak, first in the order, alarms on the sine and pick-and-place held out
        assert v["selection"].endswith("more sensitive ones alarmed: " + ", ".join(louder))
    threshold = next(c for c in v["candidates"] if c["detector"] == "threshold")
    assert not threshold["passed"]  # the same record as its own calibration's


def test_cli_prints_the_check_marks_and_refuses(logs, tmp_path):
    from fdtde.io.mcap.writer import write_run

    paths = [str(tmp_path / f"h{i}.mcap") for i in range(len(logs))]
    for r, p in zip(logs, paths):
        write_run(r, p)
    out = tmp_path / "c.json"
    p = subprocess.run([sys.executable, "-m", "fdtde.cli", "calibrate", *paths, "-o", str(out)],
                       capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "held-out check (4 log groups" in p.stdout and "WARNING: this calibration ALARMS ON ITS OWN HELD-OUT DATA" in p.stdout
    assert json.loads(out.read_text())["validation"]["passed"] is False
    out.unlink()
    p = subprocess.run([sys.executable, "-m", "fdtde.cli", "calibrate", *paths, "-o", str(out),
                        "--held-out-alarms", "refuse"], capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 4 and "alarms on its own held-out data" in p.stderr and p.stderr.count("\n") == 1
    assert not out.exists()
    p = subprocess.run([sys.executable, "-m", "fdtde.cli", "calibrate", *paths, "-o", str(out), "--detector", "auto",
                        "--group", "profile"], capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 0, p.stderr
    picked = json.loads(out.read_text())["detector"]["name"]
    assert f"detector auto: {picked}" in p.stdout and "profile groups" in p.stdout


def test_the_studies_selection_on_residuals_is_calibrates_auto(logs):
    """The robustness and diagnosis studies pick with the residuals they hold: the same choice as calibrate."""
    from fdtde.calibration.fitting import select_on_residuals
    from fdtde.calibration.result import CalibrationSettings
    from fdtde.estimation.residual import compute_residual

    labels = [p for p, _ in PROFILES]
    res = [compute_residual(r) for r in logs]
    name, v = select_on_residuals(res, labels, CalibrationSettings(), what="profile")
    cal = fdtde.calibrate(logs, detector="auto", group_by="profile")
    assert name == cal.detector.name and v["alarms"] == cal.validation["alarms"]
    assert [c["alarms"] for c in v["candidates"]] == [c["alarms"] for c in cal.validation["candidates"]]


def test_a_target_rate_is_judged_by_a_poisson_test_on_the_held_out_hours():
    from fdtde.calibration.validation import Fold, Validation, poisson_tail

    assert poisson_tail(0, 3.0) == 1.0
    assert poisson_tail(1, 0.1) == pytest.approx(1 - np.exp(-0.1))
    assert poisson_tail(4, 0.1) == pytest.approx(1 - np.exp(-0.1) * (1 + 0.1 + 0.005 + 0.1**3 / 6), rel=1e-9)
    one = Validation("x", "day", (Fold("d0", 1, 0.5, 1, 0), Fold("d1", 1, 0.5, 0, 0)))
    four = Validation("x", "day", (Fold("d0", 1, 0.5, 4, 0), Fold("d1", 1, 0.5, 0, 0)))
    assert one.meets(0.1) and not one.meets(None) and not one.passed  # 1 in 1 h: consistent with 0.1/h
    assert not four.meets(0.1) and four.p_value(0.1) < 1e-5
    assert Validation("x", "day", (Fold("d0", 1, 100.0, 4, 0),)).meets(0.1)  # 4 in 100 h: fine


def test_a_rate_is_vouched_for_by_its_upper_bound_and_folds_can_hold_out_a_day_and_a_profile():
    from types import SimpleNamespace

    from fdtde._util.folds import unseen
    from fdtde.calibration.validation import Fold, Validation, group_labels

    none = Validation("x", "day", (Fold("d0", 1, 0.2, 0, 0),))
    assert none.upper_bound_per_hour() == pytest.approx(-np.log(0.05) / 0.2, rel=1e-9)  # about 3/h: 15 per hour
    assert none.meets(0.1) and none.upper_bound_per_hour() > 0.1  # consistent with 0.1/h, yet not vouched for
    assert Validation("x", "day", (Fold("d0", 1, 100.0, 0, 0),)).upper_bound_per_hour() < 0.1
    recs = [
        SimpleNamespace(path=f"l{i}", log=SimpleNamespace(metadata={"day": d, "reference": {"type": p}}))
        for i, (d, p) in enumerate([(0, "sine"), (0, "pnp"), (1, "sine"), (1, "pnp")])
    ]
    labels, what = group_labels(recs, "day+profile")
    assert labels == ["0|sine", "0|pnp", "1|sine", "1|pnp"] and what == "day+profile"
    # the fold of day 0's sine is trained on day 1's pick-and-place only: its day and profile both unseen
    assert [lab for lab in labels if unseen(lab, "0|sine")] == ["1|pnp"]
    assert unseen("0", "1") and not unseen("0", "0")
