"""Run a sweep: fit detectors, calibrate their thresholds, measure delays and false alarms.

Phases (docs/detection.md for the metric definitions):

1. *fit*: a few healthy runs per controller, on a worker, fit each detector's
   reference levels (CUSUM reference, leakage bias);
2. *calibrate*: healthy runs (as many hours as ``--healthy-hours``) give window
   maxima of each statistic; a generalized Pareto tail gives the threshold for the
   operating false-alarm target and for the other targets of the trade-off curve;
3. *measure*: held-out healthy runs (the same number of hours, other seeds) count
   false alarms; faulty runs on the α × C_t0 grid give detection delays.

Phases 2 and 3 run as chunks on local processes (default: all cores) or on a Dask
cluster; each finished chunk is saved under the state folder and skipped on a
rerun, so an interrupted sweep resumes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from collections.abc import Callable, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

from fdtde._util.ahead import import_ahead
from fdtde.detect import make_detector
from fdtde.calibration.thresholds import MIN_EXCEEDANCES, pot_threshold, tail_refusal
from fdtde._util.errors import CalibrationError, UsageError
from fdtde.model.presets import load_preset
from fdtde.sweeps.aggregate import aggregate
from fdtde.sweeps.executor import Executor
from fdtde.sweeps.worker import simulate_chunk
from fdtde.estimation.residual import SETTLE_S

#: false-alarm targets [per hour] of the trade-off curve (the operating target is added)
TRADEOFF_TARGETS = (10.0, 1.0, 0.1, 0.01, 0.001)
POT_QUANTILE = 0.9


@dataclass
class SweepConfig:
    """Everything that defines a sweep's numbers (not how it is executed)."""

    alphas: list[float]
    ct0s: list[float]
    n_seeds: int = 10
    controllers: list[str] = field(default_factory=lambda: ["ftc"])
    detectors: list[str] = field(default_factory=lambda: ["threshold", "cusum", "leakage"])
    healthy_hours: float = 1.0
    target_far_per_hour: float = 0.01
    nuisance: bool = True
    mismatch: bool = False
    preset: str = "paper"
    duration_s: float = 30.0
    onset_s: float = 6.0
    settle_s: float = SETTLE_S
    window_s: float = 5.0
    base_seed: int = 0
    chunk_runs: int = 50
    fit_runs: int = 20
    gains: dict | None = None

    def __post_init__(self) -> None:
        if self.n_seeds < 1:
            raise UsageError(f"--seeds must be >= 1, got {self.n_seeds}")
        if not (self.healthy_hours > 0 and math.isfinite(self.healthy_hours)):
            raise UsageError(f"--healthy-hours must be positive, got {self.healthy_hours}")
        if not (self.target_far_per_hour > 0):
            raise UsageError("--target-far-per-hour must be positive")
        if not 0 < self.onset_s < self.duration_s:
            raise UsageError("the fault onset must lie inside the run")
        per_run = int((self.duration_s - self.settle_s) // self.window_s)
        windows = self.healthy_runs * per_run
        if windows * (1 - POT_QUANTILE) < MIN_EXCEEDANCES - 1e-6:
            # the runs that hold enough windows (each run's first settle_s seconds hold none)
            runs = math.ceil(MIN_EXCEEDANCES / (1 - POT_QUANTILE) / max(per_run, 1) - 1e-9)
            need = runs * self.duration_s / 3600.0
            raise UsageError(
                f"--healthy-hours {self.healthy_hours:g} gives {windows} windows of "
                f"{self.window_s:g} s; the tail fit needs {need:.3g} h or more"
            )

    @property
    def targets(self) -> list[float]:
        """False-alarm targets computed: the trade-off's and the operating one, descending."""
        return sorted(set(TRADEOFF_TARGETS) | {self.target_far_per_hour}, reverse=True)

    @property
    def healthy_runs(self) -> int:
        """Healthy runs per controller in each of the calibration and the test sets."""
        return max(1, int(math.ceil(self.healthy_hours * 3600.0 / self.duration_s)))


@dataclass
class SweepResult:
    """Tables of a finished sweep.

    Attributes
    ----------
    cells : list of dict
        Per (controller, detector, α, C_t0): runs, detections, miss rate, delays.
    healthy : list of dict
        Per (controller, detector): held-out healthy hours and false alarms.
    tradeoff : list of dict
        Delay against false-alarm rate for several calibration targets.
    smallest_ct0 : list of dict
        Smallest leak detected in 95 % of runs within 5 s, per α.
    thresholds : dict
        Calibrated thresholds.
    failures : list of dict
        Chunks that failed, with their parameters.
    config : dict
        The sweep's configuration.
    """

    cells: list[dict[str, Any]]
    healthy: list[dict[str, Any]]
    tradeoff: list[dict[str, Any]]
    smallest_ct0: list[dict[str, Any]]
    thresholds: dict[str, Any]
    failures: list[dict[str, Any]]
    config: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document."""
        return {
            "cells": self.cells,
            "healthy": self.healthy,
            "tradeoff": self.tradeoff,
            "smallest_ct0_95pct_within_5s": self.smallest_ct0,
            "thresholds": self.thresholds,
            "failures": self.failures,
            "config": self.config,
        }

    def to_dataframe(self) -> "pd.DataFrame":
        """One row per (controller, detector, α, C_t0) cell."""
        import pandas as pd

        return pd.DataFrame(self.cells)


def _base_spec(cfg: SweepConfig, preset: dict, controller: str) -> dict[str, Any]:
    return {
        "preset": preset,
        "controller": controller,
        "gains": cfg.gains,
        "duration": cfg.duration_s,
        "onset": cfg.onset_s,
        "settle_s": cfg.settle_s,
        "window_s": cfg.window_s,
        "base_seed": cfg.base_seed,
        "nuisance": cfg.nuisance,
        "mismatch": cfg.mismatch,
    }


def _chunks(
    base: dict, kind: str, alpha: float, ct0: float, runs: int, size: int, detectors: dict
) -> list[dict[str, Any]]:
    return [
        dict(base, kind=kind, alpha=alpha, ct0=ct0, first=first, count=min(size, runs - first), detectors=detectors)
        for first in range(0, runs, size)
    ]


def fit_detectors(cfg: SweepConfig, preset: dict, controller: str) -> dict[str, dict[str, Any]]:
    """Phase 1: fit every detector on ``fit_runs`` healthy runs.

    Parameters
    ----------
    cfg : SweepConfig
        The sweep.
    preset : dict
        The plant preset as a dictionary.
    controller : str
        Controller name.

    Returns
    -------
    dict
        Fitted parameters per detector.
    """
    spec = dict(
        _base_spec(cfg, preset, controller), kind="healthy-fit", alpha=0.0, ct0=0.0, first=0, count=cfg.fit_runs
    )
    _, residuals = simulate_chunk(spec, threads=None)  # threads only for a large fit batch
    out = {}
    for name in cfg.detectors:
        det = make_detector(name)
        det.fit(residuals, settle_s=cfg.settle_s)
        out[name] = det.params()
    return out


def _fit_task(item: tuple[SweepConfig, dict, str]) -> dict[str, dict[str, Any]]:
    """:func:`fit_detectors` of ``(cfg, preset, controller)``, where the executor runs it."""
    return fit_detectors(*item)


def _reraise(exc: BaseException) -> Any:
    """A fit that fails, or whose worker is lost, ends the sweep: nothing can be calibrated without it."""
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, BrokenProcessPool):
        raise CalibrationError(f"the worker process fitting the detectors was lost ({exc})") from None
    raise exc  # the fit's own error (an FdtdeError says what is wrong in one line)


def run_sweep(cfg: SweepConfig, executor: Executor) -> SweepResult:
    """Run all phases; see the module docstring.

    Parameters
    ----------
    cfg : SweepConfig
        What to sweep.
    executor : Executor
        Where the chunks run.

    Returns
    -------
    SweepResult
    """
    preset = load_preset(cfg.preset).to_dict()
    # off the critical path: the tail fits' SciPy and the tables' pandas load while the runs simulate
    import_ahead("scipy.stats", "pandas")
    targets = cfg.targets
    thresholds: dict[str, Any] = {}
    failures: list[dict[str, Any]] = []
    measure_specs: list[dict[str, Any]] = []
    # the workers start (imports, Numba, the compiled loop on a second's run); the first ready takes the fit
    first = _base_spec(cfg, preset, cfg.controllers[0])
    executor.start(dict(first, kind="warm", alpha=0.0, ct0=0.0, first=0, count=1, duration=1.0, onset=0.5))
    # the healthy runs split evenly over the local workers (the same runs, in the same order): a small sweep's
    # 60 held-out runs went as 50 + 10, one worker idle for most of the phase
    cal_size = min(cfg.chunk_runs, -(-cfg.healthy_runs // max(1, executor.workers)))
    # phase 1 on the workers too: this process never loads the compiled loop (1-2 s of a small sweep's start,
    # spent while the workers it waits for were loading theirs on the same cores)
    fitted = executor.map(_fit_task, [(cfg, preset, ctrl) for ctrl in cfg.controllers], on_lost=_reraise)
    for ctrl, params in zip(cfg.controllers, list(fitted)):
        base = _base_spec(cfg, preset, ctrl)
        dets: dict[str, dict[str, Any]] = {n: {"params": p} for n, p in params.items()}
        cal = executor.run(
            _chunks(base, "healthy-cal", 0.0, 0.0, cfg.healthy_runs, cal_size, dets),
            f"{ctrl}: calibrating on {cfg.healthy_runs} healthy runs",
        )
        failures += [r for r in cal if not r.get("ok")]
        good = [r for r in cal if r.get("ok")]
        if not good:
            raise CalibrationError(f"every calibration chunk of {ctrl} failed: {cal[0].get('error')}")
        thresholds[ctrl] = {}
        for name in cfg.detectors:
            maxima = np.concatenate([np.asarray(r["detectors"][name]["maxima"]) for r in good])
            levels, fits = [], []
            for target in targets:
                h, fit = pot_threshold(maxima, target_per_window=target * cfg.window_s / 3600.0, quantile=POT_QUANTILE)
                levels.append(h)
                # calibrate's rule: a heavy tail's level is no false-alarm rate (measured anyway, marked)
                refused = tail_refusal(fit, maxima, h, target)
                fits.append(fit | ({"refused": refused} if refused else {}))
            thresholds[ctrl][name] = {
                "params": params[name],
                "targets_per_hour": targets,
                "thresholds": levels,
                "fits": fits,
                "windows": int(maxima.size),
            }
            dets[name] = {"params": params[name], "thresholds": levels}
        measure_specs += _chunks(base, "healthy-test", 0.0, 0.0, cfg.healthy_runs, cal_size, dets)
        for alpha in cfg.alphas:
            for ct0 in cfg.ct0s:
                measure_specs += _chunks(base, "fault", alpha, ct0, cfg.n_seeds, cfg.chunk_runs, dets)
    measured = executor.run(measure_specs, "measuring: held-out healthy runs and the fault grid")
    failures += [dict(r["where"], error=r["error"]) for r in measured if not r.get("ok")]
    failures = [f if "error" in f and "kind" in f else dict(f.get("where", {}), error=f.get("error")) for f in failures]
    tables = aggregate(cfg, measure_specs, measured, thresholds)
    config = asdict(cfg)
    config.pop("gains", None)
    return SweepResult(**tables, thresholds=thresholds, failures=failures, config=config)


def sweep(
    *,
    alpha: str | Sequence[float],
    ct0: str | Sequence[float],
    n_seeds: int = 10,
    controllers: str | Sequence[str] = "ftc",
    detectors: str | Sequence[str] = "threshold,cusum,leakage",
    healthy_hours: float = 1.0,
    target_far_per_hour: float = 0.01,
    nuisance: bool = True,
    mismatch: bool = False,
    preset: str = "paper",
    gains: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    state: str | Path | None = None,
    progress: Callable | None = None,
) -> SweepResult:
    """Detection delay and false-alarm rate over fault evolution rate α × leak size C_t0.

    Parameters
    ----------
    alpha, ct0 : str or sequence of float
        Values: a list, or ``"lin:start:stop:num"`` / ``"log:start:stop:num"``.
    n_seeds : int
        Faulty runs per cell.
    controllers, detectors : str or sequence of str
        Names (comma-separated in a string).
    healthy_hours : float
        Healthy hours per controller, for calibration and again for measuring false alarms.
    target_far_per_hour : float
        False-alarm rate the thresholds are calibrated for.
    nuisance : bool
        Parameter spread (±10 %), a load step and noise in every run.
    mismatch : bool
        With nuisance: controllers keep the nominal model.
    preset : str
        The plant.
    gains : path, optional
        Controller gains TOML.
    workers : int, optional
        Local worker processes (default: all cores).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:8786``).
    state : path, optional
        Folder of finished chunks (resumed when rerun).
    progress : callable, optional
        ``progress(total, label)`` returning a tqdm-like bar.

    Returns
    -------
    SweepResult
    """
    from fdtde.sweeps.grid import parse_values
    from fdtde.control import load_gains, parse_controller_list
    from fdtde.detect.factory import parse_detector_list

    def values(v, name):
        return parse_values(v, name) if isinstance(v, str) else [float(x) for x in v]

    def names(v, parse):
        return parse(v) if isinstance(v, str) else parse(",".join(v))

    cfg = SweepConfig(
        alphas=values(alpha, "alpha"),
        ct0s=values(ct0, "ct0"),
        n_seeds=n_seeds,
        controllers=names(controllers, parse_controller_list),
        detectors=names(detectors, parse_detector_list),
        healthy_hours=healthy_hours,
        target_far_per_hour=target_far_per_hour,
        nuisance=nuisance,
        mismatch=mismatch,
        preset=preset,
        gains=load_gains(gains) if gains else None,
    )
    load_preset(cfg.preset)
    ex = Executor(workers=workers, scheduler=scheduler, state_dir=state, progress=progress)
    try:
        return run_sweep(cfg, ex)
    finally:
        ex.close()
