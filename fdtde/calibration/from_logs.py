"""Calibrate on healthy logs given as paths, Runs or open logs (``fdtde calibrate``): :func:`calibrate`.

Each log is opened once (:class:`~fdtde.io.source.ReadOptions`), refused when its metadata says it
is faulty or its model is non-physical or differs from the first's, and handed to
:func:`fdtde.calibration.fitting.calibrate_records` as a :class:`~fdtde.calibration.healthy.HealthyLog`;
the inputs' SHA-256 (provenance) are computed on a thread beside the fits.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

from fdtde._util.errors import CalibrationError, UsageError
from fdtde._util.files import sha256_of
from fdtde.calibration.fitting import calibrate_records
from fdtde.calibration.result import Calibration, CalibrationSettings
from fdtde.diagnosis.settings import DiagnosisSettings
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.modelfit import FLOOR as MODEL_FLOOR
from fdtde.estimation.residual import SETTLE_S
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.io.source import ReadOptions
from fdtde.model.params import Preset

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.calibration.healthy import HealthyLog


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
    read: ReadOptions | dict[str, Any] | None = None,
    diagnosis: DiagnosisSettings | dict[str, Any] | None = None,
    min_model_fit: float | None = MODEL_FLOOR,
    validate: bool = True,
    group_by: str | Sequence[str] = "log",
    held_out_alarms: str = "mark",
) -> Calibration:
    """Calibrate a detector's threshold μ on healthy logs.

    Parameters
    ----------
    runs : sequence of Run, LogChunks, str or Path
        Healthy logs (paths are opened and read chunk by chunk, once per pass the fits need); one
        whose metadata says it is faulty is refused.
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
    estimator : ResidualEstimator or dict, optional
        SOED and ψ3 settings; default the logs' own (a dict changes only those settings).
    read : ReadOptions or dict, optional
        How a path is read (``map`` for logs of other tools, ``repair``, ``salvage``); the preset
        defaults to ``preset``.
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
    method = method or ("pot" if target_far_per_hour is not None else "max-margin")
    if method != "pot" and target_far_per_hour is not None:
        raise UsageError("a target false-alarm rate goes with method 'pot' (or no method)")
    kw: dict[str, Any] = {} if target_far_per_hour is None else {"target_far_per_hour": target_far_per_hour}
    settings = CalibrationSettings(
        method=method, margin=margin, settle_s=settle_s, quantile=quantile, window_s=window_s, **kw
    )
    if isinstance(diagnosis, dict):
        diagnosis = DiagnosisSettings.from_dict(diagnosis)
    opts = ReadOptions.of(read, preset=preset if isinstance(preset, str) else None)
    records = healthy_logs(runs, preset=preset, estimator=estimator, read=opts)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fdtde-sha256")  # hashlib releases the GIL
    try:
        hashes = [pool.submit(sha256_of, r.path) if r.path else None for r in records]
        return calibrate_records(
            records,
            hashes,
            settings=settings,
            detector=detector,
            validate=validate,
            group_by=group_by,
            held_out_alarms=held_out_alarms,
            min_model_fit=min_model_fit,
            diagnosis=diagnosis,
        )
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def healthy_logs(
    runs: Sequence[Run | LogChunks | str | Path],
    *,
    preset: str | Preset | None,
    estimator: ResidualEstimator | dict | None,
    read: ReadOptions,
) -> list["HealthyLog"]:
    """Each input opened once as a healthy log with its model and estimator, or refused with its name.

    Parameters
    ----------
    runs : sequence of Run, LogChunks, str or Path
        The inputs.
    preset, estimator
        As :func:`calibrate`.
    read : ReadOptions
        How a path is read.

    Returns
    -------
    list of HealthyLog

    Raises
    ------
    CalibrationError
        A log whose metadata says it is faulty, a non-physical model, a model other than the first log's.
    """
    from fdtde.calibration.healthy import HealthyLog
    from fdtde.estimation.residual import model_of, resolve_estimator

    records: list[HealthyLog] = []
    for item in runs:
        if isinstance(item, Run):
            path = item.report.path if item.report else None
            log = LogChunks.of_run(item, path or "")
        elif isinstance(item, LogChunks):
            path, log = (item.report.path if item.report is not None else None), item
        else:
            path, log = str(item), read.chunks(item, extra=False)  # a calibration needs the core signals only
        name = path or f"run {len(records)}"
        if log.metadata.get("healthy") is not None and not log.metadata["healthy"]:
            f = log.metadata.get("fault") or {}
            raise CalibrationError(
                f"{name}: its metadata says the run is faulty (scenario {log.metadata.get('scenario', '?')}, "
                f"C_t0 = {f.get('ct0', '?')}); calibrate on healthy runs only"
            )
        # a log read through a map carries the preset it was read with
        chosen = preset if preset is not None or "map" not in log.metadata else None
        model = model_of(log, chosen)
        problems = model.plant.physical_problems()
        if problems:
            raise CalibrationError(
                f"{name}: the model {model.name!r} is non-physical ({'; '.join(problems)}); "
                "calibrate with a physical preset"
            )
        if records and model.plant != records[0].model.plant:
            raise CalibrationError(
                f"{name}: recorded with other model parameters than the first "
                "input; pass a preset to use one model for all"
            )
        records.append(
            HealthyLog(log, model, resolve_estimator(estimator, log, model, explicit=chosen is not None), path=path)
        )
    return records
