"""The calibration's operating envelope: recorded, reported, and alarms outside it marked as such."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fdtde.calibration import CalibrationSettings, calibrate_residuals, load_calibration
from fdtde.detect import ThresholdDetector, evaluate
from fdtde.calibration.envelope import learn_envelope
from fdtde.detect.conditions import Envelope
from fdtde.detect.conditions import outside
from fdtde.detect.stream import DetectionStream
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import Residual
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


def _res(paper, speed, dhat):
    t = np.arange(speed.size) * 0.005
    psi = np.column_stack([np.zeros_like(t), speed, np.zeros_like(t)])
    return Residual(
        time=t,
        psi=psi,
        delta_hat=np.asarray(dhat, float),
        estimator=ResidualEstimator(),
        model=paper,
        p_l=np.zeros_like(t),
    )


def test_the_envelope_holds_its_own_calibration_data(paper):
    est = ResidualEstimator()
    b = simulate(paper, make_scenario("healthy"), seeds=[1, 2], estimator=est)
    res = b.residuals(paper, est)
    env = learn_envelope(res)
    assert set(env.bounds()) == {"speed_m_s", "acceleration_m_s2", "load_pressure_pa", "command_v"}
    assert env.conditions == {"at_rest": 0.0, "breakaway": 0.0}  # the sine never rests
    assert 0.0126 < env.speed_m_s[1] < 0.016  # the sine's 12.6 mm/s, padded by 5 % of the span
    for r in res:
        assert outside(r, env)[r.time >= 1.0].mean() < 0.005
    faster = simulate(paper, make_scenario("healthy", profile="pick-and-place", profile_seed=1), seeds=[3])
    assert outside(faster.residuals(paper, est)[0], env).mean() > 0.01  # its accelerations are not in the sine's


def test_rest_and_breakaway_unseen_at_calibration_are_outside(paper):
    n = 2000
    speed = np.full(n, 0.005)
    speed[800:1000] = 0.0  # 1 s at rest from t = 4 s, then moving again
    res = _res(paper, speed, np.zeros(n))
    from fdtde.detect.conditions import BREAKAWAY_S, HOLD_S, conditions

    c = conditions(res)
    t = res.time
    assert not c["at_rest"][(t >= 4.0) & (t < 4.0 + HOLD_S - 0.01)].any()  # not yet a hold
    assert c["at_rest"][(t >= 4.0 + HOLD_S) & (t < 5.0)].all()
    assert c["breakaway"][(t >= 5.0) & (t < 5.0 + BREAKAWAY_S - 0.01)].all()
    assert not c["breakaway"][t >= 5.0 + BREAKAWAY_S + 0.01].any()
    env = Envelope.from_dict({"speed_m_s": [-0.01, 0.01], "conditions": {"at_rest": 0.0, "breakaway": 0.0}})
    mask = outside(res, env)
    assert mask[(t >= 4.0 + HOLD_S) & (t < 5.0 + BREAKAWAY_S - 0.01)].all() and not mask[t < 4.0].any()
    seen = Envelope.from_dict({"speed_m_s": [-0.01, 0.01], "conditions": {"at_rest": 0.05, "breakaway": 0.05}})
    assert not outside(res, seen).any()


def test_load_pressure_and_command_are_recorded_not_judged(paper):
    """A leak needs more flow for the same motion: an alarm where P_L or u leave the range is what a fault looks like."""
    n = 400
    res = _res(paper, np.full(n, 0.005), np.zeros(n))
    res.u = np.full(n, 5.0)
    env = Envelope.from_dict({"speed_m_s": [-0.01, 0.01], "command_v": [-1.0, 1.0], "load_pressure_pa": [1e6, 2e6]})
    assert not outside(res, env).any()


def test_alarms_raised_outside_the_envelope_are_marked(paper):
    n = 2000
    speed = np.full(n, 0.005)
    speed[1200:1300] = 0.05  # the log leaves the envelope here
    dhat = np.zeros(n)
    dhat[600:610] = 100.0  # an alarm inside the envelope
    dhat[1250:1260] = 100.0  # and one outside
    env = Envelope(speed_m_s=(-0.01, 0.01))
    d = evaluate(_res(paper, speed, dhat), ThresholdDetector(), 50.0, envelope=env)
    assert d.alarms == 2
    np.testing.assert_array_equal(d.alarm_outside_calibration, [False, True])
    doc = d.to_dict()
    assert doc["alarms_outside_calibration"] == 1 and doc["outside_envelope_fraction"] == pytest.approx(0.05)
    none = evaluate(_res(paper, speed, dhat), ThresholdDetector(), 50.0)
    assert none.to_dict()["outside_envelope_fraction"] is None and none.to_dict()["alarms_outside_calibration"] == 0


@pytest.mark.parametrize("cut", [100, 47, 46, 50, 54, 7])
def test_alarms_outside_looks_near_each_start_across_chunks(paper, cut):
    # outside at t = 5.0 s only; alarms start at 1.0, 4.6, 5.4 and 6.0 s: the two within 0.5 s are
    # marked, whichever chunk boundary falls between the alarm and the outside sample
    speed = np.zeros(100)
    speed[50] = 1.0
    dhat = np.zeros(100)
    dhat[[10, 46, 54, 60]] = 10.0
    res = _res(paper, speed, dhat)
    res.time = np.arange(100) * 0.1
    stream = DetectionStream(
        ThresholdDetector(), 5.0, settle_s=0.0, envelope=Envelope(speed_m_s=(-0.5, 0.5)), rearm_s=0.0
    )
    for a in range(0, 100, cut):
        sl = slice(a, a + cut)
        stream.push(
            Residual(
                time=res.time[sl],
                psi=res.psi[sl],
                delta_hat=res.delta_hat[sl],
                estimator=res.estimator,
                model=paper,
                p_l=res.p_l[sl],
                dt=0.1,
            )
        )
    d = stream.result()
    np.testing.assert_allclose(d.alarm_events.times, [1.0, 4.6, 5.4, 6.0])
    np.testing.assert_array_equal(d.alarm_outside_calibration, [False, True, True, False])


def test_the_envelope_travels_in_the_calibration_file(log_dir, tmp_path):
    cal = tmp_path / "c.json"
    assert (
        subprocess.run(
            [sys.executable, "-m", "fdtde.cli", "calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "-o", cal],
            capture_output=True,
        ).returncode
        == 0
    )
    env = json.loads(cal.read_text())["envelope"]
    assert load_calibration(cal).envelope.to_dict() == env and env["load_pressure_pa"][1] > 5e6
    old = json.loads(cal.read_text())
    del old["envelope"]  # files of earlier versions still load
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert load_calibration(tmp_path / "old.json").envelope is None


def test_calibrate_records_the_envelope(paper):
    est = ResidualEstimator()
    b = simulate(paper, make_scenario("healthy"), seeds=[1, 2], estimator=est)
    cal = calibrate_residuals(b.residuals(paper, est), [], CalibrationSettings())
    assert cal.envelope is not None and cal.to_dict()["envelope"] == cal.envelope.to_dict()
