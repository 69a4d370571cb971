"""The pot rule refuses a tail fit it cannot trust (fdtde.calibration.thresholds).

Ground truth: window maxima drawn from known laws. An exponential bulk (GPD shape 0) gives a level
near the exact one; the same bulk with a few rare events far above it (a hard stop at one place of
the profile, a transient the model lacks) fits a heavy tail whose extrapolated level is no false-alarm
rate, and is refused with a line that says why.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fdtde._util.errors import CalibrationError
from fdtde.calibration.result import CalibrationSettings
from fdtde.calibration.thresholds import MAX_GPD_SHAPE, threshold_from_maxima

SETTINGS = CalibrationSettings(method="pot", target_far_per_hour=0.1)
WINDOW_S = SETTINGS.resolved()[1]


def test_a_light_tail_gives_the_exact_level():
    rng = np.random.default_rng(3)
    wmax = rng.exponential(1.0, 20_000)
    mu, expected = threshold_from_maxima("pot", SETTINGS, [float(wmax.max())], wmax, wmax.size * WINDOW_S)
    p = 0.1 * WINDOW_S / 3600.0  # exceedance probability per window
    assert mu == pytest.approx(-np.log(p), rel=0.1)  # the exponential's exact level
    assert expected["fit"]["gpd_shape"] < MAX_GPD_SHAPE


def test_rare_events_far_above_the_bulk_are_refused():
    rng = np.random.default_rng(3)
    wmax = rng.exponential(1.0, 700)
    wmax[rng.choice(wmax.size, 12, replace=False)] = rng.uniform(30.0, 60.0, 12)  # 12 events 5-10x the bulk's top
    with pytest.raises(CalibrationError, match=r"heavy tail \(GPD shape .* > 0.5.*not trusted") as info:
        threshold_from_maxima("pot", SETTINGS, [float(wmax.max())], wmax, wmax.size * WINDOW_S)
    assert "\n" not in info.value.message and "largest healthy value" in info.value.message
    # max-margin on the same maxima is not a tail fit: it answers (above every value seen)
    mu, _ = threshold_from_maxima("max-margin", CalibrationSettings(), [float(wmax.max())], wmax, 3600.0)
    assert mu == pytest.approx(1.2 * wmax.max())


def test_auto_never_falls_back_to_a_detector_whose_calibration_is_refused():
    """When no candidate meets the rate, `auto` takes the fewest held-out alarms among the candidates that
    can be calibrated at all (before: the fewest, refused or not — the diagnosis study then failed on the
    identified model's pot refusal); when none can, one line says why."""
    import fdtde.calibration.validation as v

    alarms = {"a": 1, "b": 3, "c": 9}  # held-out alarms in 1 h each: none meets "no false alarm"
    vals = [v.Validation(d, "log", (v.Fold("g", 1, 1.0, alarms[d], 0),)) for d in ("a", "b", "c")]
    refused = {"a"}

    def fit(records, d):
        if d in refused:
            raise CalibrationError(f"{d}: heavy tail")
        return SimpleNamespace(healthy=SimpleNamespace(window_max_median=1.0))  # a statistic that moves

    name, _, why = v.select_detector([], fit, vals, candidates=("a", "b", "c"))
    assert name == "b" and "NO detector meets" in why and "a refused: a: heavy tail" in why
    refused.update({"b", "c"})
    with pytest.raises(CalibrationError, match="no detector can be calibrated on these logs: a: a: heavy tail"):
        v.select_detector([], fit, vals, candidates=("a", "b", "c"))


def test_calibrate_and_the_sweep_share_one_tail_rule():
    """threshold_from_maxima's refusal is tail_refusal's words (what a sweep marks), plus what to do."""
    from fdtde.calibration.thresholds import pot_threshold, tail_refusal

    rng = np.random.default_rng(3)
    wmax = rng.exponential(1.0, 700)
    wmax[rng.choice(wmax.size, 12, replace=False)] = rng.uniform(30.0, 60.0, 12)
    level, fit = pot_threshold(wmax, target_per_window=0.1 * WINDOW_S / 3600.0, quantile=SETTINGS.pot_quantile)
    why = tail_refusal(fit, wmax, SETTINGS.resolved()[0] * level, 0.1)
    with pytest.raises(CalibrationError) as info:
        threshold_from_maxima("pot", SETTINGS, [float(wmax.max())], wmax, wmax.size * WINDOW_S)
    assert why and info.value.message.startswith(why)
    light = rng.exponential(1.0, 20_000)
    level, fit = pot_threshold(light, target_per_window=1e-4, quantile=SETTINGS.pot_quantile)
    assert tail_refusal(fit, light, level, 0.1) is None
