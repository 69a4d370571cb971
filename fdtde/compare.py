"""Controller comparison of Section IV: performance indices of eq. (39) per controller.

Index 1 is the RMS tracking error ``y_d − y`` [mm] over the whole run, computed on
the true (simulated) position; index 2 the RMS command [V]. Scenario 1 is
``healthy``, scenario 2 ``leak-abrupt`` (C_t0 = 2.5e-8, α = 8, onset 6 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fdtde.control import make_controller
from fdtde.detect.calibration import CalibrationSettings, calibrate
from fdtde.errors import UsageError
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.params import Preset
from fdtde.residual import Residual
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import SimBatch, simulate

SCENARIO_IDS = {1: "healthy", 2: "leak-abrupt"}
#: Table 2 of the paper: (index 1 [mm], index 2 [V])
PAPER_TABLE2 = {1: {"pid": (0.6031, 1.4671), "bctde": (0.0410, 1.4464), "ftc": (0.0229, 1.3527)},
                2: {"pid": (0.8301, 2.0179), "bctde": (0.3812, 1.9940), "ftc": (0.1824, 1.9776)}}
PAPER_MU = 150.0


def scenario_name(scenario: int | str) -> str:
    """Scenario 1 or 2 of the paper (or a scenario name) to a scenario name."""
    try:
        return SCENARIO_IDS[int(scenario)]
    except (KeyError, ValueError):
        raise UsageError(f"unknown scenario {scenario!r} (the paper's are 1 and 2)") from None


def indices(batch: SimBatch) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (39) per run: RMS tracking error [mm] and RMS command [V]."""
    err = batch.signal("x1") - batch.signal("y_d")
    return np.sqrt(np.mean(err ** 2, axis=1)) * 1e3, np.sqrt(np.mean(batch.signal("u") ** 2, axis=1))


@dataclass
class Comparison:
    """Indices per controller for one scenario, and the first run of each for figures."""

    scenario: int
    preset: str
    seeds: list[int]
    indices: dict[str, tuple[np.ndarray, np.ndarray]]
    traces: dict[str, SimBatch] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: mean and spread over seeds, the paper's value beside ours."""
        out: dict[str, Any] = {"scenario": self.scenario, "preset": self.preset,
                               "seeds": len(self.seeds), "controllers": {}}
        for name, (e, u) in self.indices.items():
            d = {"rms_error_mm": float(np.mean(e)), "rms_effort_v": float(np.mean(u))}
            if len(e) > 1:
                d.update(rms_error_mm_std=float(np.std(e, ddof=1)),
                         rms_effort_v_std=float(np.std(u, ddof=1)))
            paper = PAPER_TABLE2.get(self.scenario, {}).get(name)
            if paper:
                d.update(paper_rms_error_mm=paper[0], paper_rms_effort_v=paper[1])
            out["controllers"][name] = d
        return out


def compare(preset: Preset, scenario: int, controllers: Sequence[str], *, seeds: int = 1,
            gains: dict[str, Any] | None = None, gains_source: str = "defaults",
            model: Preset | None = None, estimator: ResidualEstimator | None = None,
            keep_traces: bool = True) -> Comparison:
    """Simulate every controller on the scenario over ``seeds`` noise seeds.

    Parameters
    ----------
    preset : Preset
        The plant.
    scenario : int
        1 (healthy) or 2 (abrupt leak), as in the paper.
    controllers : sequence of str
        Controller names (see :mod:`fdtde.control`).
    seeds : int
        Number of noise seeds (0 .. seeds-1), the same for every controller.
    gains : dict, optional
        Parsed gains TOML.
    model : Preset, optional
        What the controllers assume (default: the plant), for mismatch studies.
    keep_traces : bool
        Keep the batches (for figures); False keeps only the indices.
    """
    if seeds < 1:
        raise UsageError(f"seeds must be >= 1, got {seeds}")
    scen = make_scenario(scenario_name(scenario))
    ctrls = [make_controller(c, gains, gains_source) for c in controllers]
    seed_list = list(range(seeds))
    result = Comparison(scenario=int(scenario), preset=preset.name, seeds=seed_list, indices={})
    for ctrl in ctrls:
        batch = simulate(preset, scen, seeds=seed_list, controller=ctrl, model=model,
                         estimator=estimator)
        result.indices[ctrl.name] = indices(batch)
        if keep_traces:
            result.traces[ctrl.name] = batch
    return result


def healthy_threshold(preset: Preset, *, seeds: Sequence[int] = (1001, 1002)) -> float:
    """μ by max-margin on healthy FTC runs of fresh seeds (for the δ̂-against-μ figures)."""
    b = simulate(preset, make_scenario("healthy"), seeds=list(seeds))
    est = ResidualEstimator()
    res = [Residual(time=b.time, psi=b.data[i, 5:8].T, delta_hat=b.signal("delta_hat")[i],
                    estimator=est, model=preset) for i in range(len(b))]
    return calibrate(res, [], CalibrationSettings()).mu


def write_figures(cmp: Comparison, out: str | Path, *, mu: float | None = None) -> list[str]:
    """Figures like the paper's Figs. 3-5 and 11 for one scenario; returns the file names."""
    from fdtde.report.compare_figures import (adaptive_gain_figure, controllers_figure,
                                              residual_panel_figure)
    out = Path(out)
    s = cmp.scenario
    names = []
    if cmp.traces:
        names.append(controllers_figure(cmp, out / f"fig_scenario{s}_controllers.png"))
    ftcs = {k: b for k, b in cmp.traces.items() if k.startswith("ftc")}
    if "ftc" in ftcs and mu is not None:
        names.append(residual_panel_figure(ftcs["ftc"], mu, PAPER_MU, s,
                                           out / f"fig_scenario{s}_residual.png"))
    if ftcs:
        names.append(adaptive_gain_figure(ftcs, s, out / f"fig_scenario{s}_adaptive_gain.png"))
    return names
