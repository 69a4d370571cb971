"""The compiled bank scan (fdtde.diagnosis.scan_kernel) against the NumPy formulation it replaced, bit for bit.

The reference below is the scan as it was written in NumPy (cumulative sums of whole arrays, the
lagged subtraction, ``einsum`` over the equations, ``np.where`` for the closed forms). The kernel
must give the same floats — calibration files and diagnoses are bit for bit what they were — on
random data with NaN, infinities, zero columns, the two-column hypothesis and a window longer than
the stretch, and on a simulated log's own signatures.
"""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.diagnosis.bank_scan import scan
from fdtde.diagnosis.whitening import PHYSICAL


def _window_sums(x, n):
    c = np.cumsum(x, axis=0)
    c[n:] -= c[:-n].copy()
    return c


def _einsum_order_is_two_lanes() -> bool:
    """NumPy's einsum over four equations adds (0 + 2) + (1 + 3) here (its SIMD width)."""
    rng = np.random.default_rng(1)
    a = np.ones((4096, 4))
    w = rng.standard_normal((4096, 4)) * 10.0 ** rng.uniform(-8, 8, (4096, 4))
    return bool(np.array_equal(np.einsum("te,te->t", a, w), (w[:, 0] + w[:, 2]) + (w[:, 1] + w[:, 3])))


def _summed_ordered(active, w):
    p = active * w
    return (p[:, 0] + p[:, 2]) + (p[:, 1] + p[:, 3])


def _summed_einsum(active, w):
    return np.einsum("te,te->t", active, w)


def reference_scan(y, cols, n_eff, window, physical, judged=None, min_share=0.5, summed_over=_summed_einsum):
    """The NumPy scan (the formulation before the compiled kernel), whole arrays."""
    T, E = y.shape
    best = np.full(T, -np.inf)
    pen = np.log(np.maximum(np.minimum(np.arange(1, T + 1), window) * n_eff, 2.0))
    judged = np.ones((T, E)) if judged is None else judged
    y = y * judged
    active = (_window_sums(judged, window) >= min_share * window).astype(float)
    if not np.any(active):
        return best

    def summed(x):
        return summed_over(active, _window_sums(x, window))

    with np.errstate(all="ignore"):
        for name, S in cols.items():
            if not np.any(S[:, :, 0]):
                continue
            s1 = S[:, :, 0] * judged
            G, b = summed(s1 * s1), summed(s1 * y)
            seen = G > 0
            theta0 = np.where(seen, b / np.where(seen, G, 1.0), 0.0)
            glr = theta0 * b
            k = 1
            if S.shape[2] == 2 and np.any(S[:, :, 1]):
                s2 = S[:, :, 1] * judged
                G12, G22, b2 = summed(s1 * s2), summed(s2 * s2), summed(s2 * y)
                det = G * G22 - G12 * G12
                two = seen & (G22 > 0) & (det > 1e-12 * np.maximum(G * G22, 1e-300))
                safe = np.where(two, det, 1.0)
                t0 = np.where(two, (G22 * b - G12 * b2) / safe, theta0)
                t1 = np.where(two, (G * b2 - G12 * b) / safe, 0.0)
                theta0, glr, k = t0, np.where(two, t0 * b + t1 * b2, glr), np.where(two, 2, 1)
            lo, hi = physical[name]
            ok = (theta0 > lo) & (theta0 < hi)
            best = np.maximum(best, np.where(ok & seen, glr - k * pen, -np.inf))
    return best


def _random_case(seed, T=3000):
    rng = np.random.default_rng(seed)
    y = rng.standard_normal((T, 4)) * rng.uniform(0.1, 30.0, 4)
    judged = (rng.random((T, 4)) > 0.2).astype(float)
    judged[: T // 5, 2:] = 0.0  # a stretch where only the mechanics count
    cols = {
        "internal-leakage": rng.standard_normal((T, 4, 1)),
        "external-leakage": rng.standard_normal((T, 4, 2)) * 1e3,
        "valve-gain-loss": np.concatenate([np.zeros((T, 1, 1)), rng.standard_normal((T, 3, 1))], axis=1),
        "friction-increase": np.zeros((T, 4, 1)),  # all zero: skipped
        "pressure-sensor-bias": rng.standard_normal((T, 4, 1)) + 5.0,
    }
    cols["external-leakage"][: T // 3, :, 1] = 0.0
    cols["pressure-sensor-bias"][T // 2 : T // 2 + 50, 1, 0] = np.nan  # a NaN poisons the running sums after it
    return y, cols, judged


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("window", [1, 97, 5000])
def test_the_compiled_scan_is_the_numpy_scan_bit_for_bit(seed, window):
    y, cols, judged = _random_case(seed)
    physical = {**PHYSICAL, "internal-leakage": (-1.0, 1.0)}
    share = 0.5 if window < y.shape[0] else 0.2  # a window longer than the stretch: counted from its start
    got = scan(y, cols, 1.7, window, physical, judged, share)
    want = reference_scan(y, cols, 1.7, window, physical, judged, share, summed_over=_summed_ordered)
    assert np.isfinite(want).sum() > 100 and np.isneginf(want).sum() > 0  # the case scores, and refuses some
    np.testing.assert_array_equal(got, want)
    if _einsum_order_is_two_lanes():  # and against einsum itself, where NumPy sums as the kernel does
        np.testing.assert_array_equal(got, reference_scan(y, cols, 1.7, window, physical, judged, share))
    else:  # another SIMD width: the same up to the order of four additions
        np.testing.assert_allclose(got, reference_scan(y, cols, 1.7, window, physical, judged, share), rtol=1e-9)


def test_no_counted_equation_scores_minus_infinity():
    y, cols, judged = _random_case(3, T=400)
    got = scan(y, cols, 1.0, 50, PHYSICAL, np.zeros_like(judged), 0.5)
    assert np.all(got == -np.inf)


def test_the_scan_of_a_simulated_log_is_the_numpy_scan_bit_for_bit():
    """A bench log's own whitened signatures (both the lazy mapping and whitened arrays)."""
    from fdtde.diagnosis.bank_healthy import covered, healthy_segment
    from fdtde.diagnosis.equations import equation_residuals
    from fdtde.diagnosis.signatures import Signatures
    from fdtde.diagnosis.whitening import whiten
    from fdtde.model.faults import FaultSpec
    from fdtde.model.presets import load_preset
    from fdtde.sim.scenarios import fault_scenario
    from fdtde.sim.simulate import simulate

    bench = load_preset("bench")
    specs = [FaultSpec("valve-gain-loss", 0.3)]
    run = simulate(bench, fault_scenario(specs, duration_s=40.0, profile="multisine", profile_seed=3), seeds=[4]).run(0)
    res = equation_residuals(run, bench.plant)
    b0, b1 = healthy_segment(res.time, 1.0)
    base, sl = slice(b0, b1), slice(b1, res.time.size)
    y, lazy, c_sum = whiten(res, bench.plant, base, sl, Signatures(res, bench.plant), lazy=True)
    judged = covered(res, base, sl, bench.plant)
    eager = {name: lazy[name] for name in lazy}
    want = reference_scan(y, eager, c_sum, 200, PHYSICAL, judged)
    assert np.isfinite(want).sum() > 1000
    np.testing.assert_array_equal(scan(y, lazy, c_sum, 200, PHYSICAL, judged), want)
    np.testing.assert_array_equal(scan(y, eager, c_sum, 200, PHYSICAL, judged), want)


@pytest.mark.parametrize("need_s", [0.001, 0.05, 0.25])
def test_the_held_maximum_is_the_sliding_windows_bit_for_bit(need_s):
    from fdtde.diagnosis.bank_scan import held_max

    rng = np.random.default_rng(7)
    t = np.arange(20_000) * 0.005
    score = rng.standard_normal(t.size) * 50.0
    score[rng.random(t.size) < 0.3] = -np.inf
    need = max(1, int(round(need_s / 0.005)))
    want = float(np.lib.stride_tricks.sliding_window_view(score, need).min(axis=1).max())
    assert held_max(t, score, need_s) == want
    score[5000] = np.nan
    assert np.isnan(held_max(t, score, need_s))
    assert held_max(t, np.full(t.size, -np.inf), need_s) == -np.inf


def test_the_compiled_lands_are_numpys_bit_for_bit():
    from fdtde.diagnosis.equations import lands
    from fdtde.model.presets import load_preset

    plant = load_preset("bench").plant
    rng = np.random.default_rng(8)
    n = 50_000
    p1 = rng.uniform(-0.1, 1.2, n) * plant.P_s
    p2 = rng.uniform(-0.1, 1.2, n) * plant.P_s
    ue = rng.standard_normal(n) * 3.0
    ue[:10] = 0.0
    ue[10:20] = -0.0
    p1[20:30] = np.nan
    ue[30:40] = np.nan
    for ps in (plant.P_s, 0.97 * plant.P_s):
        k = plant.h_a / np.sqrt(2.0)
        pos = ue >= 0.0
        with np.errstate(invalid="ignore"):
            w1 = k * ue * np.sqrt(np.maximum(np.where(pos, ps - p1, p1), 0.0))
            w2 = -k * ue * np.sqrt(np.maximum(np.where(pos, p2, ps - p2), 0.0))
        q1, q2 = lands(p1, p2, ue, plant, p_s=ps)
        for got, want in ((q1, w1), (q2, w2)):
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want))  # signed zeros too
