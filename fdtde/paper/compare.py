"""Controller comparison of Section IV: performance indices of eq. (39) per controller.

Index 1 is the RMS tracking error ``y_d − y`` [mm] over the whole run, computed on
the true (simulated) position; index 2 the RMS command [V]. Scenario 1 is
``healthy``, scenario 2 ``leak-abrupt`` (C_t0 = 2.5e-8, α = 8, onset 6 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Sequence

import numpy as np
import pandas as pd

from fdtde._util.metrics import tracking_indices
from fdtde.control import make_controller
from fdtde.calibration.result import CalibrationSettings
from fdtde.calibration.fitting import calibrate_residuals
from fdtde._util.errors import UsageError
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.params import Preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import SimBatch, simulate

SCENARIO_IDS = {1: "healthy", 2: "leak-abrupt"}
#: Table 2 of the paper: (index 1 [mm], index 2 [V])
PAPER_TABLE2 = {
    1: {"pid": (0.6031, 1.4671), "bctde": (0.0410, 1.4464), "ftc": (0.0229, 1.3527)},
    2: {"pid": (0.8301, 2.0179), "bctde": (0.3812, 1.9940), "ftc": (0.1824, 1.9776)},
}
PAPER_MU = 150.0


def scenario_name(scenario: int | str) -> str:
    """Scenario 1 or 2 of the paper (or a scenario name) to a scenario name."""
    try:
        return SCENARIO_IDS[int(scenario)]
    except (KeyError, ValueError):
        raise UsageError(f"unknown scenario {scenario!r} (the paper's are 1 and 2)") from None


def indices(batch: SimBatch) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (39) per run: RMS tracking error [mm] and RMS command [V] (true position).

    Parameters
    ----------
    batch : SimBatch
        Simulated runs.

    Returns
    -------
    tuple of ndarray
        ``(index1_mm (n,), index2_v (n,))``.
    """
    return tracking_indices(batch["x1"] - batch["y_d"], batch["u"])


@dataclass
class Comparison:
    """Indices per controller for one scenario, and the runs of each for figures.

    Attributes
    ----------
    scenario : int
        1 (healthy) or 2 (abrupt leak).
    preset : str
        Name of the plant preset.
    seeds : list of int
        Noise seeds, the same for every controller.
    indices : dict of str to (ndarray, ndarray)
        Per controller: index 1 [mm] and index 2 [V] per seed.
    traces : dict of str to SimBatch
        The simulated runs (empty unless kept).
    """

    scenario: int
    preset: str
    seeds: list[int]
    indices: dict[str, tuple[np.ndarray, np.ndarray]]
    traces: dict[str, SimBatch] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: mean and spread over seeds, the paper's value beside ours."""
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "preset": self.preset,
            "n_seeds": len(self.seeds),
            "controllers": {},
        }
        for name, (e, u) in self.indices.items():
            d = {"rms_error_mm": float(np.mean(e)), "rms_effort_v": float(np.mean(u))}
            if len(e) > 1:
                d.update(rms_error_mm_std=float(np.std(e, ddof=1)), rms_effort_v_std=float(np.std(u, ddof=1)))
            paper = PAPER_TABLE2.get(self.scenario, {}).get(name)
            if paper:
                d.update(paper_rms_error_mm=paper[0], paper_rms_effort_v=paper[1])
            out["controllers"][name] = d
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """One row per (controller, seed): ``controller, seed, rms_error_mm, rms_effort_v``."""
        rows = [
            (name, seed, float(e[i]), float(u[i]))
            for name, (e, u) in self.indices.items()
            for i, seed in enumerate(self.seeds)
        ]
        return pd.DataFrame(rows, columns=["controller", "seed", "rms_error_mm", "rms_effort_v"])


def compare_preset(
    preset: Preset,
    scenario: int,
    controllers: Sequence[str],
    *,
    n_seeds: int = 1,
    gains: dict[str, Any] | None = None,
    gains_source: str = "defaults",
    model: Preset | None = None,
    estimator: ResidualEstimator | None = None,
    keep_traces: bool = True,
) -> Comparison:
    """Simulate every controller on the scenario over ``n_seeds`` noise seeds.

    Parameters
    ----------
    preset : Preset
        The plant.
    scenario : int
        1 (healthy) or 2 (abrupt leak), as in the paper.
    controllers : sequence of str
        Controller names (see :mod:`fdtde.control`).
    n_seeds : int
        Number of noise seeds (0 .. n_seeds-1), the same for every controller (a bench preset's
        day seeds are the same numbers).
    gains : dict, optional
        Parsed gains TOML.
    model : Preset, optional
        What the controllers assume (default: the plant), for mismatch studies.
    gains_source : str
        Where the gains came from (recorded in the controllers' metadata).
    estimator : ResidualEstimator, optional
        SOED and TDE settings in the loop.
    keep_traces : bool
        Keep the batches (for figures); False keeps only the indices.

    Returns
    -------
    Comparison
    """
    if n_seeds < 1:
        raise UsageError(f"n_seeds must be >= 1, got {n_seeds}")
    scen = make_scenario(scenario_name(scenario))
    ctrls = [make_controller(c, preset.gains(gains), gains_source) for c in controllers]
    seed_list = list(range(n_seeds))
    result = Comparison(scenario=int(scenario), preset=preset.name, seeds=seed_list, indices={})
    for ctrl in ctrls:
        batch = simulate(
            preset, scen, seeds=seed_list, days=seed_list, controller=ctrl, model=model, estimator=estimator
        )
        result.indices[ctrl.name] = indices(batch)
        if keep_traces:
            result.traces[ctrl.name] = batch
    return result


def calibrated_mu(preset: Preset, *, seeds: Sequence[int] = (1001, 1002)) -> float:
    """The study's own threshold: max-margin μ on healthy FTC runs of seeds the comparison does not use.

    This is the paper's calibration step (Section III-B: run the healthy system first,
    set μ above its residual), done explicitly so that the δ̂-against-μ figures show a
    calibrated μ beside the paper's fixed 150.

    Parameters
    ----------
    preset : Preset
        The plant.
    seeds : sequence of int
        Noise seeds of the healthy calibration runs.

    Returns
    -------
    float
    """
    est = ResidualEstimator.from_preset_table(preset.estimator)
    b = simulate(preset, make_scenario("healthy"), seeds=list(seeds), estimator=est)
    return calibrate_residuals(b.residuals(preset, est), [], CalibrationSettings()).mu


def compare(
    scenario: int | str = 1,
    controllers: Sequence[str] = ("pid", "bctde", "ftc"),
    *,
    n_seeds: int = 1,
    preset: str | Preset = "paper",
    gains: str | Path | None = None,
    keep_traces: bool = False,
) -> Comparison:
    """The paper's performance indices (eq. 39) per controller on scenario 1 or 2 (Table 2; ``fdtde compare``).

    Parameters
    ----------
    scenario : {1, 2}
        1: disturbances, no fault; 2: plus the abrupt leak C_t0 = 2.5e-8 at 6 s.
    controllers : sequence of str
        Controller names.
    n_seeds : int
        Noise seeds (mean and spread are reported).
    preset : str or Preset
        The plant.
    gains : path, optional
        Controller gains TOML.
    keep_traces : bool
        Keep the simulated runs (for figures).

    Returns
    -------
    Comparison
    """
    from fdtde.control import load_gains
    from fdtde.model.presets import load_preset

    scenario_name(scenario)
    p = preset if isinstance(preset, Preset) else load_preset(preset)
    return compare_preset(
        p,
        int(scenario),
        list(controllers),
        n_seeds=n_seeds,
        gains=load_gains(gains) if gains else None,
        gains_source=str(gains or "defaults"),
        keep_traces=keep_traces,
    )
