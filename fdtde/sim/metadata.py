"""What a simulated run's log says of itself: its preset, model, scenario, seed, controller, estimator.

The parts every run of a batch shares (the presets, the reference, the controller and the estimator)
are built once per batch and shared by the runs' dictionaries, not copied: a sweep's chunk of 50
runs spent 0.9 ms a run (of its 18) building them again for each run.
"""

from __future__ import annotations

from typing import Any

from fdtde._util.version import __version__
from fdtde.sim.scenarios import Scenario


def batch_metadata(
    preset: Any, model: Any, scenario: Scenario, controller: Any, estimator: Any, *, substeps: int, tau: float
) -> dict[str, Any]:
    """What every run of a batch says alike.

    Parameters
    ----------
    preset, model : Preset
        The plant simulated and the model its controller assumed.
    scenario : Scenario
        Any of the batch's scenarios (they share one reference).
    controller : Controller
    estimator : ResidualEstimator
    substeps : int
        RK4 steps per sample period.
    tau : float
        Sample period [s].

    Returns
    -------
    dict
    """
    return {
        "source": "simulation",
        "software_version": __version__,
        "preset": preset.to_dict(),
        "model": model.to_dict(),
        "reference": scenario.reference.to_dict(),
        "controller": controller.to_dict(),
        "estimator": estimator.to_dict(),
        "substeps": substeps,
        "sample_period_s": tau,
        "plant_kind": "bench" if preset.bench is not None else "eq6",
    }


def run_metadata(common: dict[str, Any], scenario: Scenario, seed: int, day: int | None) -> dict[str, Any]:
    """One run's metadata: ``common`` (shared, not copied) and its own scenario, seed and day.

    Parameters
    ----------
    common : dict
        :func:`batch_metadata`.
    scenario : Scenario
    seed : int
    day : int or None
        The bench's day (None: not a bench preset).

    Returns
    -------
    dict
        The keys in the order logs have always listed them.
    """
    c = common
    md = {
        "source": c["source"],
        "software_version": c["software_version"],
        "preset": c["preset"],
        "model": c["model"],
        "scenario": scenario.name,
        "duration_s": scenario.duration_s,
        "seed": int(seed),
        "healthy": scenario.healthy,
        "fault": scenario.fault.to_dict(),
        "faults": [f.to_dict() for f in scenario.fault_specs()],
        "reference": c["reference"],
        "controller": c["controller"],
        "estimator": c["estimator"],
        "substeps": c["substeps"],
        "sample_period_s": c["sample_period_s"],
        "plant_kind": c["plant_kind"],
    }
    if day is not None:
        md["day"] = day
    return md
