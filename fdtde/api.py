"""The public Python API: what every ``fdtde`` subcommand calls, for notebooks and scripts.

Each function takes explicit keyword arguments whose defaults are the command line's
defaults (they are defined once, in the classes underneath), and returns a typed result
with ``to_dict()`` (exactly the command's ``--json`` output) and, where it holds series,
``to_dataframe()``::

    import fdtde
    cal = fdtde.calibrate(["healthy-1.mcap", "healthy-2.mcap"], detector="leakage")
    cal.save("calibration.json")
    det = cal.evaluate(fdtde.load_log("leak.mcap"))
    det.alarm, det.first_alarm_s, det.detection_delay_s, det.ct_hat
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

import numpy as np

from fdtde._util.shipped import sample_logs
from fdtde.control import load_gains, make_controller
from fdtde.calibration.result import Calibration, CalibrationSettings, load_calibration
from fdtde.calibration.fitting import calibrate_runs
from fdtde.detect.detection import Detection
from fdtde.diagnosis.bank import Diagnosis
from fdtde.diagnosis.settings import DiagnosisSettings
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.modelfit import FLOOR as MODEL_FIT_FLOOR
from fdtde.estimation.residual import SETTLE_S, Residual, compute_residual, model_of
from fdtde.io.chunks import CHUNK_SAMPLES, LogChunks, chunks_of
from fdtde.io.reader import as_log, open_log
from fdtde.io.reader import load_log
from fdtde.io.run import CORE_SIGNALS, Run
from fdtde._util.errors import UsageError
from fdtde.model.faults import FaultSpec
from fdtde.model.params import Preset
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import fault_scenario, make_scenario
from fdtde.sim.simulate import ClosedLoop

if TYPE_CHECKING:  # the lazy names below, for type checkers and linters
    from fdtde.identification.identify import Identification
    from fdtde.identification.pump import PumpIdentification
    from fdtde.replays import Replay
    from fdtde.sweeps.runner import SweepResult, sweep
    from fdtde.io.series import write_series
    from fdtde.experiments.excite import excitation
    from fdtde.experiments.separation import design_separation
    from fdtde.ops.nightly import run_nightly
    from fdtde.paper.compare import Comparison
    from fdtde.paper.demo import run_demo
    from fdtde.paper.reproduce import run_reproduction
    from fdtde.report.inputs import write_results_report

#: re-exported names whose modules are heavy (SciPy fits, Matplotlib, Dask, pandas): imported on
#: first use, so that ``fdtde detect`` does not pay for ``fdtde identify``'s or the reports' imports
_LAZY = {
    "Identification": ("fdtde.identification.identify", "Identification"),
    "Replay": ("fdtde.replays", "Replay"),
    "design_separation": ("fdtde.experiments.separation", "design_separation"),
    "excitation": ("fdtde.experiments.excite", "excitation"),
    "SweepResult": ("fdtde.sweeps.runner", "SweepResult"),
    "sweep": ("fdtde.sweeps.runner", "sweep"),
    "write_series": ("fdtde.io.series", "write_series"),
    "Comparison": ("fdtde.paper.compare", "Comparison"),
    "run_nightly": ("fdtde.ops.nightly", "run_nightly"),
    "run_demo": ("fdtde.paper.demo", "run_demo"),
    "run_reproduction": ("fdtde.paper.reproduce", "run_reproduction"),
    "write_results_report": ("fdtde.report.inputs", "write_results_report"),
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fdtde.api' has no attribute {name!r}")


__all__ = [
    "load_log",
    "open_log",
    "simulate_to",
    "write_residual",
    "LogChunks",
    "residual",
    "calibrate",
    "load_calibration",
    "evaluate",
    "diagnose",
    "excitation",
    "design_separation",
    "simulate",
    "identify",
    "replay",
    "compare",
    "sweep",
    "write_series",
    "sample_logs",
    "run_demo",
    "run_nightly",
    "run_reproduction",
    "write_results_report",
    "Run",
    "Residual",
    "Calibration",
    "CalibrationSettings",
    "Detection",
    "Identification",
    "Replay",
    "Comparison",
    "SweepResult",
    "ResidualEstimator",
    "Diagnosis",
    "DiagnosisSettings",
    "FaultSpec",
]


def _path_of(run: Run | LogChunks | str | Path) -> str | None:
    """The path a result names: the file given, an open log's file, none for a run in memory."""
    if isinstance(run, (str, Path)):
        return str(run)
    if isinstance(run, LogChunks):
        p = str(run.path)
        return p if p not in ("", ".") else None
    return None


def _as_run(
    run: Run | LogChunks | str | Path,
    *,
    map: str | Path | None = None,
    preset: str | Preset | None = None,
    repair: bool = False,
    salvage: bool = False,
) -> Run:
    log = as_log(run, map=map, preset=preset, repair=repair, salvage=salvage)
    return log if isinstance(log, Run) else log.read()


def residual(
    run: Run | LogChunks | str | Path,
    *,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    map: str | Path | None = None,
    repair: bool = False,
    salvage: bool = False,
) -> Residual:
    """ψ = [y, ẏ, ÿ] (SOED, eq. 18) and the TDE residual δ̂ (eq. 20-22) of a log, offline.

    Parameters
    ----------
    run : Run, str or Path
        A log (a path is read with :func:`load_log`).
    preset : str or Preset, optional
        Model; default the log's own (its metadata), else ``paper``.
    estimator : ResidualEstimator or dict, optional
        SOED and ψ3 settings; default the log's own, else the defaults; a dict (``psi3_tc``,
        ``lipschitz``, ...) changes only those settings of the log's own.
    map : path, optional
        Signal map for a log of another tool (it is then read with ``preset``).
    repair, salvage : bool
        See :func:`load_log`.

    Returns
    -------
    Residual
        ``time, psi, delta_hat, p_l``; ``to_dataframe()`` gives ``t, psi1, psi2, psi3, delta_hat``.
    """
    path = _path_of(run)
    r = _as_run(run, map=map, preset=preset, repair=repair, salvage=salvage)
    return compute_residual(r, preset=preset, estimator=estimator, path=path)


def write_residual(
    run: Run | LogChunks | str | Path,
    output: str | Path,
    *,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    map: str | Path | None = None,
    repair: bool = False,
    salvage: bool = False,
) -> dict[str, Any]:
    """ψ and δ̂ of a log written to CSV, Parquet or MCAP chunk by chunk (``fdtde residual``).

    Memory holds one chunk: a day-long log is written in bounded memory. The columns are those
    of :meth:`Residual.to_dataframe`; an MCAP output carries the log's signals beside them.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log (a path is opened with :func:`open_log`).
    output : str or Path
        ``.csv``, ``.parquet`` or ``.mcap``.
    preset, estimator, map, repair, salvage
        As :func:`residual` (with ``map``, ``preset`` is the model the log is read with).

    Returns
    -------
    dict
        ``input``, ``output``, ``format``, ``samples``, ``max_abs_delta_hat``.
    """
    from fdtde.estimation.residual import ResidualStream, resolve_estimator
    from fdtde.io.series import SeriesWriter

    log = (
        run
        if isinstance(run, (Run, LogChunks))
        else open_log(run, map=map, preset=preset, repair=repair, salvage=salvage)
    )
    path = _path_of(run)
    explicit = preset if map is None else None
    model = model_of(log, explicit)
    rs = ResidualStream(model, resolve_estimator(estimator, log, model, explicit=explicit is not None), path=path)
    n, peak = 0, 0.0
    with SeriesWriter(output) as w:
        for chunk in chunks_of(log) if isinstance(log, Run) else log:
            res = rs.push(chunk)
            w.write(
                {
                    "t": res.time,
                    "psi1": res.psi[:, 0],
                    "psi2": res.psi[:, 1],
                    "psi3": res.psi[:, 2],
                    "delta_hat": res.delta_hat,
                },
                run=chunk,
            )
            n += res.time.size
            if res.time.size:
                peak = max(peak, float(np.max(np.abs(res.delta_hat))))
    return {
        "input": path,
        "output": str(output),
        "format": w.format.lstrip("."),
        "samples": n,
        "max_abs_delta_hat": peak,
    }


def calibrate(
    runs: Sequence[Run | LogChunks | str | Path],
    *,
    detector: str | None = None,
    method: str | None = None,
    target_far_per_hour: float | None = None,
    margin: float | None = None,
    quantile: float = 0.95,
    window_s: float | None = None,
    settle_s: float = SETTLE_S,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    map: str | Path | None = None,
    repair: bool = False,
    salvage: bool = False,
    diagnosis: DiagnosisSettings | dict[str, Any] | None = None,
    min_model_fit: float | None = MODEL_FIT_FLOOR,
    validate: bool = True,
    group_by: str | Sequence[str] = "log",
    held_out_alarms: str = "mark",
) -> Calibration:
    """Calibrate a detector's threshold μ on healthy logs.

    Parameters
    ----------
    runs : sequence of Run, LogChunks, str or Path
        Healthy logs (paths are opened with :func:`open_log` and read chunk by chunk, once per
        pass the fits need); one whose metadata says it is faulty is refused.
    detector : {"threshold", "cusum", "leakage", "threshold-normalized", "cusum-normalized", "cusum-leak", "auto"}
        The statistic: ``|δ̂|`` (the paper's), a CUSUM of it, the leak-size estimate Ĉ_t, their
        operating-point-normalized forms, or a CUSUM of the normalized residual along the leak's
        direction (:mod:`fdtde.detect.signature`); ``auto`` cross-validates each and picks the most
        sensitive whose held-out groups meet the rate (:func:`fdtde.calibration.validation.select_detector`).
        Default None: ``auto`` where the logs allow its check (two groups or more and a quarter of an
        hour of healthy logs), else ``threshold``; ``cal.validation["default"]`` says which and why
        (:mod:`fdtde.calibration.default_detector`).
    method : {"max-margin", "quantile", "pot"}, optional
        Default ``pot`` when ``target_far_per_hour`` is given, else ``max-margin``.
    target_far_per_hour : float, optional
        pot: the threshold for this many false alarms per healthy hour.
    margin : float, optional
        Factor on the calibrated level; default 1.2 for max-margin, 1.0 otherwise.
    quantile : float
        quantile method: the quantile of window maxima.
    window_s : float, optional
        Window of the maxima [s]; default 1 s (quantile) or 5 s (pot).
    settle_s : float
        Ignore the first seconds of each log [s].
    preset : str or Preset, optional
        Model for the residual; default the logs' own, else ``paper``.
    estimator : ResidualEstimator, optional
        SOED and ψ3 settings; default the logs' own.
    map : path, optional
        Signal map for logs of other tools.
    repair, salvage : bool
        See :func:`load_log`.
    diagnosis : DiagnosisSettings or dict, optional
        The diagnosis bank's settings (or some of them by name), saved in the calibration and used
        by every diagnosis made with it; default the defaults.
    min_model_fit : float or None
        Refused when the preset's model explains less of the healthy logs than this R² of the
        pressure equation (:mod:`fdtde.estimation.modelfit`; default 0.5); None: measured and
        stored, never refused.
    validate : bool
        Cross-validate: the detector's false alarms on each group of the logs left out of a
        calibration on the others (``validation`` of the result; :mod:`fdtde.calibration.validation`).
    group_by : str or sequence of str
        ``log`` (each log a group), a metadata key (``day``, ``profile``, ``seed``...), or a label per log.
    held_out_alarms : {"mark", "refuse"}
        A calibration whose held-out groups alarm is returned marked (``validation["passed"]`` False)
        or refused.

    Returns
    -------
    Calibration
        ``save(path)`` writes it; ``evaluate(run)`` detects; ``model_fit`` says how well the
        preset describes the logs.

    Raises
    ------
    CalibrationError
        Faulty or too few inputs, a preset whose model does not describe the logs, or an unusable result.
    """
    from fdtde._util.errors import UsageError

    method = method or ("pot" if target_far_per_hour is not None else "max-margin")
    if method != "pot" and target_far_per_hour is not None:
        raise UsageError("a target false-alarm rate goes with method 'pot' (or no method)")
    kw: dict[str, Any] = {} if target_far_per_hour is None else {"target_far_per_hour": target_far_per_hour}
    settings = CalibrationSettings(
        method=method, margin=margin, settle_s=settle_s, quantile=quantile, window_s=window_s, **kw
    )
    return calibrate_runs(
        runs,
        detector=detector,
        settings=settings,
        preset=preset,
        estimator=estimator,
        map=map,
        repair=repair,
        salvage=salvage,
        diagnosis=DiagnosisSettings.from_dict(diagnosis) if isinstance(diagnosis, dict) else diagnosis,
        min_model_fit=min_model_fit,
        validate=validate,
        group_by=group_by,
        held_out_alarms=held_out_alarms,
    )


def evaluate(
    run: Run | LogChunks | str | Path,
    calibration: Calibration | str | Path,
    *,
    map: str | Path | None = None,
    preset: str | Preset | None = None,
    repair: bool = False,
    salvage: bool = False,
    keep_series: bool = True,
) -> Detection:
    """Alarms of a log against a calibration (``fdtde detect``; the same as ``calibration.evaluate(run)``).

    A path is read chunk by chunk (:func:`open_log`): with ``keep_series=False`` a log of any
    length is processed in bounded memory.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    calibration : Calibration, str or Path
        A calibration or its file.
    map : path, optional
        Signal map for a log of another tool.
    preset : str or Preset, optional
        The model a foreign log is read with; default the calibration's.
    repair, salvage : bool
        See :func:`load_log`.
    keep_series : bool
        Keep the per-sample statistic, alarm signal and Ĉ_t (``to_dataframe()``, figures).

    Returns
    -------
    Detection
        ``alarm``, ``first_alarm_s``, ``detection_delay_s`` (simulated logs), ``to_dict()``.
    """
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    return cal.evaluate(
        run, path=_path_of(run), keep_series=keep_series, map=map, preset=preset, repair=repair, salvage=salvage
    )


def diagnose(
    run: Run | LogChunks | str | Path,
    calibration: Calibration | str | Path,
    *,
    window_s: float | None = None,
    map: str | Path | None = None,
    preset: str | Preset | None = None,
    repair: bool = False,
    salvage: bool = False,
    separation: Run | str | Path | None = None,
) -> Diagnosis:
    """Which fault a log's alarm is, and how big (``fdtde diagnose``; ``calibration.diagnose(run)``).

    A path is opened with :func:`open_log` and detected chunk by chunk; a log of over
    ``calibration.diagnosis.whole_samples`` samples is diagnosed on the window before its
    first alarm.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    calibration : Calibration, str or Path
        A calibration or its file.
    window_s : float, optional
        Seconds after the first alarm that are fitted; default the calibration's
        (``calibration.diagnosis.window_s``, 3 s unless the calibration says otherwise).
    map : path, optional
        Signal map for a log of another tool (and of ``separation``).
    preset : str or Preset, optional
        The model a foreign log is read with; default the calibration's.
    repair, salvage : bool
        See :func:`load_log`.
    separation : Run, str or Path, optional
        A separation experiment's log of the same bench (``fdtde diagnose --separation``; designed by
        :func:`design_separation`), used when the log alone leaves two faults indistinguishable.

    Returns
    -------
    Diagnosis
        ``diagnosis``, ``candidates`` (size, 95 % interval, score), ``separation``, ``to_dict()``.
    """
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    return cal.diagnose(
        run,
        window_s=window_s,
        path=_path_of(run),
        separation=separation,
        map=map,
        preset=preset,
        repair=repair,
        salvage=salvage,
    )


def simulate(
    *,
    preset: str | Preset = "paper",
    scenario: str = "healthy",
    controller: str = "ftc",
    gains: str | Path | None = None,
    duration_s: float | None = None,
    seed: int = 0,
    ct0: float | None = None,
    alpha: float | None = None,
    onset_s: float | None = None,
    estimator: ResidualEstimator | dict | None = None,
    pressure_noise: float | None = None,
    position_quantum: float | None = None,
    profile: str = "sine",
    profile_seed: int = 0,
    day: int = 0,
    faults: Sequence[FaultSpec] | None = None,
) -> Run:
    """One closed-loop run of the EHA (eq. 6-8) with sensors and an optional leak (eq. 3-4).

    Parameters
    ----------
    preset : str or Preset
        Plant and sensors (``paper``, ``paper-literal`` or a TOML path).
    scenario : {"healthy", "leak-abrupt", "leak-incipient"}
        The fault scenario.
    controller : str
        ``ftc`` (the paper's), ``bctde``, ``pid`` or an ablation.
    gains : path, optional
        Controller gains TOML; default the paper's.
    duration_s : float, optional
        Seconds (default 30).
    seed : int
        Noise seed.
    ct0, alpha, onset_s : float, optional
        Leak size C_t0 [m³/(s·Pa½)], evolution rate α [1/s], onset T_m [s].
    estimator : ResidualEstimator, optional
        SOED and TDE settings in the loop.
    pressure_noise : float, optional
        Std of each chamber pressure's noise [Pa]; default the preset's.
    position_quantum : float, optional
        Position resolution [m]; default the preset's.
    faults : sequence of FaultSpec, optional
        Faults of :mod:`fdtde.model.faults` (any of them, one or several at once), instead of
        ``scenario``'s leak; each carries its own size, α and onset.
    profile : str
        Reference: ``sine`` (the paper's), ``multisine``, ``trapezoid``, ``pick-and-place`` or
        ``csv:FILE`` (columns ``t`` [s], ``y_d`` [m]); see :mod:`fdtde.sim.references`.
    profile_seed : int
        Seed of a pick-and-place profile.
    day : int
        Day seed of a bench-grade preset (oil temperature, pressure-sensor biases).

    Returns
    -------
    Run
        Measurements and ground truth (``x1, x2, x3, c_t, delta``); write it with
        :func:`fdtde.io.mcap.writer.write_run`.
    """
    return (
        _closed_loop(
            preset=preset,
            scenario=scenario,
            controller=controller,
            gains=gains,
            duration_s=duration_s,
            seed=seed,
            ct0=ct0,
            alpha=alpha,
            onset_s=onset_s,
            estimator=estimator,
            pressure_noise=pressure_noise,
            position_quantum=position_quantum,
            profile=profile,
            profile_seed=profile_seed,
            day=day,
            faults=faults,
        )
        .advance()
        .run(0)
    )


def _closed_loop(
    *,
    preset: str | Preset = "paper",
    scenario: str = "healthy",
    controller: str = "ftc",
    gains: str | Path | None = None,
    duration_s: float | None = None,
    seed: int = 0,
    ct0: float | None = None,
    alpha: float | None = None,
    onset_s: float | None = None,
    estimator: ResidualEstimator | dict | None = None,
    pressure_noise: float | None = None,
    position_quantum: float | None = None,
    profile: str = "sine",
    profile_seed: int = 0,
    day: int = 0,
    faults: Sequence[FaultSpec] | None = None,
) -> ClosedLoop:
    p = preset if isinstance(preset, Preset) else load_preset(preset)
    changes: dict[str, Any] = {
        k: v
        for k, v in (("pressure_noise_std", pressure_noise), ("position_quantum", position_quantum))
        if v is not None
    }
    if changes:
        p = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, **changes))
    if faults:
        if scenario != "healthy" or ct0 is not None:
            raise UsageError("give either a leak scenario (--scenario, --ct0) or faults (--fault), not both")
        scen = fault_scenario(
            list(faults),
            duration_s=30.0 if duration_s is None else duration_s,
            profile=profile,
            profile_seed=profile_seed,
        )
    else:
        scen = make_scenario(
            scenario,
            duration_s=duration_s,
            ct0=ct0,
            alpha=alpha,
            onset_s=onset_s,
            profile=profile,
            profile_seed=profile_seed,
        )
    source = str(gains) if gains else (f"preset {p.name}" if p.controllers else "defaults")
    ctrl = make_controller(controller, p.gains(load_gains(gains) if gains else None), source)
    if isinstance(estimator, dict):  # some settings changed: on top of the preset's
        estimator = ResidualEstimator.from_preset_table(p.estimator).with_overrides(estimator)
    return ClosedLoop(p, scen, seeds=[seed], controller=ctrl, estimator=estimator, days=[day])


def simulate_to(
    path: str | Path, *, chunk_samples: int = CHUNK_SAMPLES, progress: Any = None, **kwargs: Any
) -> dict[str, Any]:
    """Simulate one run (the arguments of :func:`simulate`) and write it as an fdtde MCAP log, chunk by chunk.

    Memory holds one chunk, so a day at 1 kHz (``duration_s=86400``) is written in bounded memory;
    the log is the one ``write_run(simulate(...), path)`` writes (tests/test_stream.py).

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file (written atomically: a temporary file, then renamed).
    chunk_samples : int
        Samples simulated and written at a time.
    progress : callable, optional
        ``progress(total_samples)`` returning a tqdm-like bar (``update(n)``, ``close()``).
    **kwargs
        As :func:`simulate`.

    Returns
    -------
    dict
        ``samples``, ``metadata`` and the tracking indices ``rms_error_mm``, ``rms_effort_v``.
    """
    from fdtde._util.atomic import atomic_output
    from fdtde.io.mcap.writer import RunWriter

    loop = _closed_loop(**kwargs)
    bar = progress(loop.samples) if progress else None
    sq_e = sq_u = 0.0
    with atomic_output(path) as fh:
        writer = None
        while not loop.done:
            run = loop.advance(chunk_samples).run(0)
            if writer is None:
                writer = RunWriter(
                    fh,
                    metadata=run.metadata,
                    start_ns=run.start_ns,
                    period=loop.tau,
                    extra=tuple(k for k in run.signals if k not in CORE_SIGNALS),
                )
            writer.write(run)
            sq_e += float(np.sum((run["x1"] - run["y_d"]) ** 2))
            sq_u += float(np.sum(run["u"] ** 2))
            if bar is not None:
                bar.update(len(run))
        if writer is not None:  # a run has at least one chunk
            writer.close()
    if bar is not None:
        bar.close()
    n = loop.samples
    return {
        "samples": n,
        "metadata": loop.metadata[0],
        "rms_error_mm": float(np.sqrt(sq_e / n)) * 1e3,
        "rms_effort_v": float(np.sqrt(sq_u / n)),
    }


def _base_preset(preset: str | Preset | None, map: str | Path | None) -> Preset | None:
    """The base preset an identification starts from: the one given, else the map's, else none (the log's)."""
    if isinstance(preset, Preset):
        return preset
    if preset is not None:
        return load_preset(preset)
    if map is not None:
        from fdtde.io.foreign.signalmap import load_map

        named = load_map(map).default_preset()
        return load_preset(named) if named else None
    return None


def identify(
    run: "Run | LogChunks | str | Path | Sequence[Run | LogChunks | str | Path]",
    *,
    preset: str | Preset | None = None,
    window_s: float = 0.5,
    pressure_lag_s: float | None = None,
    groups: Sequence[str] | None = None,
    map: str | Path | None = None,
    repair: bool = False,
    salvage: bool = False,
) -> "Identification | PumpIdentification":
    """Identify a plant's parameters from healthy logs (``fdtde identify``), for either kind of EHA.

    A valve-controlled base preset: g_a, g_b, h_a, h_b (h_c held) from one log by integral-form
    least squares; a log of more than :data:`fdtde.identification.stretch.MAX_SAMPLES` samples is
    identified on its stretch of that many samples whose command varies most, read in one pass in
    bounded memory (``result.settings["stretch"]`` says which; absent for a whole log). A
    pump-controlled one (``[plant] kind = "pump"``, e.g. ``real-eha``): from several logs, every
    choice made on held-out runs (:func:`fdtde.identification.pump.identify_pump`; write its
    preset with :func:`fdtde.identification.pump.pump_preset` and ``preset_toml``).

    Parameters
    ----------
    run : Run, LogChunks, str or Path, or a sequence of them
        Healthy logs (a path or URL is opened with :func:`open_log`); one for a valve plant.
    preset : str or Preset, optional
        Base preset (friction, supply, sensors); default the map's ``preset``, else the log's own,
        else ``paper``. Its plant kind decides which identification runs.
    window_s : float
        Integration window [s].
    pressure_lag_s : float, optional
        The pressure sensors' time constant [s] (their datasheet's); default the base preset's
        ``[bench] p_lag_s``, else 0. Held, never fitted.
    groups : sequence of str, optional
        A pump's runs' load levels (runs of a level share their load terms); default one level.
    map : path, optional
        Signal map for a log of another tool.
    repair, salvage : bool
        See :func:`load_log`.

    Returns
    -------
    Identification or PumpIdentification
        ``estimates``, ``ci95``, ``refused`` (empty when it can be trusted), ``to_dict()``.
    """
    runs: list[Run | LogChunks | str | Path] = list(run) if isinstance(run, (list, tuple)) else [run]  # type: ignore[list-item]
    base = _base_preset(preset, map)
    if base is not None and base.plant.pump:
        from fdtde.identification.pump import identify_pump
        from fdtde.io.reader import as_log

        levels = [str(g) for g in groups] if groups is not None else ["1"] * len(runs)
        if len(levels) != len(runs):
            raise UsageError(f"groups= names {len(levels)} load level(s) for {len(runs)} log(s)")
        logs = []
        for r in runs:
            log = as_log(r, map=map, preset=base, repair=repair, salvage=salvage)
            logs.append(log if isinstance(log, Run) else log.read())
        names = [Path(p).name if (p := _path_of(r)) else f"run {i + 1}" for i, r in enumerate(runs)]
        return identify_pump(logs, groups=levels, names=names, window_s=window_s)
    if len(runs) != 1:
        raise UsageError(
            "a valve-controlled preset is identified from one log; several logs go with a pump-controlled "
            "base preset (preset='real-eha', or one with [plant] kind = \"pump\")"
        )
    return _identify_valve(
        runs[0],
        preset=base if base is not None else preset,
        window_s=window_s,
        pressure_lag_s=pressure_lag_s,
        map=map,
        repair=repair,
        salvage=salvage,
    )


def _identify_valve(
    run: "Run | LogChunks | str | Path",
    *,
    preset: str | Preset | None,
    window_s: float,
    pressure_lag_s: float | None,
    map: str | Path | None,
    repair: bool,
    salvage: bool,
) -> Identification:
    """A valve-controlled plant's identification from one log (:func:`identify`)."""
    from fdtde.identification.stretch import MAX_SAMPLES, identification_stretch
    from fdtde.estimation.residual import SETTLE_S

    if isinstance(run, Run):
        log = None if len(run) <= MAX_SAMPLES else LogChunks.of_run(run)
    else:
        log = (
            run
            if isinstance(run, LogChunks)
            else open_log(
                run,
                map=map,
                preset=preset,
                repair=repair,
                salvage=salvage,
                extra=False,  # identification reads the core signals only
            )
        )
    meta = log.metadata if log is not None else run.metadata  # type: ignore[union-attr]
    if meta.get("healthy") is not None and not meta["healthy"]:  # refused before the log is read
        raise UsageError(f"{_path_of(run) or 'run'}: its metadata says the run is faulty; identify on a healthy log")
    stretch: dict[str, Any] | None = None
    if log is None:
        assert isinstance(run, Run)
        r = run
    else:
        r, stretch = identification_stretch(log)
    from fdtde.identification.identify import identify as _identify

    settle = SETTLE_S if stretch is None else stretch["t0_s"] + SETTLE_S  # the estimator starts afresh there
    result = _identify(r, model_of(r, preset), window_s=window_s, pressure_lag_s=pressure_lag_s, settle_s=settle)
    if stretch is not None:
        result.settings["stretch"] = stretch
    return result


def replay(
    run: "Run | LogChunks | str | Path",
    controllers: Sequence[str] = ("pid", "bctde", "ftc"),
    *,
    mode: str = "shadow",
    preset: str | Preset | None = None,
    gains: str | Path | None = None,
    map: str | Path | None = None,
    repair: bool = False,
    salvage: bool = False,
    window: tuple[float, float] | None = None,
) -> Replay:
    """Replay a log through alternative controllers (``shadow`` or ``twin``).

    A replay holds the log and every controller's traces whole: a log of more than
    :data:`fdtde.replays.MAX_SAMPLES` samples is refused (read no further than that), and
    ``window`` replays a part of it, read alone (:meth:`LogChunks.window`).

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    controllers : sequence of str
        Controller names.
    mode : {"shadow", "twin"}
        shadow: each controller's commands on the recorded measurements; twin: each
        controller's loop closed on the model plus the log's extra disturbance.
    preset : str or Preset, optional
        Model; default the log's own, else ``paper``.
    gains : path, optional
        Controller gains TOML.
    map : path, optional
        Signal map for a log of another tool.
    repair, salvage : bool
        See :func:`load_log`.
    window : (float, float), optional
        Replay the samples with ``t0 <= time <= t1`` [s of log time] only: the controllers start
        afresh at ``t0``, on the window's time from 0, and a simulated log's reference is
        differentiated from its logged ``y_d`` there (its exact form is for the log's own clock).

    Returns
    -------
    Replay

    Raises
    ------
    UsageError
        A log too long to replay whole without ``window``.
    """
    from fdtde.replays import bounded_run, replay as _replay

    path = _path_of(run)
    log = (
        LogChunks.of_run(run)
        if isinstance(run, Run)
        else run
        if isinstance(run, LogChunks)
        else open_log(run, map=map, preset=preset, repair=repair, salvage=salvage)
    )
    r = bounded_run(log, window, path=path)

    return _replay(
        r,
        list(controllers),
        mode,
        preset=preset if map is None else None,
        gains=load_gains(gains) if gains else None,
        path=path,
    )


def compare(
    scenario: int | str = 1,
    controllers: Sequence[str] = ("pid", "bctde", "ftc"),
    *,
    n_seeds: int = 1,
    preset: str | Preset = "paper",
    gains: str | Path | None = None,
    keep_traces: bool = False,
) -> Comparison:
    """The paper's performance indices (eq. 39) per controller on scenario 1 or 2 (Table 2).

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
    from fdtde.paper.compare import compare as _compare, scenario_name

    scenario_name(scenario)
    p = preset if isinstance(preset, Preset) else load_preset(preset)
    return _compare(
        p,
        int(scenario),
        list(controllers),
        n_seeds=n_seeds,
        gains=load_gains(gains) if gains else None,
        gains_source=str(gains or "defaults"),
        keep_traces=keep_traces,
    )
