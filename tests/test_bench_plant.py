"""The bench-grade plant: matched to the preset when linearized, its effects each where they belong.

Ground truth: the plant's own equations (fdtde/model/bench.py) evaluated directly, and the
paper's plant (eq. 6) for the bench with every effect switched off.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdtde.model.bench import B_WSP, BenchEffects, bench_rhs, bench_rk4, bulk_modulus
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import day_conditions, simulate

OFF = dict(
    p_air=0.0,
    spool_hz=0.0,
    overlap_v=0.0,
    coulomb_n=0.0,
    stribeck_n=0.0,
    temp_coeff=0.0,
    temp_day_k=0.0,
    warmup_k=0.0,
    p_bias_std=0.0,
    p_lag_s=0.0,
    delay_samples=0.0,
)


@pytest.fixture(scope="module")
def bench():
    return load_preset("bench")


def _with(preset, **changes):
    return dataclasses.replace(preset, bench=dataclasses.replace(preset.bench, **changes))


def test_linearized_bench_has_the_presets_parameters(bench, paper):
    for plant in (bench.plant, paper.plant.replace(g_a=2e-7, h_b=30.0, h_c=1.5e7)):
        lin = bench.bench.linearized(plant)
        for k, v in lin.items():
            assert v == pytest.approx(getattr(plant, k), rel=1e-9), k


def test_the_bench_with_every_effect_off_behaves_like_eq6(bench, paper):
    # with the paper's estimator and gains, not the bench's tuning, so that only the plant differs
    quiet = dataclasses.replace(_with(bench, **OFF), estimator=None, controllers=None)
    a = simulate(quiet, make_scenario("healthy"), seeds=[2])
    b = simulate(paper, make_scenario("healthy"), seeds=[2])
    rms = [np.sqrt(np.mean((r["x1"][0] - r["y_d"][0]) ** 2)) for r in (a, b)]
    peak = [np.max(np.abs(r["delta_hat"][0][r.time >= 1.0])) for r in (a, b)]
    assert rms[0] == pytest.approx(rms[1], rel=0.3) and peak[0] == pytest.approx(peak[1], rel=0.3)


def test_chamber_pressures_are_states_with_their_own_volumes(bench):
    b = bench.bench.pack(bench.plant)
    ps = bench.plant.P_s
    dx = np.empty(5)
    for y in (-0.02, 0.02):  # the same flow, other volumes: P1 + P2 moves
        bench_rhs(np.array([y, 0.005, 0.5 * ps, 0.5 * ps, 2.0]), dx, 2.0, 0.0, 0.0, b)
        assert abs(dx[2] + dx[3]) > 1e3
    bench_rhs(np.array([0.02, 0.005, 0.5 * ps, 0.5 * ps, 2.0]), dx, 2.0, 0.0, 0.0, b)
    hi = dx[2]
    bench_rhs(np.array([-0.02, 0.005, 0.5 * ps, 0.5 * ps, 2.0]), dx, 2.0, 0.0, 0.0, b)
    assert dx[2] > hi  # a smaller chamber 1 pressurizes faster


def test_overlap_passes_no_flow_and_air_softens_low_pressure(bench):
    b = bench.bench.pack(bench.plant)
    ps = bench.plant.P_s
    x = np.array([0.0, 0.0, 0.5 * ps, 0.5 * ps, 0.0])
    ref, dx = np.empty(5), np.empty(5)
    bench_rhs(x, ref, 0.0, 0.0, 0.0, b)
    x[4] = 0.09  # inside the 0.1 V overlap
    bench_rhs(x, dx, 0.09, 0.0, 0.0, b)
    assert dx[2] == ref[2] and dx[3] == ref[3]
    x[4] = 0.5
    bench_rhs(x, dx, 0.5, 0.0, 0.0, b)
    assert dx[2] > ref[2] + 1e3
    assert bulk_modulus(0.5 * ps, b) == pytest.approx(bench.bench.beta_op, rel=1e-12)
    assert bulk_modulus(0.0, b) < 0.2 * bench.bench.beta_op


def test_the_spool_is_an_80_hz_lag(bench):
    b = bench.bench.pack(bench.plant)
    x = np.array([0.0, 0.0, 0.5 * bench.plant.P_s, 0.5 * bench.plant.P_s, 0.0])
    tc = 1.0 / b[B_WSP]
    h = tc / 200
    scratch = np.empty((5, 5))
    for _ in range(200):
        bench_rk4(x, 1.0, 0.0, 0.0, h, b, scratch)
    assert x[4] == pytest.approx(1 - np.exp(-1), rel=1e-6)


def test_day_seeds_set_the_slow_conditions_apart_from_the_noise(bench):
    assert day_conditions(4, bench.bench)[0] == day_conditions(4, bench.bench)[0]
    t3, b3 = day_conditions(3, bench.bench)
    t5, b5 = day_conditions(5, bench.bench)
    assert t3 != t5 and abs(t3) <= bench.bench.temp_day_k and not np.allclose(b3, b5)
    run = simulate(bench, make_scenario("healthy", duration_s=5.0), seeds=[1, 1], days=[3, 5])
    # same noise seed, same state at t = 0, other days: the first logged pressures differ by the biases
    assert run["p1"][1][0] - run["p1"][0][0] == pytest.approx(b5[0] - b3[0], rel=1e-9)
    assert run["p2"][1][0] - run["p2"][0][0] == pytest.approx(b5[1] - b3[1], rel=1e-9)
    assert run.metadata[0]["day"] == 3 and run.metadata[0]["plant_kind"] == "bench"


def test_the_ftc_tracks_the_bench_on_every_day_with_every_profile(bench):
    assert bench.estimator == {"lipschitz": 2.0, "psi3_tc": 0.15} and bench.gains() == {}
    for profile in ("sine", "multisine", "trapezoid", "pick-and-place"):
        r = simulate(bench, make_scenario("healthy", profile=profile, profile_seed=1), seeds=[1] * 6, days=range(6))
        rms = np.sqrt(np.mean((r["x1"] - r["y_d"]) ** 2, axis=1))
        assert rms.max() < 1e-4, (profile, rms)
        assert r.metadata[0]["estimator"]["psi3_tc"] == 0.15


def test_a_lipschitz_constant_below_the_references_jerk_makes_the_ftc_hunt_on_a_warm_day(bench, caplog):
    """Pick-and-place's short moves reach 1.5 m/s³: at L = 1 the SOED's velocity lags at them and on
    the warm day seed 0 (+8.5 K) the FTC falls into the ±10 V limit cycle ~20 s in; at the preset's
    L = 2 it holds. Ground truth: the plant's true position against the reference; the loop warns."""
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.soed import Soed

    scen = make_scenario("healthy", profile="pick-and-place", profile_seed=0, duration_s=60.0)
    est = ResidualEstimator.from_preset_table(bench.estimator)
    assert est.soed.lipschitz == 2.0
    at = {}
    from fdtde._util.logonce import ONCE

    for lip in (1.0, 2.0):
        caplog.clear()
        ONCE.reset()  # a warning is said once per cause per process: this test asks for it afresh
        e = dataclasses.replace(est, soed=Soed(lipschitz=lip))
        r = simulate(bench, scen, seeds=[0], days=[0], estimator=e)
        at[lip] = (
            float(np.mean(np.abs(r["u"][0]) > 0.98 * bench.plant.u_max)),
            float(np.sqrt(np.mean((r["x1"][0] - r["y_d"][0]) ** 2))),
            any("above the SOED's Lipschitz constant" in m for m in caplog.messages),
        )
    assert at[1.0][0] > 0.2 and at[1.0][1] > 5e-4 and at[1.0][2], at
    assert at[2.0][0] == 0.0 and at[2.0][1] < 1e-4 and not at[2.0][2], at


def test_the_fused_psi3_time_constant_decides_whether_a_damping_mismatch_is_survived(paper):
    """Eq. (6) with 17 % less damping than the model: 0.05 s limit-cycles, 0.1 s holds (the bench preset's)."""
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.model.params import I_FC, I_GB, I_KF

    true = paper.plant.pack()[None, :].copy()
    true[0, [I_GB, I_KF, I_FC]] *= 0.83
    rms = {}
    for tc in (0.05, 0.1):
        r = simulate(
            paper,
            make_scenario("healthy"),
            seeds=[1],
            plant_params=true,
            model_params=paper.plant.pack()[None, :],
            estimator=ResidualEstimator(psi3_tc=tc),
        )
        rms[tc] = float(np.sqrt(np.mean((r["x1"] - r["y_d"]) ** 2)))
    assert rms[0.05] > 1e-3 and rms[0.1] < 2e-5, rms


def test_a_bench_preset_refuses_nonsense(tmp_path):
    from fdtde._util.errors import InputError

    with pytest.raises(Exception, match="delay_samples must be 0 or 1"):
        BenchEffects(delay_samples=2.0)
    p = tmp_path / "b.toml"
    p.write_text(
        'name = "x"\n[plant]\ng_a = 1.5e-7\ng_b = 100\nh_a = 1.6e5\nh_b = 50\nh_c = 2e7\nk_t = 3.2e-8\n'
        "P_s = 16e6\nf_c = 10\nF_ext = 0\nk_f = 10\nQ_Li = 1.4e-10\n[bench]\ncolour = 1\n"
    )
    with pytest.raises(InputError, match="unknown \\[bench\\] key"):
        load_preset(p)


def test_jittered_time_stamps_are_read_as_samples_taken_on_time(tmp_path):
    """The bench's logger stamps samples with 0.2 ms jitter; replaying its log gives the in-loop δ̂ exactly."""
    import fdtde
    from fdtde._util.errors import InputError
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import compute_residual
    from fdtde.io.mcap.writer import write_run
    from fdtde.io.run import Run

    run = fdtde.simulate(preset="bench", duration_s=10.0, seed=4, day=2)
    steps = np.diff(run.time)
    assert steps.max() - steps.min() > 0.2 * 0.005  # far beyond the 1 % a uniform log allows
    write_run(run, tmp_path / "j.mcap")
    back = fdtde.load_log(tmp_path / "j.mcap")
    res = compute_residual(back, estimator=ResidualEstimator.from_dict(back.metadata["estimator"]))  # the loop's
    np.testing.assert_array_equal(res.delta_hat, run["delta_hat"])
    dropped = Run(
        time=np.delete(run.time, 500),
        signals={k: np.delete(v, 500) for k, v in run.signals.items()},
        metadata=run.metadata,
    )
    with pytest.raises(InputError, match="missing or extra"):
        compute_residual(dropped)
