"""cusum-leak: the CUSUM along the leak's direction holds where cusum-normalized climbs.

Ground truth: simulations of the held-out bench variant (datasets/presets/bench-variant.toml), every
log healthy except the leaks, whose size and onset are known. Calibrated on multisine and
pick-and-place of days 0-2, judged on the sine (a profile the calibration lacked) of other days:
on one of them (day 102: the largest pressure-sensor bias, −1.0 bar on P1) the healthy normalized
residual is twice as wide as on the calibration days, and ``|z| − ν`` climbs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdtde
from fdtde.detect import make_detector
from fdtde.detect.signature import leak_direction

CAL = [(p, d) for p in ("multisine", "pick-and-place") for d in (0, 1, 2)]


@pytest.fixture(scope="module")
def variant_logs():
    def sim(**kw):
        return fdtde.simulate(preset="bench-variant", **kw)

    cal = [sim(duration_s=120, seed=10 + i, profile=p, day=d) for i, (p, d) in enumerate(CAL)]
    held = [sim(duration_s=60, seed=30 + d, profile="sine", day=d) for d in (100, 101, 102, 103)]
    leak = [
        fdtde.simulate(preset="bench-variant", duration_s=30, seed=50 + d, profile="sine", day=d,
                       scenario="leak-abrupt", ct0=2.5e-8, onset_s=15.0)
        for d in (100, 102)
    ]  # fmt: skip
    return cal, held, leak


def test_holds_on_held_out_days_where_cusum_normalized_climbs(variant_logs):
    cal_logs, held, leak = variant_logs
    peaks, first = {}, {}
    for det in ("cusum-normalized", "cusum-leak"):
        cal = fdtde.calibrate(cal_logs, detector=det, method="max-margin", validate=False)
        peaks[det] = [float(cal.evaluate(r).statistic.max() / cal.mu) for r in held]
        first[det] = [cal.evaluate(r).first_alarm_s for r in leak]
    assert max(peaks["cusum-normalized"]) > 5.0  # a false alarm on a healthy held-out day
    assert first["cusum-normalized"][1] < 15.0  # and on day 102 it alarms before the leak starts
    assert max(peaks["cusum-leak"]) < 0.5  # the same logs, half the threshold at most
    # cusum-leak catches the leak on both days within 1 s of its onset, and not before
    assert all(f is not None and 15.0 <= f <= 16.0 for f in first["cusum-leak"]), first


def test_an_offset_does_not_drift_a_leak_does(variant_logs):
    cal_logs, held, _ = variant_logs
    model = fdtde.calibrate(cal_logs, detector="threshold", validate=False)  # the residual of the variant's preset
    leak_cusum = make_detector("cusum-leak").fit([model.residual(r) for r in cal_logs])
    normalized = make_detector("cusum-normalized").fit([model.residual(r) for r in cal_logs])
    for log in held:
        res = model.residual(log)
        ok = res.time >= 2.0
        size = np.std(res.delta_hat[ok])  # one healthy spread of the residual
        w = leak_direction(res.p_l)
        offset = dataclasses.replace(res, delta_hat=res.delta_hat + size)  # a day's offset (a sensor bias)
        leak = dataclasses.replace(res, delta_hat=res.delta_hat + size * w / np.sqrt(np.mean(w**2)))  # C_t * phi

        def zeta_shift(r):
            return float(np.mean(leak_cusum.increments(r)[ok] - leak_cusum.increments(res)[ok]))

        z_shift = float(np.mean(np.abs(normalized.normalized(offset))[ok] - np.abs(normalized.normalized(res))[ok]))
        assert zeta_shift(leak) > 2.0 * np.std(leak_cusum.increments(res)[ok])  # the leak moves zeta up, clearly
        assert abs(zeta_shift(offset)) < 0.05 * zeta_shift(leak)  # the offset hardly
        assert z_shift > 5 * abs(zeta_shift(offset))  # |z| (cusum-normalized's input) climbs: 8.7-16x (ψ3 at 0.15 s)


def test_needs_the_load_pressure(variant_logs):
    cal_logs, held, _ = variant_logs
    cal = fdtde.calibrate(cal_logs[:2], detector="threshold", validate=False)
    res = [dataclasses.replace(cal.residual(r), p_l=None) for r in cal_logs[:2]]
    with pytest.raises(fdtde.UsageError, match="load pressure"):
        make_detector("cusum-leak").fit(res)
