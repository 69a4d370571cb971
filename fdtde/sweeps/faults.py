"""Diagnosis measured: confusion matrix, isolation delay and size error over simulated faults.

:func:`run_diagnosis_study` calibrates a detector on healthy runs (as the robustness study does),
injects every fault of :mod:`fdtde.model.faults` at three sizes spanning its detectability into
``runs`` runs per cell (held-out days and noise seeds, the profiles alternating), diagnoses each
with :func:`fdtde.diagnosis.bank.diagnose` and counts:

* the **confusion matrix**: true fault and size (and ``healthy``) × answer (a fault, ``healthy``,
  ``unknown``); an ``unknown`` whose ``indistinguishable`` pair holds the true fault and that
  :mod:`fdtde.diagnosis.isolability` calls confusable is counted apart as *indistinguishable*, not as
  an error;
* per cell: share correct, share detected, median isolation delay after the first alarm and after
  the onset, median relative size error of the correct answers (against the size at the end of the
  fitted window, ``size·(1 − e^{−α·t})``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Callable, Sequence

import numpy as np

from fdtde.calibration.result import Calibration
from fdtde.diagnosis.settings import DEFAULT as DIAGNOSIS_DEFAULT
from fdtde.diagnosis.isolability import structural
from fdtde.model.faults import ALL, FaultSpec
from fdtde.model.params import Preset
from fdtde.sim.scenarios import fault_scenario, make_scenario
from fdtde.sim.simulate import simulate

#: day seeds of the studies' healthy calibration runs (each profile once a day): on the bench their oil is
#: +9.1, -0.1, +8.7, -9.8, -8.8, -3.3 K from nominal, spanning the held-out days' -8.9 .. +7.3 K (days 0-2
#: alone, +9 .. 0 K, never reached the cold days: docs/detection.md)
CALIBRATION_DAYS = (0, 1, 2, 3, 4, 5)

#: three sizes per fault, small to large (below, near and above what the bench's detectors see)
SIZES: dict[str, tuple[float, float, float]] = {
    "internal-leakage": (1e-8, 2.5e-8, 5e-8),
    "external-leakage": (1e-9, 3e-9, 1e-8),
    "valve-gain-loss": (0.1, 0.3, 0.5),
    "supply-pressure-drop": (0.1, 0.2, 0.4),
    "friction-increase": (1.2, 1.5, 3.0),
    "pressure-sensor-bias": (1e5, 3e5, 1e6),
    "position-sensor-drift": (1e-4, 5e-4, 1e-3),
}


@dataclass(frozen=True)
class DiagnosisDesign:
    """What the study runs.

    Parameters
    ----------
    faults : tuple of str
        Faults injected (default all).
    runs : int
        Runs per (fault, size) cell.
    healthy_runs : int
        Healthy runs.
    duration_s, onset_s, alpha : float
        Run length [s], fault onset [s] and evolution rate [1/s].
    profiles : tuple of str
        Reference profiles, alternating over the runs.
    days : tuple of int
        Held-out day seeds, alternating.
    window_s : float
        Diagnosis window after the first alarm [s].
    unseen_profiles : tuple of str
        Profiles the calibration never saw, each run healthy ``unseen_runs`` times (false diagnoses
        where the healthy logs did not reach).
    unseen_runs : int
        Healthy runs per unseen profile.
    """

    faults: tuple[str, ...] = ALL
    runs: int = 50
    healthy_runs: int = 3000
    duration_s: float = 20.0
    onset_s: float = 6.0
    alpha: float = 8.0
    profiles: tuple[str, ...] = ("multisine", "pick-and-place")
    days: tuple[int, ...] = tuple(range(100, 110))
    window_s: float = DIAGNOSIS_DEFAULT.window_s
    unseen_profiles: tuple[str, ...] = ("trapezoid", "sine")
    unseen_runs: int = 500


@dataclass
class DiagnosisStudy:
    """Results: the confusion matrix and per-cell metrics, with run counts."""

    design: dict[str, Any]
    confusion: dict[str, dict[str, int]] = field(default_factory=dict)
    cells: list[dict[str, Any]] = field(default_factory=list)
    #: what :func:`diagnosis_sweep` ran on: the detector, its μ and the preset (None in a study)
    detector: str | None = None
    mu: float | None = None
    preset: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``detector``, ``mu``, ``preset`` where known)."""
        doc = {"design": self.design, "confusion": self.confusion, "cells": self.cells}
        return doc | {k: v for k, v in (("detector", self.detector), ("mu", self.mu), ("preset", self.preset)) if v}


def _confusable(two_chambers: bool) -> set[frozenset]:
    return {frozenset((a, b)) for a, b, v in structural(two_chambers)["pairs"] if v != "isolable"}


def run_diagnosis_study(
    plant: Preset,
    calibration: Calibration,
    design: DiagnosisDesign = DiagnosisDesign(),
    *,
    progress: Callable[[str], None] | None = None,
) -> DiagnosisStudy:
    """Inject, diagnose, count (module docstring).

    Parameters
    ----------
    plant : Preset
        The simulated plant.
    calibration : Calibration
        The detector the diagnosis starts from.
    design : DiagnosisDesign
        What to run.
    progress : callable, optional
        Called with a short message per cell.

    Returns
    -------
    DiagnosisStudy
    """
    say = progress or (lambda _m: None)
    confusable = _confusable(plant.bench is not None)
    out = DiagnosisStudy(design=dataclasses.asdict(design))
    answers = list(ALL) + ["healthy", "unknown", "indistinguishable"]
    cells = (
        [("healthy", 0.0, design.profiles, "healthy")]
        + [("healthy", 0.0, (p,), f"healthy, unseen {p}") for p in design.unseen_profiles]
        + [(f, s, design.profiles, f"{f} {s:g}") for f in design.faults for s in SIZES[f]]
    )
    for name, size, profiles, label in cells:
        say(label)
        n = (design.healthy_runs if label == "healthy" else design.unseen_runs) if name == "healthy" else design.runs
        row = out.confusion.setdefault(label, {a: 0 for a in answers})
        iso_alarm, iso_onset, errs, detected, by_bank = [], [], [], 0, 0
        for j, p in enumerate(profiles):
            idx = list(range(j, n, len(profiles)))
            if not idx:
                continue
            specs = [] if name == "healthy" else [FaultSpec(name, size, design.alpha, design.onset_s)]
            scen = (
                make_scenario("healthy", duration_s=design.duration_s, profile=p, profile_seed=j + 1)
                if not specs
                else fault_scenario(specs, duration_s=design.duration_s, profile=p, profile_seed=j + 1)
            )
            days = [design.days[i % len(design.days)] for i in idx]
            seeds = [10_000 * (1 + ALL.index(name) if name != "healthy" else 0) + i for i in idx]
            batch = simulate(plant, scen, seeds=seeds, days=days)
            for k in range(len(idx)):
                d = calibration.diagnose(batch.run(k), window_s=design.window_s)
                ans = d.diagnosis
                if ans == "unknown" and name in d.indistinguishable and frozenset(d.indistinguishable) in confusable:
                    ans = "indistinguishable"
                row[ans] += 1
                detected += d.first_alarm_s is not None
                by_bank += d.detected_by == "bank"
                if name != "healthy" and ans == name:
                    if d.isolated_at_s is not None:
                        iso_alarm.append(d.isolated_at_s - d.first_alarm_s)
                        iso_onset.append(d.isolated_at_s - design.onset_s)
                    best = d.candidates[0]
                    t_end = d.first_alarm_s + design.window_s - design.onset_s
                    neutral = 1.0 if name == "friction-increase" else 0.0
                    truth = neutral + (size - neutral) * (1.0 - np.exp(-design.alpha * t_end))
                    errs.append(abs((best.size - neutral) / (truth - neutral) - 1.0))
        if name == "healthy":
            out.cells.append(
                {
                    "fault": label,
                    "size": 0.0,
                    "runs": n,
                    "healthy_share": row["healthy"] / n,
                    "detected_by_bank": by_bank / n,
                }
            )
            continue
        out.cells.append(
            {
                "fault": name,
                "size": size,
                "runs": n,
                "detected": detected / n,
                "detected_by_bank": by_bank / n,
                "correct": row[name] / n,
                "indistinguishable": row["indistinguishable"] / n,
                "unknown": row["unknown"] / n,
                "median_isolation_after_alarm_s": float(np.median(iso_alarm)) if iso_alarm else None,
                "median_isolation_after_onset_s": float(np.median(iso_onset)) if iso_onset else None,
                "median_size_error": float(np.median(errs)) if errs else None,
                "size_within_25pct": float(np.mean(np.array(errs) <= 0.25)) if errs else None,
            }
        )
    return out


def default_calibration(
    plant: Preset,
    detector: str = "cusum-normalized",
    seconds: float = 600.0,
    model: Preset | None = None,
    days: tuple[int, ...] = CALIBRATION_DAYS,
) -> Calibration:
    """The calibration the diagnosis report uses: healthy multisine and pick-and-place on ``days``.

    Peaks over threshold for 0.1 false alarms per hour, as in reports/robustness/.

    Parameters
    ----------
    plant : Preset
        The simulated plant.
    detector : str
        Detector name, or ``auto``: the one :func:`fdtde.calibration.fitting.select_on_residuals`
        picks with the healthy days as held-out groups (``validation`` of the result says which, why).
    seconds : float
        Length of each of the six healthy runs [s].
    model : Preset, optional
        The model the residuals assume (e.g. what ``fdtde identify`` wrote); default ``plant``
        itself. The loop's controller always runs on ``plant``'s own preset.
    days : tuple of int
        Day seeds of the healthy runs (each profile once a day), also the held-out groups of ``auto``.

    Returns
    -------
    Calibration
    """
    from fdtde.calibration.result import CalibrationSettings
    from fdtde.calibration.bank import calibrate_bank
    from fdtde.calibration.fitting import calibrate_residuals, select_on_residuals
    from fdtde.estimation.modelfit import limit_cycles
    from fdtde.detect.factory import make_detector
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import compute_residual, replay_estimator

    model = model or plant
    est = replay_estimator(ResidualEstimator.from_preset_table(model.estimator), model)  # [detection] on top
    res, runs = [], []
    for j, p in enumerate(("multisine", "pick-and-place")):
        b = simulate(
            plant,
            make_scenario("healthy", duration_s=seconds, profile=p, profile_seed=1),
            seeds=[900 + 3 * j + d for d in range(len(days))],
            days=list(days),
        )
        runs += [b.run(k) for k in range(len(days))]
        res += (
            b.residuals(plant, est)
            if model is plant
            else [compute_residual(r, preset=model, estimator=est) for r in runs[-len(days) :]]
        )
    settings = CalibrationSettings(method="pot", target_far_per_hour=0.1)
    # logs `fdtde calibrate` would refuse (a loop in a limit cycle): kept (figures comparable), named
    tags = [f"{p}, day {d}" for p in ("multisine", "pick-and-place") for d in days]
    cycling = limit_cycles(res, tags)
    validation: dict = {}
    if detector == "auto":
        detector, validation = select_on_residuals(res, [f"day {d}" for _ in range(2) for d in days], settings)
    cal = calibrate_residuals(res, [], settings, make_detector(detector))
    cal.validation = validation | {"calibration_limit_cycles": cycling}
    cal.bank = calibrate_bank(
        runs, model.plant, settle_s=cal.settle_s, command_delay=cal.estimator.command_delay, settings=cal.diagnosis
    )
    return cal


def diagnosis_sweep(
    faults: str | Sequence[str] = "all",
    *,
    preset: str | Preset = "paper",
    detector: str = "cusum-normalized",
    runs: int = 1,
    progress: Callable[[str], None] | None = None,
) -> DiagnosisStudy:
    """Diagnosis measured over simulated faults (``fdtde sweep --faults``): the module's study, at a user's size.

    A detector is calibrated on the preset's healthy days (:func:`default_calibration`), each fault is
    injected at its three :data:`SIZES` into ``runs`` runs, healthy runs are diagnosed too (at least
    20, and 10 per profile the calibration never saw), and every answer is counted.

    Parameters
    ----------
    faults : "all" or sequence of str
        Faults of :data:`fdtde.model.faults.ALL` (or a comma-separated string of them).
    preset : str or Preset
        The simulated plant.
    detector : str
        The detector the diagnosis starts from.
    runs : int
        Runs per (fault, size) cell.
    progress : callable, optional
        Called with a short message per cell.

    Returns
    -------
    DiagnosisStudy
        ``confusion``, ``cells`` (share detected, correct, indistinguishable, unknown, delays, size
        error), ``to_dict()`` (with the detector, its μ and the preset).

    Raises
    ------
    UsageError
        An unknown fault, or none.
    """
    from fdtde._util.errors import UsageError
    from fdtde.model.presets import load_preset

    if isinstance(faults, str):
        names = list(ALL) if faults.strip() == "all" else [n.strip() for n in faults.split(",") if n.strip()]
    else:
        names = [str(n) for n in faults]
    unknown = [n for n in names if n not in ALL]
    if unknown or not names:
        raise UsageError(f"unknown fault(s) {', '.join(unknown) or repr(faults)} (known: {', '.join(ALL)})")
    plant = preset if isinstance(preset, Preset) else load_preset(preset)
    cal = default_calibration(plant, detector)
    design = DiagnosisDesign(faults=tuple(names), runs=runs, healthy_runs=max(runs, 20), unseen_runs=max(runs, 10))
    study = run_diagnosis_study(plant, cal, design, progress=progress)
    return dataclasses.replace(study, detector=detector, mu=cal.mu, preset=plant.name)
