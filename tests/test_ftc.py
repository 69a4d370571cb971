"""The proposed FTC: determinism, sliding variable and adaptive gain as eq. (33), (37), (38)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from fdtde.control import FtcGains, make_controller
from fdtde._util.errors import UsageError
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


def test_deterministic_for_a_fixed_seed_and_any_thread_count(paper):
    a = simulate(paper, make_scenario("leak-abrupt"), seeds=[5, 6, 7])
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        b = simulate(paper, make_scenario("leak-abrupt"), seeds=[5, 6, 7])
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(a.data, b.data)
    c = simulate(paper, make_scenario("leak-abrupt"), seeds=[6])
    np.testing.assert_array_equal(a.data[1], c.data[0])


def test_adaptive_gain_grows_only_outside_the_dead_zone(healthy_batch):
    g = make_controller("ftc").gains
    eta = healthy_batch.signal("eta_hat")
    s = healthy_batch.signal("s")
    d_eta = np.diff(eta, axis=1)
    assert (d_eta >= 0).all()  # monotone
    outside = np.abs(s[:, 1:]) > g.epsilon_d
    assert (d_eta[~outside] == 0).all()  # frozen in the dead zone
    np.testing.assert_allclose(d_eta[outside], paper_rate(s[:, 1:][outside], g), rtol=1e-9)


def paper_rate(s, g):
    return 0.005 * np.abs(s) / g.gamma


def test_adaptive_gain_stays_bounded_in_scenario_1(paper):
    b = simulate(paper, make_scenario("healthy", duration_s=60.0), seeds=[0])
    eta = b.signal("eta_hat")[0]
    half = eta[b.time <= 30.0][-1]
    # bounded: after the start-up the healthy |s| stays in the dead zone, so the second
    # half adds less than the first (measured: 1e-4 at 30 s and at 60 s)
    assert eta[-1] - half <= half
    assert eta[-1] < 0.01
    leak = simulate(paper, make_scenario("leak-abrupt", ct0=5e-8, duration_s=60.0), seeds=[0])
    assert leak.signal("eta_hat")[0, -1] > 10 * eta[-1]  # the fault makes it adapt


def test_sliding_variable_mostly_inside_the_boundary_layer(healthy_batch):
    g = make_controller("ftc").gains
    s = healthy_batch.signal("s")[:, healthy_batch.time > 1.0]
    assert np.mean(np.abs(s) < g.epsilon) > 0.99


@pytest.mark.parametrize("bad", [dict(varpi=0), dict(gamma=-1), dict(k_s=0), dict(epsilon=0)])
def test_gains_violating_the_design_conditions_are_refused(bad):
    with pytest.raises(UsageError):
        FtcGains(**bad)


def test_unknown_controller_is_refused():
    with pytest.raises(UsageError, match="known: pid, bctde"):
        make_controller("lqr")
