"""TDE: δ̂ tracks the true lumped disturbance; offline replay equals the in-loop residual."""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import compute_residual
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


def _tracking_error(batch):
    # δ̂_k averages δ over [t_{k-1}, t_k]: compare with the mid-interval value.
    dh = batch.signal("delta_hat")[:, 1:]
    d = batch.signal("delta")
    mid = 0.5 * (d[:, 1:] + d[:, :-1])
    late = batch.time[1:] > 1.0
    return (dh - mid)[:, late], d[:, 1:][:, late]


def test_tracks_true_delta_with_ideal_sensors(noise_free):
    for scen in ("healthy", "leak-abrupt"):
        err, d = _tracking_error(simulate(noise_free, make_scenario(scen), seeds=[0]))
        # measured: max 0.15 (healthy) and 0.72 (at the leak onset) against |δ| up to 50
        assert np.max(np.abs(err)) < 1.0
        assert np.sqrt(np.mean(err**2)) < 0.01 * np.sqrt(np.mean(d**2)) + 0.1


def test_tracks_true_delta_with_quantization_and_noise(healthy_batch, leak_batch):
    for batch in (healthy_batch, leak_batch):
        err, d = _tracking_error(batch)
        # measured: RMS 2.1, max 6.5, against an RMS δ of 18 (healthy) to 28 (leak)
        assert np.sqrt(np.mean(err**2)) < 3.0
        assert np.max(np.abs(err)) < 10.0


def test_offline_replay_reproduces_the_in_loop_residual(leak_batch):
    run = leak_batch.run(0)
    res = compute_residual(run)
    np.testing.assert_array_equal(res.delta_hat, run["delta_hat"])
    np.testing.assert_array_equal(res.psi[:, 1], run["psi2"])


def test_psi3_sources_measured(paper):
    # eq. (19) takes ψ3 from the SOED alone; at 5 ms and 5 µm that is noisy and slow.
    # Measured (healthy, seed 0): max |δ̂| fused 30, model 30, soed 500; RMS tracking
    # error fused 0.005 mm, model 0.038 mm, soed 1.3 mm.
    peak, rms, s_med = {}, {}, {}
    for src in ("fused", "model", "soed"):
        b = simulate(paper, make_scenario("healthy"), seeds=[0], estimator=ResidualEstimator(psi3=src))
        late = b.time > 1
        peak[src] = np.abs(b.signal("delta_hat")[0, late]).max()
        rms[src] = np.sqrt(np.mean((b.signal("x1") - b.signal("y_d"))[0, late] ** 2))
        s_med[src] = np.median(np.abs(b.signal("s")[0, late]))
    assert peak["soed"] > 10 * peak["fused"]
    assert peak["fused"] < 1.1 * peak["model"]
    assert rms["fused"] < 0.5 * rms["model"] and rms["fused"] < 0.05 * rms["soed"]
    assert s_med["model"] > 10 * s_med["fused"]  # the d1 bias of the model-only ψ3


def test_damping_adaptation_corrects_the_fused_acceleration(paper):
    """Eq. (6)'s model acceleration lacks k_f + f_c; adapting the damping cuts the FTC's multisine error (19 → 6 µm)."""
    import numpy as np
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.sim.scenarios import make_scenario
    from fdtde.sim.simulate import simulate

    rms = {}
    for tc in (0.0, 5.0):
        r = simulate(
            paper,
            make_scenario("healthy", profile="multisine", duration_s=30),
            seeds=[1],
            estimator=ResidualEstimator(psi3_tc=0.1, damping_tc=tc),
        )
        rms[tc] = float(np.sqrt(np.mean((r["x1"] - r["y_d"]) ** 2)))
    assert rms[5.0] < 0.5 * rms[0.0], rms
    assert ResidualEstimator.from_dict(ResidualEstimator(damping_tc=5.0).to_dict()).damping_tc == 5.0


@pytest.mark.parametrize("settings", [{}, {"damping_tc": 2.0, "command_delay": 1}])
def test_a_record_in_chunks_gives_the_whole_record_bit_for_bit(settings):
    """Chunks cut anywhere (one sample, a few, thousands) continue the estimator exactly (issue 12 §1)."""
    from fdtde.estimation.lumped_tde import EstimatorState
    from fdtde.model.presets import load_preset as _load
    from fdtde.sim.scenarios import make_scenario as _scen
    from fdtde.sim.simulate import simulate as _sim

    bench = _load("bench")
    run = _sim(bench, _scen("leak-abrupt", duration_s=20.0, profile="multisine"), seeds=[3], days=[1]).run(0)
    est = ResidualEstimator.from_preset_table({**(bench.estimator or {}), **settings})
    y, pl, u = run["y"], run["p1"] - run["p2"], run["u"]
    whole = est.run(y, pl, u, params=bench.plant.pack(), dt=0.005)
    rng = np.random.default_rng(0)
    cuts = np.unique(np.concatenate([[0, 1, 2, 3, 17, 4000], rng.integers(0, y.size, 40), [y.size]]))
    state, parts = EstimatorState(), []
    for a, b in zip(cuts[:-1], cuts[1:]):
        parts.append(est.run_chunk(state, y[a:b], pl[a:b], u[a:b], params=bench.plant.pack(), dt=0.005))
    assert state.samples == y.size
    np.testing.assert_array_equal(np.concatenate(parts), whole)
