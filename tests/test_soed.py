"""SOED: exactness on t², convergence on sin, accuracy under quantization, form equivalence."""

from __future__ import annotations

import numpy as np
import pytest

from fdtde._util.errors import UsageError
from fdtde.estimation.soed import RECURSIVE_GAINS, Soed, rhs_nonrecursive, rhs_recursive

TAU = 0.005
T = np.arange(0.0, 10.0, TAU)
LATE = T > 3.0  # after convergence


def test_exact_on_t_squared_after_convergence():
    out = Soed(lipschitz=5.0).run(T**2, TAU)
    assert np.max(np.abs(out[LATE, 0] - T[LATE] ** 2)) < 1e-9
    assert np.max(np.abs(out[LATE, 1] - 2 * T[LATE])) < 1e-8  # m/s
    assert np.max(np.abs(out[LATE, 2] - 2.0)) < 1e-6  # m/s^2


def test_explicit_euler_is_not_exact_on_t_squared():
    # The reason for the implicit default: explicit Euler chatters at ~k3·L·τ on ψ3.
    out = Soed(lipschitz=5.0, discretization="euler").run(T**2, TAU)
    err = np.max(np.abs(out[LATE, 2] - 2.0))
    assert err > 0.01
    implicit = Soed(lipschitz=5.0).run(T**2, TAU)
    assert err > 1e4 * np.max(np.abs(implicit[LATE, 2] - 2.0))


def test_converges_on_sine():
    # |f'''| <= 1; the discrete error bounds scale as L·τ^(3-i): τ²/6 on ψ2, τ on ψ3.
    out = Soed(lipschitz=5.0).run(np.sin(T), TAU)
    assert np.max(np.abs(out[LATE, 1] - np.cos(T[LATE]))) < 2e-5
    assert np.max(np.abs(out[LATE, 2] + np.sin(T[LATE]))) < 1.5 * TAU


def test_error_under_quantization_is_bounded():
    # The paper's reference sampled through a 0.005 mm transducer (Table 3).
    w = 0.2 * np.pi
    y = 0.02 * np.sin(w * T - np.pi / 2)
    yq = np.round(y / 5e-6) * 5e-6
    out = Soed(lipschitz=1.0).run(yq, TAU)
    vel_err = np.abs(out[LATE, 1] - 0.02 * w * np.cos(w * T[LATE] - np.pi / 2))
    acc_err = np.abs(out[LATE, 2] + 0.02 * w * w * np.sin(w * T[LATE] - np.pi / 2))
    # measured: 0.32 mm/s and 0.017 m/s^2; a finite difference gives 1 mm/s and 0.4 m/s^2
    assert vel_err.max() < 0.5e-3
    assert acc_err.max() < 0.03
    fd_vel = np.abs(np.diff(yq) / TAU - 0.02 * w * np.cos(w * T[1:] - np.pi / 2))[LATE[1:]]
    assert vel_err.max() < 0.6 * fd_vel.max()


def test_recursive_and_nonrecursive_forms_are_one_vector_field():
    rng = np.random.default_rng(0)
    l2, l1, l0 = RECURSIVE_GAINS
    gains = (l2, l1 * np.sqrt(l2), l0)
    for _ in range(200):
        z = rng.normal(size=3)
        f = rng.normal()
        L = rng.uniform(0.1, 100)
        np.testing.assert_allclose(rhs_recursive(z, f, L), rhs_nonrecursive(z, f, L, gains), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("method", ["implicit", "euler"])
def test_step_by_step_equals_whole_array(method):
    rng = np.random.default_rng(1)
    y = np.cumsum(rng.normal(size=(3, 400)), axis=1) * 1e-4
    s = Soed(lipschitz=2.0, discretization=method)
    whole = s.run(y, TAU)
    s.reset(y[:, 0])
    steps = np.stack([s.step(y[:, k], TAU) for k in range(1, y.shape[1])], axis=1)
    np.testing.assert_array_equal(steps, whole[:, 1:])


def test_bad_settings_are_refused():
    with pytest.raises(UsageError):
        Soed(lipschitz=0.0)
    with pytest.raises(UsageError):
        Soed(discretization="rk4")
