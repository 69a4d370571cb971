"""The plant: eq. (6)-(8), no NaN, purity, the presets' tracking behaviour."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdtde._util.errors import InputError, UsageError
from fdtde.model.fault import LeakageFault
from fdtde.model.presets import available_presets, load_preset
from fdtde.model.plant import derivatives, rhs, rk4_step, true_lumped_disturbance
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


def test_presets_ship_and_differ_only_in_f_ext():
    assert {"paper", "paper-literal"} <= set(available_presets())
    lit, pap = load_preset("paper-literal"), load_preset("paper")
    assert lit.plant.F_ext == 2.5 and pap.plant.F_ext == 0.0
    assert lit.plant.replace(F_ext=0.0) == pap.plant
    assert pap.plant.h_d == pytest.approx(1.6e5 / 3.2e-8)


def test_equation_6_by_hand(paper):
    p = paper.plant
    x = np.array([[0.01, 0.005, 2e6]])
    u, ct = 1.5, 1e-8
    d1 = -p.k_f * 0.005 - p.f_c * np.tanh(0.005) - p.F_ext
    dx2 = p.g_a * 2e6 - p.g_b * 0.005 + d1
    dx3 = -p.h_b * 2e6 - p.h_c * 0.005 + p.h_a * np.sqrt(p.P_s - 2e6) * u + p.h_d * p.Q_Li - p.h_d * ct * np.sqrt(2e6)
    np.testing.assert_allclose(derivatives(x, np.array([u]), ct, p)[0], [0.005, dx2, dx3], rtol=1e-12)


def test_no_nan_for_extreme_states(paper):
    p = paper.plant
    x = np.array([[0, 0, 3 * p.P_s], [0, 0, -3 * p.P_s], [0, 1, 0.0], [0, -1, p.P_s]])
    u = np.array([10.0, -10.0, 0.0, 10.0])
    dx = derivatives(x, u, 5e-8, p)
    assert np.isfinite(dx).all()
    assert np.isfinite(true_lumped_disturbance(x, 5e-8, p)).all()


def test_derivatives_is_pure_and_batched(paper):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(5, 3)) * [0.01, 0.01, 1e6]
    u = rng.normal(size=5)
    x_copy, u_copy = x.copy(), u.copy()
    batch = derivatives(x, u, 0.0, paper.plant)
    np.testing.assert_array_equal(x, x_copy)
    np.testing.assert_array_equal(u, u_copy)
    for i in range(5):
        np.testing.assert_array_equal(derivatives(x[i : i + 1], u[i : i + 1], 0.0, paper.plant)[0], batch[i])


def test_rk4_step_is_the_classical_four_stages_bit_for_bit(paper):
    """The compiled step (its stages in one loop) against the four stages written out, evaluated by Python.

    Python's floats are IEEE doubles and ``math.tanh`` is libm's, as in the compiled code: equal bits show the
    loop kept the classical sums' order (``a + 2·b + 2·c + e`` left to right) and that no operation was fused.
    """
    f = rhs.py_func
    rng = np.random.default_rng(1)
    other = dataclasses.replace(paper.plant, overlap_v=0.2, load_k=3e3, load_y=0.005, friction_v=0.02, kind="pump")
    for params in (paper.plant, other):
        p = params.pack()
        for _ in range(200):
            x1, x2, x3 = rng.normal(size=3) * [0.02, 0.05, 3e6]
            u, ct, h, w = rng.normal() * 5, abs(rng.normal()) * 5e-8, 1e-4 * rng.uniform(0.5, 2), rng.normal() * 1e5
            a1, a2, a3 = f(x1, x2, x3, u, ct, p)
            b1, b2, b3 = f(x1 + 0.5 * h * a1, x2 + 0.5 * h * a2, x3 + 0.5 * h * a3, u, ct, p)
            c1, c2, c3 = f(x1 + 0.5 * h * b1, x2 + 0.5 * h * b2, x3 + 0.5 * h * b3, u, ct, p)
            e1, e2, e3 = f(x1 + h * c1, x2 + h * c2, x3 + h * c3, u, ct, p)
            s = h / 6.0
            want = (
                x1 + s * (a1 + 2 * b1 + 2 * c1 + e1),
                x2 + s * (a2 + 2 * b2 + 2 * c2 + e2),
                x3 + s * (a3 + 2 * b3 + 2 * c3 + e3) + h * w,
            )
            assert rk4_step(x1, x2, x3, u, ct, h, p, w) == want


def test_leakage_coefficient_equation_4():
    f = LeakageFault(onset_s=6.0, alpha=8.0, ct0=2.5e-8)
    t = np.array([0.0, 5.999, 6.0, 6.125, 100.0])
    np.testing.assert_allclose(f.coefficient(t), [0, 0, 0, (1 - np.exp(-1)) * 2.5e-8, 2.5e-8])
    with pytest.raises(UsageError):
        LeakageFault(alpha=0.0)
    with pytest.raises(UsageError):
        LeakageFault(ct0=-1e-9)


def test_paper_literal_saturates_and_cannot_track():
    b = simulate(load_preset("paper-literal"), make_scenario("healthy"), seeds=[0])
    err = b.signal("x1")[0] - b.signal("y_d")[0]
    assert np.sqrt(np.mean(err**2)) > 0.01  # tens of mm (measured 44 mm)
    assert np.mean(np.abs(b.signal("u")[0]) >= 10.0 - 1e-9) > 0.5
    # the load alone needs more than the supply: F_ext / g_a > P_s
    p = load_preset("paper-literal").plant
    assert p.F_ext / p.g_a > p.P_s


def test_paper_tracks(healthy_batch):
    err = healthy_batch.signal("x1") - healthy_batch.signal("y_d")
    late = healthy_batch.time > 1.0
    rms = np.sqrt(np.mean(err[:, late] ** 2, axis=1))
    assert (rms < 1e-4).all()  # measured 0.038 mm
    assert np.abs(healthy_batch.signal("u")).max() < 10.0
    p = load_preset("paper").plant
    assert np.abs(healthy_batch.signal("x3")).max() < 0.8 * p.P_s


def test_preset_file_with_unknown_key_is_refused(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\ng_a = 1.5e-7\nbogus = 1\n")
    with pytest.raises(InputError, match="bogus"):
        load_preset(bad)
    with pytest.raises(UsageError, match="unknown preset"):
        load_preset("no-such-preset")
