"""The operating envelope a calibration saw, and where a later log leaves it.

A threshold learned on healthy data holds where that data went: a log that moves faster,
accelerates harder or loads the cylinder more than any calibration run did can raise alarms the
healthy residual alone explains. The calibration therefore records, over its healthy samples
after settling, the range of speed ψ2, acceleration ψ3 and load pressure P_L (the
``ENVELOPE_QUANTILE`` and ``1 − ENVELOPE_QUANTILE`` quantiles, widened by ``MARGIN`` of the span, so
that a single spike does not define it). ``detect`` reports the fraction of a log outside it and
marks each alarm raised while the log is outside (within ``NEAR_S`` of the alarm's start) as
*outside calibration* — a separate count, never silently a leak.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual

ENVELOPE_QUANTILE = 0.001
MARGIN = 0.05
#: an alarm counts as outside calibration when the log left the envelope this close to its start [s]
NEAR_S = 0.5
QUANTITIES = {"speed_m_s": "ψ2", "acceleration_m_s2": "ψ3", "load_pressure_pa": "P_L"}


def _columns(res: "Residual") -> dict[str, np.ndarray]:
    p_l = res.p_l if res.p_l is not None else np.full(res.time.shape, np.nan)
    return {"speed_m_s": res.psi[:, 1], "acceleration_m_s2": res.psi[:, 2], "load_pressure_pa": p_l}


def learn_envelope(residuals: Sequence["Residual"], *, settle_s: float = SETTLE_S) -> dict[str, list[float]]:
    """The operating envelope of healthy residuals.

    Parameters
    ----------
    residuals : sequence of Residual
        The calibration's healthy records.
    settle_s : float
        Samples before this time [s] are not used.

    Returns
    -------
    dict of str to [float, float]
        ``speed_m_s``, ``acceleration_m_s2``, ``load_pressure_pa``: low and high bounds.
    """
    out = {}
    for key in QUANTITIES:
        vals = np.concatenate([_columns(r)[key][r.time >= settle_s] for r in residuals])
        vals = vals[np.isfinite(vals)]
        if vals.size == 0:
            continue
        lo, hi = np.quantile(vals, [ENVELOPE_QUANTILE, 1 - ENVELOPE_QUANTILE])
        pad = MARGIN * (hi - lo)
        out[key] = [float(lo - pad), float(hi + pad)]
    return out


def outside(res: "Residual", envelope: dict[str, list[float]]) -> np.ndarray:
    """Per sample: True where the record is outside the envelope in any quantity it has.

    Parameters
    ----------
    res : Residual
        A record.
    envelope : dict
        From :func:`learn_envelope` (an empty one: nothing is outside).

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    cols = _columns(res)
    mask = np.zeros(res.time.shape, dtype=bool)
    for key, (lo, hi) in envelope.items():
        v = cols.get(key)
        if v is not None:
            mask |= np.isfinite(v) & ((v < lo) | (v > hi))
    return mask


def alarms_outside(time: np.ndarray, starts: np.ndarray, mask: np.ndarray, near_s: float = NEAR_S) -> np.ndarray:
    """For each alarm start time: whether the record was outside the envelope near it.

    Parameters
    ----------
    time : ndarray, shape (T,)
        Sample times [s].
    starts : ndarray
        Alarm start times [s].
    mask : ndarray of bool, shape (T,)
        :func:`outside`.
    near_s : float
        How close before or after the start counts [s].

    Returns
    -------
    ndarray of bool
    """
    if not mask.any():
        return np.zeros(len(starts), dtype=bool)
    out_t = time[mask]
    idx = np.searchsorted(out_t, np.asarray(starts) - near_s)
    return np.array([i < out_t.size and out_t[i] <= s + near_s for i, s in zip(idx, starts)], dtype=bool)


def summary(mask: np.ndarray, flags: np.ndarray) -> dict[str, Any]:
    """``outside_envelope_fraction`` and ``alarms_outside_calibration`` for a result's JSON.

    Parameters
    ----------
    mask : ndarray of bool
        :func:`outside`.
    flags : ndarray of bool
        :func:`alarms_outside`.

    Returns
    -------
    dict
    """
    return {"outside_envelope_fraction": float(mask.mean()) if mask.size else 0.0,
            "alarms_outside_calibration": int(np.count_nonzero(flags))}
