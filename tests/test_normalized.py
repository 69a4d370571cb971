"""The operating-point model m(x), s(x) and the normalized detectors, against a residual whose law is known."""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.detect.factory import make_detector
from fdtde.detect.operating_point import OperatingPointModel, trailing_mean
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import Residual


def _synthetic(paper, seed: int, n: int = 40_000, leak_from: int | None = None):
    """δ̂ = 20·sign(v) + 1500·v + noise whose spread grows with |v| (2 + 400·|v|): what bench friction does."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.005
    v = 0.01 * np.sin(2 * np.pi * 0.5 * t + seed)
    a = np.gradient(v, t)
    mean = 20 * np.tanh(v / 1e-3) + 1500 * v
    spread = 2 + 400 * np.abs(v)
    d = mean + spread * rng.standard_normal(n)
    if leak_from is not None:  # a shift where the healthy residual is quiet (slow),
        slow = np.abs(v) < 0.002  # far below its peaks at speed
        d[leak_from:] += 12.0 * slow[leak_from:]
    psi = np.column_stack([np.zeros(n), v, a])
    return Residual(time=t, psi=psi, delta_hat=d, estimator=ResidualEstimator(), model=paper, p_l=1e8 * v)


def test_the_mean_and_spread_are_learned(paper):
    healthy = [_synthetic(paper, s) for s in range(3)]
    m = OperatingPointModel.fit(healthy, smooth_s=0.0)
    assert m.mean[1] == pytest.approx(20.0, rel=0.05)  # Coulomb sign
    z = np.concatenate([m.normalize(r)[r.time >= 1] for r in healthy])
    assert abs(z.mean()) < 0.02 and np.std(z) == pytest.approx(1.0, rel=0.1)
    fresh = _synthetic(paper, 7)
    fast = np.abs(fresh.psi[:, 1]) > 0.008
    slow = np.abs(fresh.psi[:, 1]) < 0.002
    zf = m.normalize(fresh)
    # unit spread at both ends of the speed range, where |δ̂ − m| differs by 2.5x
    assert np.std(zf[fast]) == pytest.approx(1.0, rel=0.15) and np.std(zf[slow]) == pytest.approx(1.0, rel=0.15)
    assert OperatingPointModel.from_dict(m.to_dict()) == m


def test_trailing_mean_is_causal():
    x = np.arange(10.0)
    np.testing.assert_allclose(trailing_mean(x, 3), [0, 0.5, 1, 2, 3, 4, 5, 6, 7, 8])
    np.testing.assert_allclose(trailing_mean(x, 1), x)


def test_normalized_threshold_sees_a_shift_the_plain_threshold_cannot(paper):
    healthy = [_synthetic(paper, s) for s in range(3)]
    faulty = _synthetic(paper, 9, leak_from=30_000)
    plain = make_detector("threshold").fit(healthy)
    norm = make_detector("threshold-normalized").fit(healthy)
    for det in (plain, norm):
        mu = max(float(det.statistic(r)[r.time >= 1].max()) for r in healthy)
        z = det.statistic(faulty)
        det.caught = bool((z[30_000:] > mu).any())
        det.quiet = not (z[200:30_000] > mu).any()
    assert not plain.caught and norm.caught and norm.quiet
    rebuilt = make_detector("threshold-normalized", norm.params())
    np.testing.assert_allclose(rebuilt.statistic(faulty), norm.statistic(faulty))


def test_normalized_cusum_round_trips(paper):
    healthy = [_synthetic(paper, s) for s in range(2)]
    det = make_detector("cusum-normalized").fit(healthy)
    assert det.nu > 0
    again = make_detector("cusum-normalized", det.params())
    r = _synthetic(paper, 5)
    np.testing.assert_allclose(again.statistic(r), det.statistic(r))
