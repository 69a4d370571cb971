"""The resampler's compiled loops against the NumPy forms they replace, bit for bit (io/foreign/resample_kernel.py)."""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.io.foreign.resample import GAP_FACTOR, HOLD_TOL, Aligner
from fdtde.io.foreign.resample_kernel import hold_grid, interp_grid, steady_stretch


def _samples(rng, n, period=0.001, jitter=0.3):
    """Jittered, strictly increasing times and values with NaN, ±inf and flat runs among them."""
    t = np.cumsum(period * (1.0 + jitter * rng.uniform(-1, 1, n)))
    v = rng.normal(size=n)
    v[rng.integers(0, n, n // 50)] = np.nan
    v[rng.integers(0, n, n // 80)] = np.inf
    v[rng.integers(0, n, n // 80)] = -np.inf
    flat = rng.integers(0, n - 1, n // 40)
    v[flat + 1] = v[flat]
    return t, v


@pytest.mark.parametrize("seed", range(4))
def test_interp_and_hold_equal_numpy(seed):
    rng = np.random.default_rng(seed)
    t, v = _samples(rng, 5000)
    tau = 0.001 * (1 + 0.01 * seed)
    t0 = t[0] - 3 * tau  # grid instants before the first sample, after the last, and on samples
    k0, k1 = 0, int((t[-1] - t0) / tau) + 5
    k = np.arange(k0, k1)
    grid = t0 + k * tau
    on = np.searchsorted(t, grid[::97])  # some samples exactly on grid instants
    ok = on < t.size
    t[on[ok]] = grid[::97][ok]
    t = np.maximum.accumulate(t)
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, v = t[keep], v[keep]
    np.testing.assert_array_equal(interp_grid(t0, tau, k0, k1, t, v), np.interp(grid, t, v))
    want = v[np.clip(np.searchsorted(t, grid + HOLD_TOL * tau, side="right") - 1, 0, t.size - 1)]
    np.testing.assert_array_equal(hold_grid(t0, tau, k0, k1, HOLD_TOL * tau, t, v), want)
    # a later stretch of the grid alone (the carried index k0 > 0)
    a = k1 // 3
    np.testing.assert_array_equal(interp_grid(t0, tau, a, k1, t, v), np.interp(grid[a:], t, v))


def test_two_points_and_a_mutated_formula_is_caught():
    t, v = np.array([0.0, 1.0]), np.array([2.0, 5.0])
    grid = 0.1 * np.arange(-2, 14)
    np.testing.assert_array_equal(interp_grid(0.0, 0.1, -2, 14, t, v), np.interp(grid, t, v))
    # the check can fail: the same line from the other end differs from NumPy's in the last bits
    rng = np.random.default_rng(9)
    t, v = np.cumsum(rng.uniform(0.5, 1.5, 400)), rng.normal(size=400)
    grid = t[0] + 0.37 * np.arange(int((t[-1] - t[0]) / 0.37))
    j = np.searchsorted(t, grid, side="right") - 1
    j = np.minimum(j, t.size - 2)
    other = (v[j + 1] - v[j]) / (t[j + 1] - t[j]) * (grid - t[j + 1]) + v[j + 1]
    assert not np.array_equal(other, np.interp(grid, t, v))


def _numpy_steady(t, v, last_t, kept, med, gap):
    """What the NumPy checks of _Signal.clean conclude for one stretch."""
    if not (np.isfinite(v) & np.isfinite(t)).all():
        return False, None
    d = np.diff(np.concatenate([[last_t], t]))
    if (d <= 0).any():
        return False, None
    prev = np.concatenate([[last_t], t[:-1]]) if kept else t[:-1]
    d = (t if kept else t[1:]) - prev
    if (d > gap).any():
        return False, None
    return True, (float(np.max(np.abs(d - med))) if d.size else None)


@pytest.mark.parametrize("case", ["steady", "nan_t", "nan_v", "inf_v", "repeat", "back", "gap", "first", "empty"])
def test_steady_stretch_agrees_with_the_numpy_checks(case):
    rng = np.random.default_rng(3)
    period = 0.001
    t = 5.0 + np.cumsum(period * (1 + 0.2 * rng.uniform(-1, 1, 3000)))
    v = rng.normal(size=3000)
    last_t, kept = 5.0, 10
    if case == "nan_t":
        t[100] = np.nan
    elif case == "nan_v":
        v[7] = np.nan
    elif case == "inf_v":
        v[-1] = np.inf
    elif case == "repeat":
        t[200] = t[199]
    elif case == "back":
        t[0] = last_t - 1e-6
    elif case == "gap":
        t[1500:] += 0.01
    elif case == "first":
        last_t, kept = -np.inf, 0
    elif case == "empty":
        t, v = t[:0], v[:0]
    med = period
    gap = GAP_FACTOR * max(period, med)
    steady, jitter = steady_stretch(t, v, last_t, kept, med, gap)
    want, want_jitter = _numpy_steady(t, v, last_t, kept, med, gap)
    assert steady == want
    if steady:
        assert (jitter if jitter >= 0 else None) == want_jitter


def test_a_chunked_alignment_with_repairs_equals_the_whole():
    """The compiled fast path and the NumPy repairs meet in one log: chunk by chunk as whole."""
    rng = np.random.default_rng(5)
    n = 20_000
    t = np.cumsum(0.001 * (1 + 0.2 * rng.uniform(-1, 1, n)))
    series = {name: (t.copy(), rng.normal(size=n)) for name in ("y", "p1", "p2", "u", "y_d")}
    series["p1"][1][5000] = np.nan
    series["y"][0][12000] = series["y"][0][11999]  # a repeated stamp in the second half
    whole = Aligner(period=0.001, repair=True)
    a_t, a_s = whole.push(series)
    b_t, b_s, rep = whole.finish()
    al = Aligner(period=0.001, repair=True)
    parts = [
        al.push({k: (tt[i : i + 3000], vv[i : i + 3000]) for k, (tt, vv) in series.items()}) for i in range(0, n, 3000)
    ]
    c_t, c_s, rep2 = al.finish()
    time_whole = np.concatenate([a_t, b_t])
    time_chunks = np.concatenate([p[0] for p in parts] + [c_t])
    np.testing.assert_array_equal(time_whole, time_chunks)
    for k in series:
        np.testing.assert_array_equal(
            np.concatenate([a_s[k], b_s[k]]), np.concatenate([p[1][k] for p in parts] + [c_s[k]])
        )
    assert rep == rep2 and rep["signals"]["p1"]["non_finite"] == 1 and rep["signals"]["y"]["duplicates"] == 1
