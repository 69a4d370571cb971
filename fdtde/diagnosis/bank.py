"""Which fault, how big, how sure: a bank of one regression per fault hypothesis, after the alarm.

:func:`diagnose` takes a log and a calibration:

1. the calibration's detector says whether and when there is an alarm (inside the calibration
   envelope; an alarm outside it is not a fault diagnosis: ``"unknown"``) — or the bank itself, when
   the calibration learned its threshold and it sees the change first (:mod:`fdtde.diagnosis.bank_scan`;
   ``detected_by``);
2. the three residual equations of the log (:mod:`fdtde.diagnosis.equations`) are learned where it is
   still healthy — the first ``baseline_s`` after settling, ending ``alarm_guard_s`` before the alarm at the latest
   (a detector that alarms late must not put the fault into it), regressed per equation on what a healthy bench
   adds to the model (an offset, viscous and Coulomb friction: ``[1, ẏ, tanh(ẏ/1 mm/s)]``) — and
   whitened by that segment's spread;
3. in a window of ``window_s`` after the alarm the change of the residuals is fitted by each
   fault's signature (its size, plus any free nuisance parameter of its own), by least squares on
   the three equations stacked; the generalized likelihood ratio of each hypothesis against "no
   change" is ``GLR = ΔSSR`` in whitened units, corrected for the residuals' autocorrelation (an
   AR(1) effective sample size), and scored with a BIC penalty ``k·ln n_eff``;
4. the decision: the best-scoring hypothesis whose size is physical (a leak ≥ 0, a loss in
   (0, 1), more friction) — unless its score is below ``min_score``, it explains less than
   ``min_explained`` of the change (then ``"unknown"``: no hypothesis explains the residual), or
   the runner-up scores within ``score_margin`` or ``score_rel_margin`` of it (then ``"unknown"``,
   naming both as indistinguishable on this log).

Every number named here is a :class:`~fdtde.diagnosis.settings.DiagnosisSettings` field, saved in
the calibration. Sizes come with 95 % intervals from the whitened least squares (autocorrelation-corrected).
``isolated_at_s`` is the first time after which growing windows keep the final answer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

from fdtde.diagnosis.result import Candidate, Diagnosis
from fdtde.diagnosis.bank_healthy import bank_scores, healthy_segment, measured_damping
from fdtde.diagnosis.bank_scan import first_change
from fdtde.diagnosis.settings import DEFAULT, DiagnosisSettings
from fdtde.diagnosis.equations import equation_residuals
from fdtde.diagnosis.signatures import signatures
from fdtde.diagnosis.whitening import fit_whitened, whiten
from fdtde.estimation.residual import SETTLE_S
from fdtde.io.chunks import LogChunks

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.diagnosis.bank_scan import BankThreshold
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.model.params import Preset
    from fdtde.diagnosis.equations import EquationResiduals
    from fdtde.model.params import EhaParams
    from fdtde.io.run import Run
    from fdtde.detect.detection import Detection


class CalibrationLike(Protocol):
    """What :func:`diagnose` reads of a calibration (:class:`fdtde.calibration.result.Calibration` has it)."""

    preset: Preset
    estimator: ResidualEstimator
    bank: BankThreshold | None
    diagnosis: DiagnosisSettings

    @property
    def settle_s(self) -> float:
        """Initial time without alarms [s]."""
        ...

    def evaluate(self, run: Any, *, path: str | None = None, keep_series: bool = True) -> Detection:
        """Alarms of a log.

        Parameters
        ----------
        run : Run or LogChunks
            The log.
        path : str, optional
            Named in errors.
        keep_series : bool
            Keep the per-sample series.

        Returns
        -------
        Detection
        """
        ...


def _candidate(c: dict[str, Any]) -> Candidate:
    return Candidate(c["fault"], c["size"], (c["size_ci95"][0], c["size_ci95"][1]), c["unit"], c["score"])


def fit_bank(
    res: EquationResiduals,
    plant: EhaParams,
    base: slice,
    win: slice,
    sigs: dict | None = None,
    settings: DiagnosisSettings = DEFAULT,
) -> list[dict[str, Any]]:
    """Fit every hypothesis on the window ``win`` against the healthy segment ``base``.

    Parameters
    ----------
    res : EquationResiduals
        :func:`~fdtde.diagnosis.equations.residual_equations` of the log.
    plant : EhaParams
        The model.
    base, win : slice
        Sample ranges: healthy, and after the alarm.
    sigs : dict, optional
        :func:`~fdtde.diagnosis.signatures.signatures` of ``res``, when already computed.
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    list of dict
        Per hypothesis ``fault, size, size_ci95, unit, score, explained, physical``, best first.
    """
    yw, colw, c_sum = whiten(res, plant, base, win, sigs, settings)
    out = fit_whitened([(yw, colw)], c_sum * (win.stop - win.start), settings)
    _supply_from_level(out, res, plant, base, win, settings.ci_z)
    out.sort(key=lambda c: (c["physical"], c["score"]), reverse=True)
    return out


def _supply_from_level(cands, res, plant, base: slice, win: slice, ci_z: float) -> None:
    """Size a supply drop from where the chamber sum settles, when the log has chamber pressures.

    A symmetric valve holds ``P1 + P2`` at the supply pressure; the linearized hydraulics
    signature overshoots a large drop (measured 30 % on the bench), the level does not.
    """
    if not np.any(res.r[:, 2]):
        return
    tail = slice(max(win.start, win.stop - max(2, (win.stop - win.start) // 4)), win.stop)
    s_base = res.p1[base] + res.p2[base]
    s_tail = res.p1[tail] + res.p2[tail]
    for c in cands:
        if c["fault"] == "supply-pressure-drop":
            f = float(np.median(s_base) - np.median(s_tail)) / plant.P_s
            se = float(np.std(s_tail) + np.std(s_base)) / plant.P_s / np.sqrt(max(tail.stop - tail.start, 1) / 20.0)
            c["size"], c["size_ci95"] = f, [f - ci_z * se, f + ci_z * se]
            c["physical"] = bool(c["physical"] and 0.0 < f < 1.0)


def decide(cands: list[dict[str, Any]], settings: DiagnosisSettings = DEFAULT) -> tuple[str, str, list[str]]:
    """The decision rule of the module docstring: ``(diagnosis, reason, indistinguishable)``.

    Parameters
    ----------
    cands : list of dict
        :func:`fit_bank`'s output.
    settings : DiagnosisSettings
        The bank's settings (``min_score``, ``min_explained``, ``score_margin``, ``score_rel_margin``).

    Returns
    -------
    tuple
    """
    phys = [c for c in cands if c["physical"]]
    if not phys:
        return "unknown", "no hypothesis has a physical size", []
    best = phys[0]
    if best["score"] < settings.min_score or best["explained"] < settings.min_explained:
        return (
            "unknown",
            (
                f"no hypothesis explains the change (best {best['fault']}: score {best['score']:.1f}, "
                f"{best['explained']:.0%} explained)"
            ),
            [],
        )
    if len(phys) > 1 and phys[1]["score"] > best["score"] - max(
        settings.score_margin, settings.score_rel_margin * best["score"]
    ):
        return (
            "unknown",
            (
                f"{best['fault']} and {phys[1]['fault']} explain it alike on this log "
                f"(scores {best['score']:.1f}, {phys[1]['score']:.1f})"
            ),
            [best["fault"], phys[1]["fault"]],
        )
    return (
        best["fault"],
        f"{best['fault']} explains {best['explained']:.0%} of the change (score {best['score']:.1f})",
        [],
    )


def diagnose(
    run: Run | LogChunks,
    calibration: CalibrationLike,
    *,
    window_s: float | None = None,
    settings: DiagnosisSettings | None = None,
    path: str | None = None,
    detection: Detection | None = None,
    separation: Run | None = None,
) -> Diagnosis:
    """Diagnose a log: detect with ``calibration``, then isolate and size (module docstring).

    A log read chunk by chunk (:class:`~fdtde.io.chunks.LogChunks`) is detected in bounded memory,
    then diagnosed whole up to ``settings.whole_samples``; a longer one (a day at 1 kHz) on the window
    from ``settings.before_s`` before its first alarm to ``window_s + 1`` after it, whose first seconds
    are then the healthy segment (the bank's own scan covers that window only).

    Parameters
    ----------
    run : Run or LogChunks
        The log.
    calibration : Calibration
        Its detector, threshold, model and estimator.
    window_s : float, optional
        Window after the first alarm that is fitted [s]; default ``settings.window_s``.
    settings : DiagnosisSettings, optional
        The bank's settings; default the calibration's (``calibration.diagnosis``).
    path : str, optional
        Named in errors.
    detection : Detection, optional
        ``calibration.evaluate(run)`` when the caller already has it (not computed again).
    separation : Run, optional
        A log of the same bench recorded after the alarm on a separation experiment (``fdtde excite
        --separate``): when the log alone leaves two hypotheses indistinguishable, every hypothesis is
        fitted again with one size to the log's window and this log together
        (:mod:`fdtde.diagnosis.separation`), and that decides.

    Returns
    -------
    Diagnosis
    """
    cfg = settings if settings is not None else calibration.diagnosis
    window_s = cfg.window_s if window_s is None else float(window_s)
    if isinstance(run, LogChunks):  # a log read chunk by chunk: whole if short, else the window
        read = _read_chunks(run, calibration, cfg, window_s, detection, path)
        if isinstance(read, Diagnosis):
            return read
        run, detection = read
    det = detection if detection is not None else calibration.evaluate(run, path=path)
    times = det.alarm_events.times[~det.alarm_outside_calibration]
    # alarms raised outside the calibration envelope are no detection; the bank still scans the log
    outside_only = (
        f"{det.alarms} alarm(s), all outside the calibration envelope" if det.alarms and not times.size else None
    )
    t_det = float(times[0]) if times.size else None
    model = calibration.preset
    whole = cast("Run", run)  # a log read chunk by chunk was read (or cut to its window) above
    res = equation_residuals(whole, model.plant, command_delay=calibration.estimator.command_delay)
    t = res.time
    b0, b1 = healthy_segment(t, calibration.settle_s, t_det, cfg)
    if t[min(b1, t.size - 1)] - t[min(b0, t.size - 1)] < cfg.min_baseline_s:
        return _too_short(t_det, outside_only, cfg, window_s)
    base = slice(b0, b1)
    damping = measured_damping(res, model.plant, base, cfg.friction_v)
    sigs = signatures(res, model.plant, damping=damping)
    threshold = calibration.bank.threshold if calibration.bank is not None else None
    t_bank = None
    if threshold is not None:
        st, score = bank_scores(res, model.plant, base, sigs, cfg)
        t_bank = first_change(st, score, 0, threshold=float(threshold), hold_s=cfg.bank_hold_s)
    if t_bank is not None and (t_det is None or t_bank < t_det):
        t_alarm, detected_by = t_bank, "bank"
    elif t_det is not None:
        t_alarm, detected_by = t_det, "detector"
    else:
        why = f"{outside_only}, and no change" if outside_only else "no alarm, and no change"
        return Diagnosis(
            "unknown" if outside_only else "healthy",
            window_s=window_s,
            reason=f"{why} in the residual equations" + (": not a fault diagnosis" if outside_only else ""),
        )
    w1 = int(np.searchsorted(t, t_alarm + window_s))
    if w1 - int(np.searchsorted(t, t_alarm)) < 20:
        return Diagnosis(
            "unknown",
            first_alarm_s=t_alarm,
            window_s=window_s,
            detected_by=detected_by,
            reason="the log ends too soon after the alarm to isolate",
        )
    w0 = int(np.searchsorted(t, t_alarm))
    cands = fit_bank(res, model.plant, base, slice(w0, w1), sigs, cfg)
    name, why, same = decide(cands, cfg)
    joint = None
    if separation is not None and same:
        from fdtde.diagnosis.separation import joint_candidates

        sep = equation_residuals(separation, model.plant, command_delay=calibration.estimator.command_delay)
        joint = joint_candidates(
            res,
            model.plant,
            base,
            slice(w0, w1),
            sigs,
            sep,
            start_s=float(sep.time[0]) + max(SETTLE_S, calibration.settle_s) + cfg.settle_guard_s,
            damping=damping,
            settings=cfg,
        )
        alone = why
        name, why, same = decide(joint, cfg)
        judged = joint[0]["separation_samples"] if joint else 0
        why = f"with the separation log ({judged} samples judged): {why} (the log alone: {alone})"
    settled = _isolated_at(res, model.plant, base, w0, w1, t_alarm, sigs, cfg, name)
    return Diagnosis(
        name,
        candidates=[_candidate(c) for c in cands],
        first_alarm_s=t_alarm,
        isolated_at_s=settled,
        reason=why,
        indistinguishable=same,
        window_s=window_s,
        detected_by=detected_by,
        separation=None
        if joint is None
        else [
            Candidate(c["fault"], c["size"], (c["size_ci95"][0], c["size_ci95"][1]), c["unit"], c["score"])
            for c in joint
        ],
    )


def _read_chunks(
    run: LogChunks,
    calibration: CalibrationLike,
    cfg: DiagnosisSettings,
    window_s: float,
    detection: Detection | None,
    path: str | None,
) -> "tuple[Run, Detection] | Diagnosis":
    """A log read chunk by chunk, detected in bounded memory, then read whole if short, else its window.

    A long log without an alarm inside the envelope is answered without being read again (a
    :class:`Diagnosis`: healthy, or unknown when its alarms all fall outside the envelope).
    """
    det = detection if detection is not None else calibration.evaluate(run, path=path, keep_series=False)
    times = det.alarm_events.times[~det.alarm_outside_calibration]
    if det.samples <= cfg.whole_samples:
        return run.read(), det
    if times.size:
        t_a = float(times[0])
        return run.window(max(0.0, t_a - cfg.before_s), t_a + window_s + 1.0), det
    if not det.alarms:
        return Diagnosis(
            "healthy",
            window_s=window_s,
            reason=f"no alarm (the bank scans a log of over {cfg.whole_samples} samples only around "
            "an alarm of the detector)",
        )
    return Diagnosis(  # only alarms outside the envelope, and the bank scans a long log only around an alarm
        "unknown",
        window_s=window_s,
        reason=f"{det.alarms} alarm(s), all outside the calibration envelope: not a fault diagnosis",
    )


def _isolated_at(
    res: EquationResiduals,
    plant: EhaParams,
    base: slice,
    w0: int,
    w1: int,
    t_alarm: float,
    sigs: Any,
    cfg: DiagnosisSettings,
    name: str,
) -> float | None:
    """The first end of a growing window after which every longer window gives ``name`` (None if none)."""
    t = res.time
    settled = None
    for end in np.arange(t_alarm + cfg.first_isolation_s, t[w1 - 1] + 1e-9, cfg.isolation_step_s):
        e = int(np.searchsorted(t, end))
        if e - w0 < 20:
            continue
        n2, _, _ = decide(fit_bank(res, plant, base, slice(w0, e), sigs, cfg), cfg)
        if n2 == name:
            settled = settled if settled is not None else float(end)
        else:
            settled = None
    return settled


def _too_short(t_det: float | None, outside_only: str | None, cfg: DiagnosisSettings, window_s: float) -> Diagnosis:
    """The answer when the log holds too little healthy signal before its alarm to learn the residuals on."""
    if t_det is not None:
        return Diagnosis(
            "unknown",
            first_alarm_s=t_det,
            window_s=window_s,
            reason=f"less than {cfg.min_baseline_s:g} s of healthy log before the alarm to learn its residuals on",
        )
    if outside_only:
        return Diagnosis("unknown", window_s=window_s, reason=f"{outside_only}: not a fault diagnosis")
    return Diagnosis(
        "healthy",
        window_s=window_s,
        reason=f"no alarm (the log is too short for the bank: under {cfg.min_baseline_s:g} s after settling)",
    )
