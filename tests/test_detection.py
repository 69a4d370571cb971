"""Alarm events, detection delay, calibration methods and their refusals."""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.detect.base import events
from fdtde.calibration.result import CalibrationSettings, load_calibration
from fdtde.calibration.fitting import calibrate_residuals
from fdtde.calibration.thresholds import window_maxima
from fdtde.detect.threshold import ThresholdDetector
from fdtde._util.errors import CalibrationError, InputError, UsageError
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.presets import load_preset
from fdtde.estimation.residual import Residual


def test_events_delay_and_false_alarms_on_hand_made_sequences():
    t = np.arange(10.0)
    a = events(t, [0, 1, 1, 0, 0, 1, 0, 1, 1, 1])
    np.testing.assert_array_equal(a.times, [1, 5, 7])
    assert a.first == 1
    assert a.before(4.0) == 1
    assert a.delay(4.0) == 1.0  # first alarm at or after onset 4 is at 5
    assert a.delay(5.0) == 0.0
    assert a.delay(8.0) is None  # a miss: no alarm starts at or after 8
    # with a re-arm time, an alarm back within that time of its last active sample is the same event
    seq = [0, 1, 1, 0, 0, 1, 0, 1, 1, 1]  # on 1-2, 5, 7-9
    np.testing.assert_array_equal(events(t, seq, rearm_s=2.0).times, [1, 5, 7])  # gaps 3 and 2
    np.testing.assert_array_equal(events(t, seq, rearm_s=2.5).times, [1, 5])
    np.testing.assert_array_equal(events(t, seq, rearm_s=3.5).times, [1])
    none = events(t, np.zeros(10))
    assert none.first is None and none.delay(0.0) is None and none.before(5.0) == 0


def test_threshold_uses_magnitude_and_settling_time():
    res = _residual([100, 0, 0, -5, 0, 5.0], tau=0.5)
    det = ThresholdDetector()
    al = det.alarms(res.time, det.statistic(res), 4.0, settle_s=1.0)
    np.testing.assert_array_equal(al.times, [1.5, 2.5])


def _residual(values, tau=0.005):
    t = np.arange(len(values)) * tau
    return Residual(
        time=t,
        psi=np.zeros((len(values), 3)),
        delta_hat=np.asarray(values, float),
        estimator=ResidualEstimator(),
        model=load_preset("paper"),
    )


def test_window_maxima():
    t = np.arange(0, 3.0, 0.5)
    np.testing.assert_array_equal(window_maxima(t, np.array([1, 7, 2, 3, -1, 4.0]), 1.0, 0.0), [7, 3, 4])
    np.testing.assert_array_equal(
        window_maxima(t, np.array([1, 7, 2, 3, -1, -4.0]), 1.0, 0.5), [7, 3]
    )  # the incomplete last window is dropped


def test_max_margin_is_margin_times_healthy_peak():
    rng = np.random.default_rng(0)
    runs = [_residual(rng.normal(size=6000)) for _ in range(2)]
    runs[1].delta_hat[3000] = 9.0
    runs[0].delta_hat[10] = 50.0  # inside the settling time: ignored
    cal = calibrate_residuals(runs, [], CalibrationSettings(margin=1.25))
    assert cal.mu == pytest.approx(1.25 * 9.0)
    assert cal.healthy.n_runs == 2


def test_quantile_method_and_its_data_requirement():
    rng = np.random.default_rng(1)
    runs = [_residual(rng.normal(size=6001)) for _ in range(2)]  # 2 x 29 windows of 1 s
    cal = calibrate_residuals(runs, [], CalibrationSettings(method="quantile", quantile=0.95, margin=1.0))
    wmax = np.concatenate([window_maxima(r.time, np.abs(r.delta_hat), 1.0, 1.0) for r in runs])
    assert cal.mu == pytest.approx(np.quantile(wmax, 0.95))
    assert 0 < cal.expected["far_per_hour"] < 0.1 * 3600
    with pytest.raises(CalibrationError, match="needs at least 1000 windows"):
        calibrate_residuals(runs, [], CalibrationSettings(method="quantile", quantile=0.999))


def test_too_little_data_is_refused():
    with pytest.raises(CalibrationError, match="at least 20 s"):
        calibrate_residuals([_residual(np.ones(1000))], [], CalibrationSettings())
    with pytest.raises(CalibrationError, match="no healthy input"):
        calibrate_residuals([], [], CalibrationSettings())


def test_bad_settings_and_files(tmp_path):
    with pytest.raises(UsageError):
        CalibrationSettings(method="magic")
    with pytest.raises(UsageError):
        CalibrationSettings(margin=0.5)
    (tmp_path / "c.json").write_text("{not json")
    with pytest.raises(InputError, match="not a JSON file"):
        load_calibration(tmp_path / "c.json")
    (tmp_path / "d.json").write_text('{"mu": 3}')
    with pytest.raises(InputError, match="not an fdtde calibration"):
        load_calibration(tmp_path / "d.json")


def test_calibration_to_a_target_rate_holds_on_held_out_runs(paper):
    """pot on 1 h of healthy runs for X = 10 alarms/h; measured on another hour: within 3x."""

    from fdtde.sim.scenarios import make_scenario
    from fdtde.sim.simulate import simulate

    def hour(first):
        b = simulate(paper, make_scenario("healthy"), seeds=range(first, first + 120))
        return b.residuals(paper, ResidualEstimator())

    cal = calibrate_residuals(
        hour(5000), [], CalibrationSettings(method="pot", margin=1.0, window_s=5.0, target_far_per_hour=10.0)
    )
    assert cal.expected["far_per_hour"] == 10.0
    test = hour(9000)
    n = sum(cal.evaluate(r).alarms for r in test)
    hours = sum(r.time[-1] - cal.settle_s for r in test) / 3600.0
    print(f"target 10/h, measured {n / hours:.2f}/h over {hours:.2f} h")
    assert 10.0 / 3 <= n / hours <= 10.0 * 3


def test_pot_says_how_many_hours_of_healthy_data_it_needs(paper):
    from fdtde._util.errors import CalibrationError
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.sim.scenarios import make_scenario
    from fdtde.sim.simulate import simulate

    est = ResidualEstimator()
    b = simulate(paper, make_scenario("healthy"), seeds=[1, 2], estimator=est)
    with pytest.raises(CalibrationError, match=r"0\.02 h of healthy signal and pot needs about 0\.42 h .*add 0\.40 h"):
        calibrate_residuals(b.residuals(paper, est), [], CalibrationSettings(method="pot"))


def _events_reference(time, active, rearm_s):
    """The re-arm rule sample by sample: an event starts where the alarm turns on, unless the last active
    sample before lies less than ``rearm_s`` back."""
    starts, last_active, prev = [], None, False
    for t, a in zip(time, active):
        if a and not prev and (last_active is None or rearm_s <= 0 or t - last_active >= rearm_s):
            starts.append(float(t))
        if a:
            last_active = float(t)
        prev = bool(a)
    return starts


@pytest.mark.parametrize("rearm_s", [0.0, 0.05, 1.0])
def test_event_starts_follow_the_rearm_rule_whatever_the_chunks(rearm_s):
    from fdtde.detect.base import EventTracker

    rng = np.random.default_rng(11)
    for trial in range(20):
        n = int(rng.integers(1, 3000))
        time = np.arange(n) * 0.005
        # bursts of alarm of random lengths and gaps, some shorter than the re-arm time
        active = np.repeat(rng.random(n) < 0.5, rng.integers(1, 40, n))[:n]
        want = _events_reference(time, active, rearm_s)
        tracker = EventTracker(rearm_s)
        cuts = np.sort(rng.choice(np.arange(1, n), min(n - 1, 5), replace=False)) if n > 1 else []
        for t, a in zip(np.split(time, cuts), np.split(active, cuts)):
            tracker.push(t, a)
        assert tracker.starts == want, trial
        assert events(time, active, rearm_s).times.tolist() == want
