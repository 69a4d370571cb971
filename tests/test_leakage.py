"""The leakage estimator: recovers the injected C_t0, reads zero when healthy, matches filterpy."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from fdtde.detect import make_detector
from fdtde.detect.leakage import LeakageDetector, kalman_regression
from fdtde.estimation.lumped_tde import ResidualEstimator

from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


@pytest.fixture(scope="module")
def fitted(paper):
    b = simulate(paper, make_scenario("healthy"), seeds=[21, 22, 23])
    det = LeakageDetector()
    det.fit(b.residuals(paper, ResidualEstimator()))
    return det


@pytest.mark.parametrize("ct0", [1.5e-8, 2.5e-8, 5e-8])
def test_recovers_the_injected_leak(ct0, paper, fitted):
    b = simulate(paper, make_scenario("leak-abrupt", ct0=ct0), seeds=[31, 32])
    for res in b.residuals(paper, ResidualEstimator()):
        c, sd = fitted.estimate(res)
        late = res.time > 12.0
        est = np.mean(c[late]) - fitted.bias
        # measured: within 3 % for 2.5e-8; the tolerance is 10 % of C_t0 plus 1e-9
        assert abs(est - ct0) < 0.1 * ct0 + 1e-9
        assert 0 < sd[-1] < 0.2 * ct0 + 1e-9


def test_reads_near_zero_when_healthy(paper, fitted):
    b = simulate(paper, make_scenario("healthy"), seeds=[41, 42, 43])
    for res in b.residuals(paper, ResidualEstimator()):
        z = fitted.statistic(res)[res.time > 1.0]
        assert abs(np.mean(z)) < 2e-9  # measured: within 1e-9
        assert np.max(np.abs(z)) < 1e-8  # measured: 6e-9, a quarter of the paper's leak


def test_kalman_filter_matches_filterpy():
    rng = np.random.default_rng(3)
    T, n = 400, 4
    H = rng.normal(size=(T, n))
    y = H @ np.array([1.0, -2.0, 0.5, 3.0]) + rng.normal(0, 0.3, T)
    q = np.array([0.01, 0.02, 0.0, 0.05])
    p0 = np.array([10.0, 5.0, 2.0, 1.0])
    theta, var = kalman_regression(H, y, q, 0.3, p0)
    kf = KalmanFilter(dim_x=n, dim_z=1)
    kf.x = np.zeros((n, 1))
    kf.P = np.diag(p0)
    kf.F = np.eye(n)
    kf.Q = np.diag(q**2)
    kf.R = np.array([[0.09]])
    for k in range(T):
        kf.predict()
        kf.H = H[k : k + 1]
        kf.update(np.array([[y[k]]]))
        np.testing.assert_allclose(theta[k], kf.x[:, 0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(var[k], np.diag(kf.P), rtol=1e-9, atol=1e-14)


def test_registry_round_trips_parameters(fitted):
    again = make_detector("leakage", fitted.params())
    assert again.params() == fitted.params()
