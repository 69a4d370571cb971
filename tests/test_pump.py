"""The pump-controlled plant (``kind = "pump"``) against ground truth computed here.

Linearization, the flow balance, steady-state flow, the chamber split, the normalized form's g
and f against finite differences of the plant, identification recovering a simulated pump rig
within 5 % and refusing one whose input does not drive it. docs/model.md, "Pump-controlled".
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import fdtde
from fdtde.estimation.fbl import input_gain, virtual_input
from fdtde.model.params import EhaParams
from fdtde.model.plant import derivatives, free_run, input_factor
from fdtde.model.presets import load_preset, preset_from_dict
from fdtde.model.sensors import chambers

PUMP = EhaParams(
    kind="pump", g_a=4.5e-7, g_b=50.0, h_a=1.0e4, h_b=0.2, h_c=6.8e8, k_t=1e-8, P_s=8e6, f_c=0.0,
    F_ext=0.0, k_f=0.0, Q_Li=0.0, u_max=2000.0, stroke=0.05, area_ratio=0.6, charge_p=5e5,
)  # fmt: skip
RIG = {
    "name": "pump-sim",
    "plant": {
        "kind": "pump", "g_a": 4.5e-7, "g_b": 50.0, "h_a": 1.0e4, "h_b": 0.2, "h_c": 6.8e8, "k_t": 1e-8,
        "P_s": 8e6, "f_c": 0.5, "friction_v": 1e-3, "F_ext": 0.0, "k_f": 0.0, "Q_Li": 0.0, "u_max": 2000.0,
        "stroke": 0.05, "charge_p": 5e5,
    },
    "sensors": {"sample_period": 0.001, "position_quantum": 5e-6, "pressure_noise_std": 2e4},
    "controllers": {"pid": {"kp": 160000.0, "ki": 0.0, "kd": 0.0}},
}  # fmt: skip


def test_the_input_gain_is_a_constant_and_the_plants_derivative_in_u():
    p = PUMP.pack()
    for x3 in (-3e6, 0.0, 2e6, 6e6):
        x = np.array([[0.01, 0.005, x3]])
        du = 5.0
        fd = (derivatives(x, 300.0 + du, 0.0, PUMP) - derivatives(x, 300.0 - du, 0.0, PUMP))[0, 2] / (2 * du)
        assert fd == pytest.approx(PUMP.h_a, rel=1e-9)
        assert input_gain(x3, 1.0, p) == pytest.approx(PUMP.g_a * PUMP.h_a, rel=1e-12)
        assert input_gain(x3, -1.0, p) == pytest.approx(PUMP.g_a * PUMP.h_a, rel=1e-12)
    assert np.all(input_factor(np.array([-5e6, 0.0, 5e6]), np.array([1.0, -1.0, 1.0]), PUMP) == 1.0)
    # a valve's gain does depend on the load pressure (the same numbers, kind eq6)
    valve = PUMP.replace(kind="eq6", area_ratio=1.0)
    assert input_gain(6e6, 1.0, valve.pack()) < input_gain(-6e6, 1.0, valve.pack())


def test_v_of_the_normalized_form_is_the_jerk_of_the_plant_by_finite_differences():
    """ψ3 = g_a·x3 − g_b·x2 differentiated along a trajectory equals v = f(x) + g·u (no disturbance)."""
    x0 = np.array([[0.002, 0.004, 1.5e6]])
    u = np.full((1, 400), 350.0)
    tau = 1e-5
    traj = free_run(x0, u, PUMP, tau, substeps=4)[0]
    psi3 = PUMP.g_a * traj[:, 2] - PUMP.g_b * traj[:, 1]
    jerk_fd = (psi3[2:] - psi3[:-2]) / (2 * tau)
    v = np.array([virtual_input(x[1], x[2], 350.0, PUMP.pack()) for x in traj[1:-1]])
    assert np.allclose(jerk_fd, v, rtol=1e-5, atol=1e-6 * np.abs(v).max())


def test_the_linearization_is_the_jacobian_of_the_plant():
    x = np.array([0.01, 0.003, 2e6])
    J = np.empty((3, 3))
    for j in range(3):
        h = 1e-7 * max(abs(x[j]), 1.0) if j < 2 else 10.0
        e = np.zeros(3)
        e[j] = h
        J[:, j] = (derivatives(x + e, 300.0, 0.0, PUMP) - derivatives(x - e, 300.0, 0.0, PUMP))[0] / (2 * h)
    A = np.array([[0.0, 1.0, 0.0], [0.0, -PUMP.g_b, PUMP.g_a], [0.0, -PUMP.h_c, -PUMP.h_b]])
    assert np.allclose(J, A, rtol=1e-6, atol=1e-9)
    assert np.all(np.linalg.eigvals(A)[1:].real < 0)  # damped (one integrator: position)


def test_steady_state_pump_flow_equals_piston_flow_and_the_volume_balance_closes():
    p = PUMP.replace(h_b=0.0)
    u = 400.0
    traj = free_run(np.zeros((1, 3)), np.full((1, 20000), u), p, 1e-3)[0]
    # no leakage: at steady state the pump's flow goes into the piston, ẏ = h_a·u/h_c
    assert traj[-1, 1] == pytest.approx(p.h_a * u / p.h_c, rel=1e-6)
    assert traj[-1, 2] == pytest.approx(p.g_b * traj[-1, 1] / p.g_a, rel=1e-6)
    # with leakage: Δ P_L + h_c·Δy + h_b·∫P_L dt = h_a·∫u dt (trapezoid of the RK4 states)
    tr = free_run(np.zeros((1, 3)), np.full((1, 5000), u), PUMP, 1e-4, substeps=10)[0]
    lhs = tr[-1, 2] - tr[0, 2] + PUMP.h_c * (tr[-1, 0] - tr[0, 0]) + PUMP.h_b * np.trapezoid(tr[:, 2], dx=1e-4)
    rhs = PUMP.h_a * u * 1e-4 * (tr.shape[0] - 1)
    assert lhs == pytest.approx(rhs, rel=1e-6)


def test_the_chamber_split_holds_the_low_side_at_the_charge_pressure():
    p = PUMP.pack()
    for pl in (-4e6, -1e5, 0.0, 3e6):
        pa, pb = chambers(pl, p)
        assert pa - PUMP.area_ratio * pb == pytest.approx(pl, abs=1e-6)
        assert min(pa, pb) == pytest.approx(PUMP.charge_p)
    assert PUMP.load_pressure(np.array([3e6]), np.array([1e6]))[0] == pytest.approx(3e6 - 0.6e6)
    eq6 = PUMP.replace(kind="eq6", area_ratio=1.0)
    a, b = np.array([3e6, 1e6]), np.array([1e6, 2e6])
    assert np.array_equal(eq6.load_pressure(a, b), a - b)  # bit for bit p1 − p2


def test_a_position_dependent_load_holds_its_pressure_at_rest():
    p = PUMP.replace(load_k=40.0, load_y=0.01, F_ext=0.3, h_b=0.0)
    for y in (0.005, 0.03):
        x = np.array([[y, 0.0, (0.3 + 40.0 * max(y - 0.01, 0.0)) / p.g_a]])
        assert derivatives(x, 0.0, 0.0, p)[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_the_preset_kind_is_checked_and_shipped():
    assert load_preset("real-eha").plant.kind == "pump"
    assert load_preset("bench").plant.kind == "bench" and load_preset("paper").plant.kind == "eq6"
    bad = {**RIG, "plant": {**RIG["plant"], "kind": "piston"}}
    with pytest.raises(fdtde.InputError if hasattr(fdtde, "InputError") else Exception, match="kind"):
        preset_from_dict(bad, source="t")
    with pytest.raises(Exception, match="bench"):
        preset_from_dict({**RIG, "plant": {**RIG["plant"], "kind": "bench"}}, source="t")


def _sim_rig(n_per_level: int = 3, shuffle: bool = False):
    base = preset_from_dict(RIG, source="t")
    runs, groups = [], []
    for i, (F, k) in enumerate([(0.5, 20.0)] * n_per_level + [(1.5, 60.0)] * n_per_level):
        pre = replace(base, plant=base.plant.replace(F_ext=F, load_k=k))
        prof = ("trapezoid", "pick-and-place", "multisine")[i % 3]
        runs.append(fdtde.simulate(preset=pre, controller="pid", profile=prof, duration_s=20, seed=i))
        groups.append(str(F))
    if shuffle:  # each run's command replaced by another run's: the input does not drive the rig
        us = [r.signals["u"] for r in runs]
        for r, u in zip(runs, us[1:] + us[:1]):
            r.signals["u"] = u
    return base, runs, groups


def test_identification_recovers_a_simulated_pump_rig_within_5_percent():
    from fdtde.identification.pump import identify_pump

    base, runs, groups = _sim_rig()
    res = identify_pump(runs, groups=groups, names=[str(i) for i in range(len(runs))])
    assert res.trusted, res.refused
    for k in ("h_a", "h_c", "h_b"):
        assert res.estimates[k] == pytest.approx(getattr(base.plant, k), rel=0.05), k
        lo, hi = res.ci95[k]
        assert lo < res.estimates[k] < hi
    assert res.estimates["b_A"] * base.plant.g_a == pytest.approx(base.plant.g_b, rel=0.05)
    assert res.estimates["c_A"] * base.plant.g_a == pytest.approx(base.plant.f_c, rel=0.05)
    assert res.estimates["area_ratio"] == 1.0 and res.input == "u"
    assert any("moving mass" in n for n in res.not_identified)
    assert res.held_out_r2["model_fit"] > 0.95


def test_identification_refuses_a_rig_its_input_does_not_drive():
    from fdtde.identification.pump import identify_pump

    _, runs, groups = _sim_rig(shuffle=True)
    res = identify_pump(runs, groups=groups, names=[str(i) for i in range(len(runs))])
    assert not res.trusted
    assert any("explains a median" in r for r in res.refused), res.refused


def test_the_pump_loop_simulates_with_the_rigs_proportional_controller():
    base = preset_from_dict(RIG, source="t")
    run = fdtde.simulate(preset=base, controller="pid", profile="trapezoid", duration_s=10, seed=0)
    e = run["y_d"] - run["y"]
    # a proportional loop on a pump: steady ramps leave an error of speed / (kp·h_a/h_c) (type-1 plant)
    ramp = np.max(np.abs(np.gradient(run["y_d"], run.time)))
    assert np.max(np.abs(e)) == pytest.approx(ramp / (1.6e5 * base.plant.h_a / base.plant.h_c), rel=0.3)
    pa, pb = run["p1"], run["p2"]
    assert np.all(np.minimum(pa, pb) < base.plant.charge_p + 1.5e5)  # one side at the charge pressure, noise aside
