"""The robustness study's runs: in-loop residuals, or replayed offline with other estimator settings.

Ground truth: fdtde's own offline replay of the same simulated log (``compute_residual``), which a
bench's log gets; the in-loop residual is the replay with the loop's settings, bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipelines.robustness.study import _runs
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import compute_residual
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


def test_replayed_residuals_are_the_offline_replay_of_the_log():
    bench = load_preset("bench")
    # the study replays with the preset's [detection] (the bench's: damping_tc 30) on the loop's estimator
    replayed = _runs(bench, bench, "multisine", [0], [7], 10.0, None, 0.0, 1)
    undamped = _runs(bench, bench, "multisine", [0], [7], 10.0, None, 0.0, 1, replay={"damping_tc": 0.0})
    est = ResidualEstimator.from_preset_table(bench.estimator)
    scen = make_scenario("healthy", duration_s=10.0, profile="multisine", profile_seed=1)
    run = simulate(bench, scen, seeds=[7], days=[0], model=bench, estimator=est).run(0)
    damped = compute_residual(run, preset=bench, estimator=dataclasses.replace(est, damping_tc=30.0))
    np.testing.assert_array_equal(replayed[0].delta_hat, damped.delta_hat)
    np.testing.assert_array_equal(undamped[0].delta_hat, compute_residual(run, preset=bench, estimator=est).delta_hat)
    assert replayed[0].estimator.damping_tc == 30.0 and undamped[0].estimator.damping_tc == 0.0
    assert not np.array_equal(replayed[0].delta_hat, undamped[0].delta_hat)
