"""Robustness study: detectors calibrated on some profiles and days, judged on others.

The question a bench engineer asks before trusting an alarm: calibrated on the healthy logs I
have (a few motion profiles, a few days), how often does the detector cry wolf on the profiles
and days I have not shown it, and how fast and how well does it see a leak there?

:func:`run_study` answers it on a simulated plant (by default the bench-grade plant with its
day-to-day oil temperature and sensor biases, :mod:`fdtde.model.bench`):

1. **calibration**: healthy runs of ``calibration_profiles`` × ``calibration_days``, each
   detector calibrated by the peaks-over-threshold method for ``target_far_per_hour``;
2. **false alarms**: healthy runs of every evaluation profile on held-out days (other day
   seeds, other noise seeds), alarms per hour, split into inside and outside the calibration
   envelope (:mod:`fdtde.detect.conditions`);
3. **detection**: faulty runs of every evaluation profile on held-out days for each
   ``(C_t0, α)``: share detected (by an alarm inside the calibration envelope: one outside is
   reported as "outside calibration", not as a leak), delay, and the leak-size estimate Ĉ_t
   5 s after onset against the truth;
4. **smallest leak**: per profile, the smallest ``C_t0`` of a grid detected in ≥ 95 % of
   runs within 5 s (α = 8);
5. **slow drift against slow leak**: healthy runs in which the oil warms by ``drift_warmup_k``
   (the viscous friction falls by ~2 %/K over ``drift_warmup_s``) must stay quiet, while a leak
   growing as slowly (``slow_leak``, time constant ``1/α`` of minutes) must be caught. The two
   differ in signature, not only in time scale: the warming changes the damping, a force ∝ ẏ
   in the mechanics (the estimator's damping adaptation and ``m(x)``'s velocity term absorb it),
   the leak a flow ∝ √|P_L| in the hydraulics, which neither absorbs.

Every figure carries its run count. ``models`` maps a label to the preset the estimator and
the detectors assume (the nominal one, an identified one); the plant is always ``plant``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Callable, Sequence

import numpy as np

from fdtde.sweeps.faults import CALIBRATION_DAYS
from fdtde.calibration.result import Calibration, CalibrationSettings
from fdtde.calibration.fitting import calibrate_residuals, select_on_residuals
from fdtde.estimation.modelfit import limit_cycles
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import Residual, compute_residual, replay_estimator
from fdtde.model.params import Preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

#: Ĉ_t is compared with the truth this long after the onset [s]
SIZE_AT_S = 5.0
#: a detection counts for the "smallest leak" table when it comes within this time [s]
SMALLEST_WITHIN_S = 5.0


@dataclass(frozen=True)
class StudyDesign:
    """What is simulated, calibrated and evaluated.

    Parameters
    ----------
    calibration_profiles, evaluation_profiles : tuple of str
        Reference profiles (:func:`fdtde.sim.references.make_reference`).
    calibration_days, evaluation_days : tuple of int
        Day seeds (oil temperature, sensor biases); the evaluation days are held out.
    calibration_s, healthy_s : float
        Length of each healthy calibration and evaluation run [s].
    faulty_runs : int
        Faulty runs per profile and fault.
    fault_s, onset_s : float
        Length of a faulty run and its fault onset [s].
    faults : tuple of (float, float)
        ``(C_t0, α)`` pairs.
    smallest_grid : tuple of float
        ``C_t0`` values (α = 8) of the smallest-leak table.
    smallest_runs : int
        Runs per profile and grid value.
    detectors : tuple of str
        Detector names (:func:`fdtde.detect.factory.make_detector`).
    target_far_per_hour : float
        Calibration target.
    drift_profiles : tuple of str
        Profiles of the drift experiment (step 5).
    drift_runs : int
        Runs per drift profile, for the warming and for the slow leak.
    drift_s, drift_warmup_k, drift_warmup_s : float
        Length of a warming run [s], its temperature rise [K] and time constant [s].
    slow_leak : (float, float)
        ``(C_t0, α)`` of the slow leak.
    slow_s, slow_onset_s : float
        Length of a slow-leak run and its onset [s].
    replay : dict
        Estimator settings (the ``[estimator]`` keys) the residuals are replayed with, on top of the
        model's ``[detection]`` (:func:`~fdtde.estimation.residual.replay_estimator`); empty: that alone.
    """

    calibration_profiles: tuple[str, ...] = ("sine", "multisine")
    calibration_days: tuple[int, ...] = CALIBRATION_DAYS
    calibration_s: float = 600.0
    evaluation_profiles: tuple[str, ...] = ("sine", "multisine", "trapezoid", "pick-and-place")
    evaluation_days: tuple[int, ...] = tuple(range(100, 110))
    healthy_s: float = 900.0
    faulty_runs: int = 25
    fault_s: float = 30.0
    onset_s: float = 15.0
    faults: tuple[tuple[float, float], ...] = ((2.5e-8, 8.0), (5e-8, 0.5))
    smallest_grid: tuple[float, ...] = (0.5e-8, 1e-8, 1.5e-8, 2e-8, 3e-8, 5e-8)
    smallest_runs: int = 20
    detectors: tuple[str, ...] = ("threshold", "cusum", "leakage")
    target_far_per_hour: float = 0.1
    drift_profiles: tuple[str, ...] = ("multisine", "pick-and-place")
    drift_runs: int = 3
    drift_s: float = 1800.0
    drift_warmup_k: float = 15.0
    drift_warmup_s: float = 600.0
    slow_leak: tuple[float, float] = (5e-8, 0.02)
    slow_s: float = 600.0
    slow_onset_s: float = 60.0
    replay: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (the report's provenance)."""
        return dataclasses.asdict(self)


@dataclass
class StudyResult:
    """Per model label and detector: calibration, false alarms, detection, smallest leak."""

    design: dict[str, Any]
    plant: str
    models: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"design": self.design, "plant": self.plant, "models": self.models}


def _runs(
    plant: Preset,
    model: Preset,
    profile: str,
    days: Sequence[int],
    seeds: Sequence[int],
    duration_s: float,
    fault: tuple[float, float] | None,
    onset: float,
    profile_seed: int,
    replay: dict[str, Any] | None = None,
) -> list[Residual]:
    """Simulate one batch and return the residuals as the model would compute them offline."""
    if fault is None:
        scen = make_scenario("healthy", duration_s=duration_s, profile=profile, profile_seed=profile_seed)
    else:
        scen = make_scenario(
            "leak-abrupt",
            duration_s=duration_s,
            ct0=fault[0],
            alpha=fault[1],
            onset_s=onset,
            profile=profile,
            profile_seed=profile_seed,
        )
    est = ResidualEstimator.from_preset_table(model.estimator)
    batch = simulate(plant, scen, seeds=list(seeds), days=list(days), model=model, estimator=est)
    again = replay_estimator(est, model, replay)  # the preset's [detection], then the study's replay
    if again is est:
        return batch.residuals(model, est)
    return [compute_residual(batch.run(i), preset=model, estimator=again) for i in range(len(batch))]


def _calibrate(residuals: list[Residual], detector: str, target: float) -> Calibration | str:
    from fdtde._util.errors import CalibrationError
    from fdtde.detect.factory import make_detector

    try:
        return calibrate_residuals(
            residuals,
            [{"path": None, "samples": len(r.time)} for r in residuals],
            CalibrationSettings(method="pot", target_far_per_hour=target),
            make_detector(detector),
        )
    except CalibrationError as exc:
        return str(exc)


def _seeds(label: str, n: int) -> list[int]:
    base = sum(ord(c) * 131**i for i, c in enumerate(label)) % 1_000_000
    return [base + i for i in range(n)]


def run_study(
    plant: Preset,
    models: dict[str, Preset],
    design: StudyDesign = StudyDesign(),
    *,
    progress: Callable[[str], None] | None = None,
) -> StudyResult:
    """Run the study of the module docstring.

    Parameters
    ----------
    plant : Preset
        The simulated plant (a bench-grade preset).
    models : dict of str to Preset
        Label → the model the estimator and detectors assume.
    design : StudyDesign
        What to run.
    progress : callable, optional
        Called with a short message before each step.

    Returns
    -------
    StudyResult
    """
    say = progress or (lambda _m: None)

    def runs(*args: Any) -> list[Residual]:
        return _runs(*args, replay=design.replay)  # type: ignore[misc]  # the positional ones stop before replay

    out = StudyResult(design=design.to_dict(), plant=plant.name)
    for label, model in models.items():
        say(f"{label}: calibration runs")
        cal_res = [
            r
            for p in design.calibration_profiles
            for r in runs(
                plant,
                model,
                p,
                design.calibration_days,
                _seeds("cal" + p, len(design.calibration_days)),
                design.calibration_s,
                None,
                0.0,
                1,
            )
        ]
        # the self-validated choice (--detector auto), the calibration days as held-out groups
        day_groups = [f"day {d}" for _ in design.calibration_profiles for d in design.calibration_days]
        tags = [f"{p}, day {d}" for p in design.calibration_profiles for d in design.calibration_days]
        # logs `fdtde calibrate` would refuse (a loop in a limit cycle): kept, so that the figures stay
        # comparable with earlier reports, and named in the report (docs/model.md, "Not held on warm days")
        cycling = limit_cycles(cal_res, tags)
        cals = {d: _calibrate(cal_res, d, design.target_far_per_hour) for d in design.detectors}
        picked, validation = select_on_residuals(
            cal_res, day_groups, CalibrationSettings(method="pot", target_far_per_hour=design.target_far_per_hour)
        )
        entry: dict[str, Any] = {
            "auto": {"picked": picked, **validation},
            "model": model.name,
            "calibration_hours": sum(float(r.time[-1]) for r in cal_res) / 3600,
            "calibration_runs": len(cal_res),
            "calibration_limit_cycles": cycling,
            "detectors": {},
        }
        healthy = {}
        faulty: dict[tuple, dict[str, list[Residual]]] = {}
        for p in design.evaluation_profiles:
            say(f"{label}: healthy and faulty runs, {p}")
            healthy[p] = runs(
                plant,
                model,
                p,
                design.evaluation_days,
                _seeds("h" + p, len(design.evaluation_days)),
                design.healthy_s,
                None,
                0.0,
                2,
            )
            for f in design.faults:
                days = [design.evaluation_days[i % len(design.evaluation_days)] for i in range(design.faulty_runs)]
                faulty.setdefault(f, {})[p] = runs(
                    plant, model, p, days, _seeds(f"f{f}{p}", design.faulty_runs), design.fault_s, f, design.onset_s, 3
                )
        grid = {}
        for p in design.evaluation_profiles:
            for ct0 in design.smallest_grid:
                days = [design.evaluation_days[i % len(design.evaluation_days)] for i in range(design.smallest_runs)]
                grid[(p, ct0)] = runs(
                    plant,
                    model,
                    p,
                    days,
                    _seeds(f"s{ct0}{p}", design.smallest_runs),
                    design.fault_s,
                    (ct0, 8.0),
                    design.onset_s,
                    4,
                )
        say(f"{label}: drift and slow-leak runs")
        warm = (
            dataclasses.replace(
                plant,
                bench=dataclasses.replace(plant.bench, warmup_k=design.drift_warmup_k, warmup_s=design.drift_warmup_s),
            )
            if plant.bench
            else plant
        )
        days = list(design.evaluation_days[: design.drift_runs])
        drift = {
            p: runs(warm, model, p, days, _seeds("d" + p, len(days)), design.drift_s, None, 0.0, 5)
            for p in design.drift_profiles
        }
        slow = {
            p: runs(
                plant,
                model,
                p,
                days,
                _seeds("sl" + p, len(days)),
                design.slow_s,
                design.slow_leak,
                design.slow_onset_s,
                6,
            )
            for p in design.drift_profiles
        }
        for name, cal in cals.items():
            say(f"{label}: evaluating {name}")
            if isinstance(cal, str):
                entry["detectors"][name] = {"refused": cal}
                continue
            entry["detectors"][name] = {
                "mu": cal.mu,
                "tail_fit": cal.expected.get("fit"),
                "false_alarms": _false_alarms(cal, healthy),
                "detection": {
                    f"{ct0:g}@{a:g}": _detection(cal, faulty[(ct0, a)], ct0, a, design.onset_s)
                    for ct0, a in design.faults
                },
                "smallest_ct0": _smallest(cal, grid, design),
                "drift": {
                    "warming": _false_alarms(cal, drift),
                    "slow_leak": _detection(cal, slow, *design.slow_leak, design.slow_onset_s),
                },
            }
        out.models[label] = entry
    return out


def _false_alarms(cal: Calibration, healthy: dict[str, list[Residual]]) -> dict[str, Any]:
    from fdtde.estimation.modelfit import MAX_AT_LIMIT, share_at_limit

    per = {}
    tot_h = tot_in = tot_out = 0.0
    cycling: list[dict[str, Any]] = []  # healthy runs whose loop hunts (counted, and named)
    for p, runs in healthy.items():
        hours = n_in = n_out = 0.0
        for i, r in enumerate(runs):
            d = cal.evaluate(r)
            share = share_at_limit(r, r.model.plant.u_max, settle_s=cal.settle_s)
            if share > MAX_AT_LIMIT:
                cycling.append({"profile": p, "run": i, "share_at_limit": share, "alarms": int(d.alarms)})
            outside = d.alarm_outside_calibration
            n_out += int(np.count_nonzero(outside))
            n_in += int(outside.size - np.count_nonzero(outside))
            hours += float(r.time[-1] - cal.settle_s) / 3600.0
        per[p] = {
            "runs": len(runs),
            "hours": hours,
            "alarms": n_in,
            "alarms_outside_envelope": n_out,
            "per_hour": n_in / hours if hours else float("nan"),
        }
        tot_h += hours
        tot_in += n_in
        tot_out += n_out
    return {
        "hours": tot_h,
        "alarms": tot_in,
        "alarms_outside_envelope": tot_out,
        "per_hour": tot_in / tot_h if tot_h else float("nan"),
        "per_profile": per,
        "limit_cycle_runs": cycling,
    }


def _leak_alarms(d) -> np.ndarray:
    """Start times of the alarms raised inside the calibration envelope (reported as a leak)."""
    return d.alarm_events.times[~d.alarm_outside_calibration]


def _size_at(d, onset: float) -> float | None:
    if d.size is None:
        return None
    k = int(np.searchsorted(d.time, onset + SIZE_AT_S))
    return float(d.size[min(k, d.size.size - 1)])


def _detection(
    cal: Calibration, runs_by_profile: dict[str, list[Residual]], ct0: float, alpha: float, onset: float
) -> dict[str, Any]:
    per = {}
    all_delays, all_err, all_onset, n_all, det_all = [], [], [], 0, 0
    for p, runs in runs_by_profile.items():
        delays, errs, before = [], [], 0
        for r in runs:
            d = cal.evaluate(r, size=True)
            t_first = _leak_alarms(d)
            before += int(np.count_nonzero(t_first < onset))
            t_first = t_first[t_first >= onset]
            if t_first.size:
                delays.append(float(t_first[0] - onset))
            if d.change_time_s is not None and d.first_alarm_s is not None and d.first_alarm_s >= onset:
                all_onset.append(d.change_time_s - onset)  # the estimated onset, where the first alarm is the leak's
            size = _size_at(d, onset)
            if size is not None:
                errs.append(size / (ct0 * (1.0 - np.exp(-alpha * SIZE_AT_S))) - 1.0)
        per[p] = {
            "runs": len(runs),
            "detected": len(delays),
            "rate": len(delays) / len(runs),
            "median_delay_s": float(np.median(delays)) if delays else None,
            "alarms_before_onset": before,
            "size_within_30pct": float(np.mean(np.abs(errs) <= 0.3)) if errs else None,
            "median_size_error": float(np.median(errs)) if errs else None,
        }
        all_delays += delays
        all_err += errs
        n_all += len(runs)
        det_all += len(delays)
    return {
        "runs": n_all,
        "detected": det_all,
        "rate": det_all / n_all if n_all else float("nan"),
        "median_delay_s": float(np.median(all_delays)) if all_delays else None,
        "within_10s": sum(d <= 10.0 for d in all_delays) / n_all if n_all else float("nan"),
        "change_time_error_s": float(np.median(np.abs(all_onset))) if all_onset else None,
        "change_time_within_0_5s": float(np.mean(np.abs(all_onset) <= 0.5)) if all_onset else None,
        "size_within_30pct": float(np.mean(np.abs(all_err) <= 0.3)) if all_err else None,
        "per_profile": per,
    }


def _smallest(cal: Calibration, grid: dict[tuple, list[Residual]], design: StudyDesign) -> dict[str, Any]:
    out = {}
    for p in design.evaluation_profiles:
        found = None
        rates = {}
        for ct0 in design.smallest_grid:
            runs = grid[(p, ct0)]
            hit = 0
            for r in runs:
                t = _leak_alarms(cal.evaluate(r))
                t = t[t >= design.onset_s]
                hit += bool(t.size) and t[0] - design.onset_s <= SMALLEST_WITHIN_S
            rates[f"{ct0:g}"] = hit / len(runs)
            if found is None and hit / len(runs) >= 0.95:
                found = ct0
        out[p] = {"smallest_ct0": found, "rate_within_5s": rates, "runs_per_value": design.smallest_runs}
    return out
