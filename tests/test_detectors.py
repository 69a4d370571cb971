"""Invariants every detector must keep, run over every detector the factory knows (as ruptures does).

Ground truth: simulated runs of the paper preset (FTC, the paper's sensors): two healthy
calibration seeds, an unseen healthy seed, and an abrupt leak of C_t0 = 5e-8 at 6 s.
"""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.detect import DETECTORS, CusumDetector, evaluate, make_detector
from fdtde.calibration import CalibrationSettings, calibrate_residuals
from fdtde.detect.cusum import cusum
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


@pytest.fixture(scope="module")
def records(paper):
    est = ResidualEstimator()
    runs = [make_scenario("healthy")] * 3 + [make_scenario("leak-abrupt", ct0=5e-8)]
    b = simulate(paper, runs, seeds=[21, 22, 23, 24], estimator=est)
    res = b.residuals(paper, est)
    return {"calibration": res[:2], "healthy": res[2], "leak": res[3]}


@pytest.fixture(params=sorted(DETECTORS))
def fitted(request, records):
    det = make_detector(request.param)
    assert det.fit(records["calibration"]) is det  # fit returns the detector
    return det


def test_statistic_has_one_value_per_sample(fitted, records):
    for r in (records["healthy"], records["leak"]):
        sc = fitted.score(r)
        assert sc.statistic.shape == r.time.shape
        assert np.isfinite(sc.statistic).all()
        if sc.size is not None:
            assert sc.size.shape == sc.size_std.shape == r.time.shape and (sc.size_std > 0).all()


def test_parameters_round_trip_through_the_factory(fitted, records):
    again = make_detector(fitted.name, fitted.params())
    assert again.params() == fitted.params()
    np.testing.assert_array_equal(again.statistic(records["leak"]), fitted.statistic(records["leak"]))


def test_alarms_are_monotone_in_the_threshold(fitted, records):
    r = records["leak"]
    z = fitted.statistic(r)
    levels = np.quantile(z, [0.5, 0.9, 0.99, 0.999])
    active = [fitted.alarms(r.time, z, h).active.sum() for h in levels]
    first = [fitted.alarms(r.time, z, h).first for h in levels]
    assert all(a >= b for a, b in zip(active, active[1:]))
    seen = [f for f in first if f is not None]
    assert all(a <= b for a, b in zip(seen, seen[1:]))
    assert fitted.alarms(r.time, z, float(z.max())).first is None  # nothing exceeds the maximum


def test_a_healthy_run_is_quiet_and_a_5e8_leak_alarms(fitted, records):
    cal = calibrate_residuals(records["calibration"], [], CalibrationSettings(), fitted)
    det = cal.detector.make()
    quiet = evaluate(records["healthy"], det, cal.mu, settle_s=cal.settle_s)
    assert not quiet.alarm, (det.name, quiet.peak_over_mu)
    leak = evaluate(records["leak"], det, cal.mu, settle_s=cal.settle_s, onset_s=6.0)
    assert leak.alarm and leak.alarms_before_onset == 0
    if det.resets_at is None:
        assert leak.change_time_s is None and quiet.change_time_s is None
    else:  # Page's change time: before the first alarm, within 0.5 s of the true onset (6 s)
        assert quiet.change_time_s is None
        assert leak.change_time_s <= leak.first_alarm_s and abs(leak.change_time_s - 6.0) <= 0.5, leak.change_time_s
    assert leak.detection_delay_s is not None and leak.detection_delay_s < 2.0, (det.name, leak.detection_delay_s)


def test_cusum_accumulates_the_excess_over_its_reference():
    x = np.array([0.0, 3.0, 3.0, 0.0, 0.0, 0.0, 5.0])
    np.testing.assert_allclose(cusum(x, 1.0), [0.0, 2.0, 4.0, 3.0, 2.0, 1.0, 5.0])
    rng = np.random.default_rng(0)
    y = rng.standard_normal(500)
    g = cusum(y, 0.3)  # against a plain Python reference
    ref, acc = [], 0.0
    for v in y:
        acc = max(0.0, acc + v - 0.3)
        ref.append(acc)
    np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12)


def test_cusum_reference_is_the_healthy_quantile(records):
    det = CusumDetector(quantile=0.8).fit(records["calibration"], settle_s=1.0)
    vals = np.concatenate([np.abs(r.delta_hat[r.time >= 1.0]) for r in records["calibration"]])
    assert det.nu == pytest.approx(np.quantile(vals, 0.8))
    with pytest.raises(Exception, match="before fit"):
        CusumDetector().statistic(records["healthy"])
    with pytest.raises(Exception, match="quantile"):
        CusumDetector(quantile=1.5)
