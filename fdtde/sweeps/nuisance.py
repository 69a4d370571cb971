"""Nuisance variation of sweep runs: parameter spread and load steps, drawn per run from its seed.

Healthy runs for false-alarm statistics and faulty runs alike get, when nuisance is
on: each of ``g_a, g_b, h_a, h_b, h_c`` of the plant scaled by an independent
factor uniform in ``1 ± SPREAD``, and one step of the external load per unit mass,
``ΔF_ext ~ U(−LOAD_STEP, LOAD_STEP)`` N/kg at a time uniform in the run. Pressure
noise and quantization come from the preset.

By default the controller and the estimator assume each run's own parameters (a
population of units, each identified); with ``mismatch`` they keep the nominal
model. The paper's FTC is sensitive to that: with the nominal model, 5 % of 200
healthy runs fall into limit cycles (max |δ̂| above 100, tracking error above
0.1 mm), which any detector rightly flags (see the robustness table of the
reproduction report: the FTC degrades first when it underestimates g_a).
``LOAD_STEP`` is 0.1 N/kg because the ``paper`` preset peaks at 10.4 MPa of the
16 MPa supply: with ±0.3 N/kg on top of the spread, runs reached the supply
pressure and lost control authority (measured: max |δ̂| over 500 in half the runs).
"""

from __future__ import annotations

import numpy as np

from fdtde.model.params import I_GA, I_GB, I_HA, I_HB, I_HC, I_HD, I_KT, EhaParams

SPREAD = 0.10
LOAD_STEP = 0.1
SPREAD_FIELDS = (I_GA, I_GB, I_HA, I_HB, I_HC)


def draw(seeds: list[int], plant: EhaParams, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-run packed plant parameters and load steps from each run's seed.

    Parameters
    ----------
    seeds : list of int
        One per run.
    plant : EhaParams
        The nominal plant.
    duration_s : float
        Run length [s] (the load step falls inside it).

    Returns
    -------
    tuple of ndarray
        ``(plant_params (n, P), load_steps (n, 2))``.
    """
    base = plant.pack()
    params = np.tile(base, (len(seeds), 1))
    steps = np.empty((len(seeds), 2))
    for i, seed in enumerate(seeds):
        rng = np.random.default_rng([int(seed), 7])  # a stream apart from the noise's
        for j in SPREAD_FIELDS:
            params[i, j] = base[j] * (1.0 + rng.uniform(-SPREAD, SPREAD))
        steps[i] = rng.uniform(0.0, duration_s), rng.uniform(-LOAD_STEP, LOAD_STEP)
    # h_d = h_a / k_t follows h_a
    params[:, I_HD] = params[:, I_HA] / params[:, I_KT]
    return params, steps
