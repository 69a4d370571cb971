"""TDE: δ̂ tracks the true lumped disturbance; offline replay equals the in-loop residual."""

from __future__ import annotations

import numpy as np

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
        assert np.sqrt(np.mean(err ** 2)) < 0.01 * np.sqrt(np.mean(d ** 2)) + 0.1


def test_tracks_true_delta_with_quantization_and_noise(healthy_batch, leak_batch):
    for batch in (healthy_batch, leak_batch):
        err, d = _tracking_error(batch)
        # measured: RMS 2.1, max 6.5, against an RMS δ of 18 (healthy) to 28 (leak)
        assert np.sqrt(np.mean(err ** 2)) < 3.0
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
        b = simulate(paper, make_scenario("healthy"), seeds=[0],
                     estimator=ResidualEstimator(psi3=src))
        late = b.time > 1
        peak[src] = np.abs(b.signal("delta_hat")[0, late]).max()
        rms[src] = np.sqrt(np.mean((b.signal("x1") - b.signal("y_d"))[0, late] ** 2))
        s_med[src] = np.median(np.abs(b.signal("s")[0, late]))
    assert peak["soed"] > 10 * peak["fused"]
    assert peak["fused"] < 1.1 * peak["model"]
    assert rms["fused"] < 0.5 * rms["model"] and rms["fused"] < 0.05 * rms["soed"]
    assert s_med["model"] > 10 * s_med["fused"]      # the d1 bias of the model-only ψ3


def test_damping_adaptation_corrects_the_fused_acceleration(paper):
    """Eq. (6)'s model acceleration lacks k_f + f_c; adapting the damping cuts the FTC's multisine error (19 → 6 µm)."""
    import numpy as np
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.sim.scenarios import make_scenario
    from fdtde.sim.simulate import simulate
    rms = {}
    for tc in (0.0, 5.0):
        r = simulate(paper, make_scenario("healthy", profile="multisine", duration=30), seeds=[1],
                     estimator=ResidualEstimator(psi3_tc=0.1, damping_tc=tc))
        rms[tc] = float(np.sqrt(np.mean((r["x1"] - r["y_d"]) ** 2)))
    assert rms[5.0] < 0.5 * rms[0.0], rms
    assert ResidualEstimator.from_dict(ResidualEstimator(damping_tc=5.0).to_dict()).damping_tc == 5.0
