"""The bank on healthy data: where a log is still healthy, the damping it shows there, the bank's scores
over sliding windows, which samples it can judge, and its highest score on a healthy log (what the
calibration learns the bank's own threshold from, :mod:`fdtde.diagnosis.bank_scan`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from fdtde.detect.conditions import V_HOLD
from fdtde.diagnosis.bank_scan import held_max, scan
from fdtde.diagnosis.equations import equation_residuals
from fdtde.diagnosis.settings import DEFAULT, DiagnosisSettings
from fdtde.diagnosis.signatures import Signatures
from fdtde.diagnosis.whitening import PHYSICAL, judged, nuisance, whiten
from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.diagnosis.equations import EquationResiduals
    from fdtde.io.run import Run
    from fdtde.model.params import EhaParams


def measured_damping(
    res: EquationResiduals, plant: EhaParams, base: slice, friction_v: float = DEFAULT.friction_v
) -> float | None:
    """The damping ``b`` the healthy segment shows: the model's minus the mechanics residual's slope in ẏ.

    ``r_m = ÿ − g_a·P_L + b·ẏ`` of a plant damped by ``b'`` is ``(b − b')·ẏ``; the baseline regression's
    velocity coefficient is ``b − b'``. None (the model's) when the segment barely moves or the
    result is not positive.

    Parameters
    ----------
    res : EquationResiduals
    plant : EhaParams
    base : slice
    friction_v : float
        Speed scale of the healthy regression's Coulomb term [m/s].

    Returns
    -------
    float or None
    """
    X = nuisance(res, base, friction_v)
    if X.shape[0] < 10 or float(np.ptp(res.v[base])) < 2 * V_HOLD:
        return None
    coef, *_ = np.linalg.lstsq(X, res.r[base, 0], rcond=None)
    b = plant.g_b + plant.k_f + plant.f_c - float(coef[1])
    return b if np.isfinite(b) and b > 0 else None


def healthy_segment(
    t: np.ndarray, settle_s: float, t_alarm: float | None = None, settings: DiagnosisSettings = DEFAULT
) -> tuple[int, int]:
    """Sample range the residuals are learned on: from settling for at most ``settings.baseline_s``.

    It starts ``settings.settle_guard_s`` after settling and ends ``settings.alarm_guard_s`` before
    ``t_alarm`` at the latest: a detector that alarms late would otherwise put
    the fault itself into the "healthy" segment.

    Parameters
    ----------
    t : ndarray
        Time stamps [s].
    settle_s : float
        The calibration's settling time [s].
    t_alarm : float, optional
        The first alarm.
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    tuple of int
    """
    s = settings
    b0 = int(np.searchsorted(t, t[0] + max(SETTLE_S, settle_s) + s.settle_guard_s))
    end = t[min(b0, t.size - 1)] + s.baseline_s
    return b0, int(np.searchsorted(t, end if t_alarm is None else min(t_alarm - s.alarm_guard_s, end)))


def bank_scores(
    res: EquationResiduals,
    plant: EhaParams,
    base: slice,
    sigs: Mapping[str, np.ndarray] | None = None,
    settings: DiagnosisSettings = DEFAULT,
) -> tuple[np.ndarray, np.ndarray]:
    """The bank's best physical score on every window of ``settings.scan_s`` after ``base``.

    See :mod:`~fdtde.diagnosis.bank_scan`.

    Parameters
    ----------
    res : EquationResiduals
        The log's residual equations.
    plant : EhaParams
        The model.
    base : slice
        The healthy segment.
    sigs : dict, optional
        :func:`~fdtde.diagnosis.signatures.signatures` of ``res``.
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    time, score : ndarray
        Window end times (from a full window after ``base``) and their scores.
    """
    t = res.time
    tau = float(np.median(np.diff(t)))
    n = max(2, int(round(settings.scan_s / tau)))
    sl = slice(base.stop, t.size)
    if sl.stop - sl.start <= n:
        return t[:0], np.zeros(0)
    y, cols, c_sum = whiten(res, plant, base, sl, sigs, settings, lazy=True)  # one signature whitened at a time
    judged = covered(res, base, sl, plant, settings)
    score = scan(y, cols, c_sum, n, PHYSICAL, judged, settings.min_covered)
    return t[sl][n:], score[n:]


def covered(
    res: EquationResiduals, base: slice, sl: slice, plant: EhaParams, settings: DiagnosisSettings = DEFAULT
) -> np.ndarray:
    """Samples of ``sl`` the bank may judge: moving within the healthy segment's velocity range, the valve in its range.

    The velocity range is the segment's ± ``settings.cover_margin`` of it (at most ``cover_max_v``).

    The healthy segment's regression is extrapolated elsewhere, and a healthy log that later moves
    faster or the other way scored like a fault (pick-and-place: ~450 against ~20 on multisine). At
    rest (``|ẏ| <`` the envelope's ``V_HOLD``) static friction holds any load pressure and the spool's
    overlap any small command: the model says nothing there (a trapezoid's holds scored ~1200). The
    velocity follows the reference, not the fault, so a fault does not move itself out of coverage.
    A saturated command (``settings.saturation`` of ``u_max``) or a pressure drop across the metering
    land below ``settings.valve_min_drop`` of the
    supply leaves the orifice model (a pick-and-place slamming into ±P_s at ±10 V scored ~1500 with
    the identified model): the hydraulics and chamber rate are not judged there, the mechanics are.

    Parameters
    ----------
    res : EquationResiduals
    base, sl : slice
        The healthy segment and the judged samples.
    plant : EhaParams
        The model (``P_s``, ``u_max``).
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    ndarray, shape (n, 4)
        Per equation (:data:`~fdtde.diagnosis.equations.EQUATIONS`): 1.0 where judged, else 0.0.
        The mechanics need only the motion; the hydraulics and the chamber equations the valve in
        range too (at a hold the overlap closes the lands and the chambers drift towards each other).
    """
    vb = res.v[base]
    lo, hi = float(vb.min()), float(vb.max())
    m = min(settings.cover_margin * (hi - lo), settings.cover_max_v)
    v = res.v[sl]
    return judged(res, sl, (v >= lo - m) & (v <= hi + m) & (np.abs(v) >= V_HOLD), plant, settings)


def bank_healthy_max(
    run: Run,
    plant: EhaParams,
    *,
    settle_s: float,
    command_delay: int = 0,
    settings: DiagnosisSettings = DEFAULT,
) -> float | None:
    """Highest held bank score on a healthy log (what :func:`fdtde.diagnosis.bank_scan.threshold_from` needs).

    Parameters
    ----------
    run : Run
        A healthy log.
    plant : EhaParams
        The model.
    settle_s : float
        Settling time [s].
    command_delay : int
        Periods between the logged command and the valve.
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    float or None
        None when the log is too short for the bank.
    """
    res = equation_residuals(run, plant, command_delay=command_delay)
    b0, b1 = healthy_segment(res.time, settle_s, settings=settings)
    if b1 - b0 < 2 or res.time[min(b1, res.time.size - 1)] - res.time[b0] < settings.min_baseline_s:
        return None
    base = slice(b0, b1)
    damping = measured_damping(res, plant, base, settings.friction_v)
    # the signatures made one at a time as the scan asks (the same values as signatures(): memory)
    st, score = bank_scores(res, plant, base, Signatures(res, plant, damping=damping), settings)
    return held_max(st, score, settings.bank_hold_s) if st.size else None
