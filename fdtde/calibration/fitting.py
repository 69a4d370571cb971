"""Fit a calibration on healthy records: the detector, its threshold μ, the envelope, the leak sizer and the bank.

Every step reads the records chunk by chunk (:mod:`fdtde.calibration.healthy`), so a day-long healthy
log calibrates in bounded memory and the result does not depend on how the records are cut:
:func:`calibrate_residuals` takes residual records, :func:`calibrate_records` healthy logs opened by
:func:`fdtde.calibration.from_logs.calibrate` (the diagnosis bank's own threshold: :mod:`fdtde.calibration.bank`).
The calibration methods themselves are described in :mod:`fdtde.calibration.result`.
"""

from __future__ import annotations

import json
from concurrent.futures import Future
from dataclasses import replace
from typing import TYPE_CHECKING, Any
from collections.abc import Callable, Sequence

import numpy as np

from fdtde._util.errors import CalibrationError, UsageError
from fdtde.detect.base import Detector
from fdtde.calibration.result import Calibration
from fdtde.calibration.settings import CalibrationSettings, DetectorSpec, HealthySummary
from fdtde.calibration.envelope import learn_envelope
from fdtde.calibration.leak_reading import leak_spread
from fdtde.detect.records import HealthyRecords
from fdtde.detect.leakage import LeakageDetector
from fdtde.detect.threshold import ThresholdDetector
from fdtde.calibration.thresholds import WindowMaxima, threshold_from_maxima
from fdtde._util.forked import fork_call
from fdtde.calibration.held_out import shareable, start_held_out_folds
from fdtde.calibration.bank import start_bank
from fdtde.calibration.validation import AUTO_ORDER, group_labels, select_detector
from fdtde.estimation.residual import Residual
from fdtde.diagnosis.settings import DiagnosisSettings

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.calibration.healthy import HealthyLog


def calibrate_residuals(
    residuals: "Sequence[Residual] | HealthyRecords",
    inputs: list[dict[str, Any]],
    settings: CalibrationSettings,
    detector: Detector | None = None,
    *,
    diagnosis: DiagnosisSettings | None = None,
    sizer: bool = True,
) -> Calibration:
    """Fit ``detector`` on healthy residuals and compute its threshold μ.

    Residuals carry no chamber pressures, so the diagnosis bank's own threshold is not learned here
    (``bank`` is None: a diagnosis with this calibration relies on the detector's alarms alone);
    :func:`fdtde.calibration.from_logs.calibrate` learns it from the logs, and
    :func:`fdtde.calibration.bank.calibrate_bank` adds it.

    Every step reads the records chunk by chunk (:mod:`fdtde.calibration.healthy`): the fits' exact
    quantiles and least squares, the window maxima, the envelope; memory does not grow with the
    records' length, and the result does not depend on how they are cut.

    Parameters
    ----------
    residuals : sequence of Residual, or HealthyRecords
        One per healthy input, all made with the same estimator settings (records in memory, or
        read chunk by chunk and again for each pass).
    inputs : list of dict
        Provenance of each input (path, sha256, samples...), stored as is.
    settings : CalibrationSettings
        Method and its settings.
    detector : Detector, optional
        Default :class:`ThresholdDetector` (the paper's ``|δ̂| > μ``).
    diagnosis : DiagnosisSettings, optional
        The diagnosis bank's settings, stored in the calibration (default the defaults).
    sizer : bool
        Fit the leak sizer reported beside a detector that does not size (a held-out fold, which
        only counts alarms, leaves it out).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        No input, inputs made with different settings, or too little data.
    """
    h = HealthyRecords.of(residuals)
    if not len(h):
        raise CalibrationError("no healthy input to calibrate on")
    if not isinstance(residuals, HealthyRecords):
        _same_estimator(h.first_chunks())  # records in memory: checked before any work
    detector = detector or ThresholdDetector()
    s = settings
    detector.fit(h, settle_s=s.settle_s)
    peaks, maxima, healthy_s = [], [], 0.0
    for rec in h:  # one pass: the statistic's peaks and window maxima
        state, wm, kept, peak, period = detector.start(), WindowMaxima(s.resolved()[1], s.settle_s), 0, -np.inf, 1.0
        for r in rec:
            z = detector.score_chunk(r, state).statistic
            keep = r.time >= s.settle_s
            if keep.any():
                kept += int(np.count_nonzero(keep))
                peak = float(np.maximum(peak, np.max(z[keep])))
            wm.push(r.time, z)
            period = r.period
        if kept < 2:
            continue
        healthy_s += kept * period
        peaks.append(peak)
        maxima.append(wm.result(period))
    firsts = h.first_chunks()  # after a full pass: kept (a short log) or one chunk read
    _same_estimator(firsts)
    wmax = np.concatenate(maxima) if maxima else np.empty(0)
    stats = HealthySummary(
        n_runs=len(h),
        duration_s=round(healthy_s, 6),
        max_abs=max(peaks) if peaks else None,
        n_windows=int(wmax.size),
        window_max_median=float(np.median(wmax)) if wmax.size else None,
    )
    if not peaks:
        raise CalibrationError("no healthy signal after the settling time")
    mu, expected = threshold_from_maxima(s.method, s, peaks, wmax, healthy_s)
    size_params: dict[str, Any] = {}
    if sizer and detector.score(firsts[0]).size is None and all(r.p_l is not None for r in firsts):
        # the leak size Ĉ_t ± σ reported beside this detector, its healthy bias learned here too
        size_params = LeakageDetector().fit(h, settle_s=s.settle_s).params()
    return Calibration(
        sizer=size_params,
        mu=mu,
        settings=s,
        detector=DetectorSpec(detector.name, detector.params()),
        estimator=firsts[0].estimator,
        preset=firsts[0].model,
        inputs=inputs,
        healthy=stats,
        expected=expected,
        envelope=learn_envelope(h, settle_s=s.settle_s),  # once per set of records (HealthyRecords.memo)
        diagnosis=diagnosis or DiagnosisSettings(),
    )


def _same_estimator(firsts: Sequence[Residual]) -> None:
    if len({json.dumps(r.estimator.to_dict(), sort_keys=True) for r in firsts}) > 1:
        raise CalibrationError("inputs were processed with different estimator settings")


def calibrate_records(
    records: list[HealthyLog],
    hashes: list[Future | None],
    *,
    settings: CalibrationSettings | None,
    detector: str | Detector | None,
    validate: bool,
    group_by: str | Sequence[str],
    held_out_alarms: str,
    min_model_fit: float | None,
    diagnosis: DiagnosisSettings | None,
) -> Calibration:
    """The calibration of opened healthy logs (:func:`~fdtde.calibration.from_logs.calibrate`' fit).

    Parameters
    ----------
    records : list of HealthyLog
        The healthy logs, each with its model and estimator.
    hashes : list of Future or None
        Each input's SHA-256, being computed on a thread (None for a log without a file).
    settings : CalibrationSettings or None
        Method and its settings (default max-margin).
    detector : str, Detector or None
        As :func:`fdtde.calibrate` (None: the default detector for these logs).
    validate, group_by, held_out_alarms, min_model_fit
        As :func:`fdtde.calibrate`.
    diagnosis : DiagnosisSettings or None
        The bank's settings (default the defaults).

    Returns
    -------
    Calibration
    """
    from fdtde.detect.factory import make_detector

    s = settings or CalibrationSettings()
    fit = check_model_fit(records, min_r2=min_model_fit, settle_s=s.settle_s)
    if held_out_alarms not in ("mark", "refuse"):
        raise UsageError(f"held_out_alarms must be 'mark' or 'refuse', got {held_out_alarms!r}")
    validation: dict[str, Any] = {}
    default_why = None
    labels, what = group_labels(records, group_by)
    if detector is None:
        from fdtde.calibration.default_detector import default_detector

        hours = sum(float(r.t_last - r.t_first) for r in records if r.t_last is not None and r.t_first is not None)
        detector, default_why = default_detector(len(set(labels)), hours / 3600.0, what=what)
    diagnosis = diagnosis or DiagnosisSettings()
    from fdtde.calibration.sensing import learn_sensors

    shared = all(shareable(r) for r in records)
    # the bank's threshold reads the raw logs only: its stretches on forked workers from the start (where the
    # logs may be shared)
    bank = start_bank(
        [r.raw() for r in records],
        records[0].model.plant,
        settle_s=s.settle_s,
        command_delay=records[0].estimator.command_delay,
        settings=diagnosis,
        fork=shared,
    )

    def sense() -> Any:  # the signal checks before any model, and what they detect on held-out groups
        return learn_sensors(
            [r.raw() for r in records], records[0].model, settle_s=s.settle_s, labels=labels if validate else None
        )

    # without held-out groups to measure them on (one group), on a forked worker from the start too; with them,
    # below, in this process (the coverage folds fork workers of their own)
    folds = validate and len(set(labels)) > 1
    sensing = fork_call(sense, fork=shared and not folds)
    cal = None
    if detector != "auto":  # first, so that the folds' workers inherit what it computed (features, JIT code)
        det = make_detector(detector) if isinstance(detector, str) else detector
        cal = calibrate_residuals(HealthyRecords(records), [], s, det, diagnosis=diagnosis)
    finish = None
    if detector == "auto" or validate:  # the held-out folds on forked workers, while the signal checks are learned
        finish = start_held_out_record(
            records, labels, s, detector if isinstance(detector, str) else detector.name, what=what
        )
    if folds:  # here, while the held-out folds run on their workers
        sensing.result()
    if finish is not None:
        name, validation = finish()
        if detector == "auto":
            detector = name
        if validation.get("groups") and not validation["passed"] and held_out_alarms == "refuse":
            raise CalibrationError(
                f"the calibration alarms on its own held-out data: {validation['alarms']} false alarm(s) in "
                f"{validation['hours']:.3g} h of held-out {validation['group_by']} groups "
                f"({validation['alarms_per_hour']:.3g} per h); try --detector auto "
                "(detector='auto'), more healthy data, or "
                "--held-out-alarms mark (held_out_alarms='mark') to write it marked"
            )
    if cal is None:
        det = make_detector(detector) if isinstance(detector, str) else detector
        cal = calibrate_residuals(HealthyRecords(records), [], s, det, diagnosis=diagnosis)
    cal.inputs = [
        {
            "path": r.path,
            "sha256": h.result() if h is not None else None,
            "samples": r.samples,
            "duration_s": float(r.t_last - r.t_first) if r.t_last is not None and r.t_first is not None else 0.0,
            "scenario": r.log.metadata.get("scenario"),
            "seed": r.log.metadata.get("seed"),
            "profile": (r.log.metadata.get("reference") or {}).get("type"),
            "healthy_in_metadata": (None if r.log.metadata.get("healthy") is None else bool(r.log.metadata["healthy"])),
        }
        for r, h in zip(records, hashes)
    ]
    cal.model_fit = fit
    cal.validation = validation
    if default_why is not None:
        cal.validation["default"] = default_why
    cal.leak_spread = leak_spread(cal, records)
    cal.sensors, cal.sensor_coverage = sensing.result()[0]
    cal.bank = bank()
    # the reference profiles the healthy logs followed (where the logs say), for the report
    if cal.envelope is not None:
        cal.envelope = replace(cal.envelope, profiles=tuple(sorted({i["profile"] for i in cal.inputs if i["profile"]})))
    return cal


def check_model_fit(records: Sequence[Any], *, min_r2: float | None, settle_s: float) -> dict[str, Any]:
    """The model-fit figure of healthy records (:func:`fdtde.estimation.modelfit.model_fit`), refused below ``min_r2``.

    Parameters
    ----------
    records : sequence of HealthyLog
        The healthy logs with their model.
    min_r2 : float or None
        The floor (None: measure only).
    settle_s : float
        Settling time [s].

    Returns
    -------
    dict
        ``r2`` (pooled), ``per_log``, ``floor``, ``windows``, ``duration_s``, ``equation``.

    Raises
    ------
    CalibrationError
        The pooled R² is below ``min_r2``, or a log's command sits at its limit in more than
        :data:`~fdtde.estimation.modelfit.MAX_AT_LIMIT` of its samples (a limit cycle, whatever ``min_r2``).
    """
    from fdtde.estimation.modelfit import MAX_AT_LIMIT, SATURATED, ModelFit, model_fit

    fits = [model_fit(iter(r), r.model.plant, settle_s=settle_s) for r in records]
    pooled = ModelFit.pooled(fits)
    model = records[0].model
    doc = {
        "equation": "pressure, flow form",
        "r2": _finite(pooled.r2),
        "per_log": [_finite(f.r2) for f in fits],
        "floor": min_r2,
        "windows": pooled.windows,
        "duration_s": pooled.duration_s,
    }
    if min_r2 is not None and not pooled.r2 >= min_r2:
        worst = int(np.nanargmin([f.r2 for f in fits])) if any(np.isfinite(f.r2) for f in fits) else 0
        raise CalibrationError(
            f"preset {model.name!r} does not describe these logs: its model explains R² = {pooled.r2:.3g} of "
            f"the healthy pressure dynamics over {pooled.windows} windows (floor {min_r2:g}; worst "
            f"{records[worst].path or 'log ' + str(worst)}: {fits[worst].r2:.3g}); every threshold built on it "
            "would measure model error — identify this actuator (`fdtde identify`) and calibrate with that preset",
        )
    for i, f in enumerate(fits):
        if f.saturated_share > MAX_AT_LIMIT:
            raise CalibrationError(
                f"{records[i].path or 'log ' + str(i)}: its command is at the limit (|u| within {1 - SATURATED:.0%} "
                f"of u_max = {records[i].model.plant.u_max:g}) in {f.saturated_share:.0%} of the samples after "
                f"settling (more than {MAX_AT_LIMIT:.0%}): a loop in a limit cycle, or one that cannot "
                "follow its reference, is not a healthy log to calibrate on"
            )
    return doc


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def held_out_record(
    records: Sequence[Any],
    labels: Sequence[str],
    settings: CalibrationSettings,
    detector: str,
    *,
    what: str = "log",
) -> tuple[str, dict[str, Any]]:
    """A detector's false alarms on held-out groups, or for ``auto`` the pick and every candidate's.

    Each fold is calibrated by :func:`calibrate_residuals` with ``settings``
    (:mod:`fdtde.calibration.validation`).

    Parameters
    ----------
    records : sequence of iterables of Residual
        The healthy records (:class:`~fdtde.calibration.healthy.HealthyLog`, or ``[residual]``).
    labels : sequence of str
        Each record's group.
    settings : CalibrationSettings
        The calibration's method and settings.
    detector : str
        A detector's name, or ``auto``.
    what : str
        What a group is.

    Returns
    -------
    (detector, validation)
        The detector (``auto``'s pick) and its ``validation`` record as
        :func:`~fdtde.calibration.from_logs.calibrate` stores it (with ``auto``, also ``selection`` and
        ``candidates``).
    """
    return start_held_out_record(records, labels, settings, detector, what=what)()


def start_held_out_record(
    records: Sequence[Any],
    labels: Sequence[str],
    settings: CalibrationSettings,
    detector: str,
    *,
    what: str = "log",
) -> Callable[[], tuple[str, dict[str, Any]]]:
    """:func:`held_out_record`, started on forked workers (:func:`~fdtde.calibration.held_out.start_held_out_folds`).

    Parameters
    ----------
    records, labels, settings, detector, what
        As :func:`held_out_record`.

    Returns
    -------
    callable
        Called, it waits for the folds and returns ``(detector, validation)`` as :func:`held_out_record`.
    """
    from fdtde.detect.factory import make_detector

    def fit_fold(recs: HealthyRecords, name: str) -> Calibration:
        # a fold counts alarms only: no leak sizer
        return calibrate_residuals(recs, [], settings, make_detector(name), sizer=False)

    names = list(AUTO_ORDER) if detector == "auto" else [detector]
    pending = start_held_out_folds(records, labels, fit_fold, names, what=what)

    def finish() -> tuple[str, dict[str, Any]]:
        vals = pending()
        if detector != "auto":
            return detector, vals[0].to_dict()
        target = settings.target_far_per_hour if settings.method == "pot" else None
        name, vals, why = select_detector(records, fit_fold, vals, what=what, target_per_hour=target, candidates=names)
        picked = next(val for val in vals if val.detector == name)
        return name, picked.to_dict() | {"selection": why, "candidates": [val.to_dict() for val in vals]}

    return finish


def select_on_residuals(
    residuals: Sequence[Residual],
    labels: Sequence[str],
    settings: CalibrationSettings,
    *,
    what: str = "day",
) -> tuple[str, dict[str, Any]]:
    """``--detector auto`` on healthy residuals in memory (the studies' calibrations), one label per residual.

    Parameters
    ----------
    residuals : sequence of Residual
        Healthy residuals.
    labels : sequence of str
        Each one's group (a day, a profile...).
    settings : CalibrationSettings
        The calibration's method and settings.
    what : str
        What a group is.

    Returns
    -------
    (detector, validation)
        As :func:`held_out_record` with ``auto``.
    """
    return held_out_record([[r] for r in residuals], labels, settings, "auto", what=what)
