"""The leak estimate read against the healthy logs' own spread of it: the spread learned at calibration
(:func:`leak_spread`) and a later estimate's reading (:func:`read_leak`: above the healthy level or not,
its excess with a 95 % interval and its flow in L/min)."""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Sequence

import numpy as np

#: the load pressure's median is taken over every P_STRIDE-th sample of a healthy log
P_STRIDE = 20


def leak_spread(cal: Any, records: Sequence[Any]) -> dict[str, Any]:
    """Each healthy log's leak estimate Ĉ_t under the calibration, and their spread (what a later estimate
    is read against: :meth:`Calibration.read_leak`); empty with fewer than two logs or no estimate.

    Parameters
    ----------
    cal : Calibration
        The calibration (its detector's or sizer's Ĉ_t).
    records : sequence of HealthyLog
        Its healthy logs.

    Returns
    -------
    dict
    """
    per_log, p_l = [], []
    if len(records) < 2:  # no spread to learn: not worth a pass over the log
        return {}
    for r in records:
        det = cal.evaluate(r.raw(), size=True, keep_series=False)
        s = det.size_summary()
        if s is not None and np.isfinite(s[0]):
            per_log.append(float(s[0]))
    if len(per_log) < 2:
        return {}
    for r in records[:8]:  # the load pressure the healthy logs hold (a few logs suffice for its median)
        start = 0  # every P_STRIDE-th sample by its index in the log: the same however the log is chunked
        for chunk in r.raw():
            n = len(chunk["p1"])
            pick = slice((-start) % P_STRIDE, n, P_STRIDE)
            p1, p2 = np.asarray(chunk["p1"])[pick], np.asarray(chunk["p2"])[pick]
            p_l.append(np.abs(cal.preset.plant.load_pressure(p1, p2)))
            start += n
    v = np.asarray(per_log)
    return {
        "per_log": per_log,
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)),
        "n_logs": len(per_log),
        "p_ref": float(np.median(np.concatenate(p_l))) if p_l else 0.0,
    }


def read_leak(spread: dict[str, Any], ct_hat: float, ct_std: float) -> dict[str, Any]:
    """A leak estimate read against the healthy logs' own spread of it.

    Parameters
    ----------
    spread : dict
        A calibration's ``leak_spread`` (:func:`leak_spread`; two healthy logs or more).
    ct_hat, ct_std : float
        The estimate Ĉ_t and its formal σ [m³/(s·Pa½)].

    Returns
    -------
    dict
        ``above_healthy`` (the estimate less the healthy mean exceeds twice the healthy spread),
        ``excess`` (Ĉ_t − healthy mean, never below 0), its 95 % ``interval`` (± twice the larger of
        the healthy spread and the formal σ), ``l_per_min`` (the excess's flow at ``p_ref``),
        ``p_ref_pa``, ``healthy_std``, ``n_logs`` and ``reading`` (words).
    """
    sp = spread
    mean, std = float(sp["mean"]), float(sp["std"])
    half = 2.0 * max(std, ct_std)
    excess = ct_hat - mean
    above = excess > half
    p_ref = float(sp.get("p_ref", 0.0))
    lpm = max(excess, 0.0) * math.sqrt(max(p_ref, 0.0)) * 6e4
    reading = (
        f"{excess:.3g} m^3/(s Pa^0.5) above the healthy level (95 %: {max(excess - half, 0.0):.3g} to "
        f"{excess + half:.3g}; about {lpm:.3g} L/min at {p_ref / 1e5:.0f} bar)"
        if above
        else f"at or below the healthy level (within twice the spread of {sp['n_logs']} healthy logs, "
        f"{2 * std:.2g} m^3/(s Pa^0.5))"
    )
    return {
        "above_healthy": bool(above),
        "excess": max(excess, 0.0),
        "interval": [max(excess - half, 0.0), excess + half],
        "l_per_min": lpm,
        "p_ref_pa": p_ref,
        "healthy_std": std,
        "n_logs": int(sp["n_logs"]),
        "reading": reading,
    }
