"""The model-fit figure (fdtde.estimation.modelfit): measured, stored, refused below its floor, reported per log.

Ground truth: a log simulated with a preset's own model is explained by it (R² near 1); a
pump-controlled actuator is not explained by the paper's valve model (R² far below 0), and
calibrate refuses it with exit 4; the figure does not depend on how the log is cut into chunks.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import fdtde
from fdtde.estimation.modelfit import FLOOR, ModelFit, model_fit
from fdtde.io.chunks import chunks_of
from fdtde.model.presets import load_preset, preset_from_dict

from tests.test_pump import RIG


@pytest.fixture(scope="module")
def pump():
    return preset_from_dict(RIG, source="test pump rig")


@pytest.fixture(scope="module")
def pump_runs(pump):
    return [
        fdtde.simulate(preset=pump, controller="pid", profile=prof, duration_s=20, seed=i)
        for i, prof in enumerate(("trapezoid", "pick-and-place"))
    ]


def test_a_log_of_its_own_model_is_explained_and_a_foreign_one_is_not(pump, pump_runs):
    paper = load_preset("paper")
    own = fdtde.simulate(preset=paper, duration_s=10, seed=0)
    assert model_fit([own], paper.plant).r2 > 0.99
    fit = model_fit([pump_runs[0]], pump.plant)
    assert fit.r2 > 0.95 and fit.windows == 38  # (20 s − 1 s settling) / 0.5 s
    assert model_fit([pump_runs[0]], paper.plant).r2 < -100.0  # a valve at 16 MPa cannot pass these flows


def test_the_figure_does_not_depend_on_the_chunks(pump, pump_runs):
    run = pump_runs[1]
    whole = model_fit([run], pump.plant)
    for n in (777, 4096):
        cut = model_fit(chunks_of(run, n), pump.plant)
        assert cut.windows == whole.windows and cut.r2 == pytest.approx(whole.r2, rel=1e-9)
    pooled = ModelFit.pooled([model_fit([r], pump.plant) for r in pump_runs])
    assert pooled.windows == 76 and min(
        model_fit([r], pump.plant).r2 for r in pump_runs
    ) <= pooled.r2 <= max(model_fit([r], pump.plant).r2 for r in pump_runs)


def test_calibrate_refuses_a_model_that_does_not_describe_the_logs(pump, pump_runs):
    with pytest.raises(fdtde.CalibrationError, match=r"preset 'paper' does not describe these logs.*fdtde identify"):
        fdtde.calibrate(pump_runs, preset="paper")
    cal = fdtde.calibrate(pump_runs, preset="paper", min_model_fit=None)  # measured, not refused
    assert cal.model_fit["r2"] < -100 and cal.model_fit["floor"] is None
    good = fdtde.calibrate(pump_runs, preset=pump)
    assert good.model_fit["r2"] > FLOOR and len(good.model_fit["per_log"]) == 2


def test_detect_reports_the_figure_and_marks_a_log_the_model_describes_much_worse(pump, pump_runs, tmp_path):
    cal = fdtde.calibrate(pump_runs, preset=pump)
    cal.save(tmp_path / "c.json")
    back = fdtde.load_calibration(tmp_path / "c.json")
    assert back.model_fit == json.loads(json.dumps(cal.model_fit))
    same = back.evaluate(fdtde.simulate(preset=pump, controller="pid", profile="trapezoid", duration_s=20, seed=7))
    assert same.model_fit["r2"] > 0.9 and not same.model_fit["worse_than_calibration"]
    from dataclasses import replace

    other = replace(pump, plant=pump.plant.replace(h_a=2.0 * pump.plant.h_a))  # a pump twice the displacement
    drift = fdtde.simulate(preset=other, controller="pid", profile="trapezoid", duration_s=20, seed=8)
    det = back.evaluate(drift)
    assert det.model_fit["worse_than_calibration"] and det.model_fit["r2"] < same.model_fit["r2"]
    assert det.to_dict()["model_fit"]["calibration_r2"] == pytest.approx(cal.model_fit["r2"])


def test_cli_calibrate_exits_4_with_one_line_and_writes_nothing(pump_runs, tmp_path):
    from fdtde.io.mcap.writer import write_run

    logs = [str(tmp_path / f"pump{i}.mcap") for i in range(2)]
    for r, log in zip(pump_runs, logs):
        write_run(r, log)
    out = tmp_path / "c.json"
    p = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "calibrate", *logs, "--preset", "paper", "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 4, p.stderr
    assert p.stderr.count("\n") == 1 and "does not describe these logs" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()
    p = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "calibrate", *logs, "--preset", "paper", "--min-model-fit", "off",
         "-o", str(out), "--json"],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["model_fit"]["r2"] < -100
    assert np.isfinite(json.loads(out.read_text())["model_fit"]["r2"])


def test_calibrate_refuses_a_healthy_log_whose_loop_is_in_a_limit_cycle(tmp_path):
    """Ground truth: the bench under the FTC on a warm day (day 0, +9.1 K), its SOED at L = 1 (below
    pick-and-place's jerk: docs/estimation.md), falls into a ±10 V limit cycle at the profile's holds (from
    20 s: 47 % of 60 s at the limit); at the preset's L = 2, and on day 1 (0 K), it tracks (0 %).
    Refused with one line, whatever the model-fit floor; the tracking run calibrates."""
    from fdtde.io.mcap.writer import write_run

    hunting = fdtde.simulate(
        preset="bench", profile="pick-and-place", duration_s=60.0, day=0, estimator={"lipschitz": 1.0}
    )
    held = fdtde.simulate(preset="bench", profile="pick-and-place", duration_s=60.0, day=0)
    assert model_fit([held], load_preset("bench").plant).saturated_share == 0.0
    tracking = fdtde.simulate(preset="bench", profile="pick-and-place", duration_s=60.0, day=1)
    fit = model_fit([hunting], load_preset("bench").plant)
    assert fit.saturated_share > 0.3 and model_fit([tracking], load_preset("bench").plant).saturated_share == 0.0
    with pytest.raises(fdtde.CalibrationError, match=r"at the limit .* in \d+% of the samples"):
        fdtde.calibrate([hunting], validate=False, min_model_fit=None)
    assert fdtde.calibrate([tracking], validate=False).mu > 0
    log = tmp_path / "hunting.mcap"
    write_run(hunting, log)
    p = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "calibrate", str(log), "--no-validate", "-o", str(tmp_path / "c.json")],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 4 and p.stderr.count("\n") == 1 and "limit cycle" in p.stderr, p.stderr
    assert not (tmp_path / "c.json").exists()


def test_the_studies_name_the_logs_calibrate_refuses():
    """limit_cycles (the robustness and diagnosis studies) applies calibrate's rule to residuals in memory:
    the warm day's limit cycle is named, the tracking day is not."""
    from fdtde.estimation.modelfit import limit_cycles
    from fdtde.estimation.modelfit import MAX_AT_LIMIT, share_at_limit
    from fdtde.estimation.residual import compute_residual

    runs = [
        fdtde.simulate(preset="bench", profile="pick-and-place", duration_s=60.0, day=d, estimator={"lipschitz": 1.0})
        for d in (0, 1)
    ]
    res = [compute_residual(r) for r in runs]
    assert share_at_limit(res[0], 10.0) == pytest.approx(share_at_limit(runs[0], 10.0))
    assert share_at_limit(res[0], 10.0) > MAX_AT_LIMIT and share_at_limit(res[1], 10.0) == 0.0
    cyc = limit_cycles(res, ["day 0", "day 1"])
    assert [c["group"] for c in cyc] == ["day 0"] and cyc[0]["share_at_limit"] > 0.3
