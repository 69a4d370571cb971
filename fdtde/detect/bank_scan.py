"""The bank as a detector: every hypothesis's GLR score over a sliding window, for every sample.

The calibration's detector watches δ̂ alone; a friction increase or a chamber leaking to tank can
move the mechanics or chamber-rate residual by hundreds of healthy spreads while δ̂ stays inside its
band (the controller absorbs it). :func:`scan` therefore scores each fault hypothesis of
:mod:`fdtde.detect.signatures` on the window of ``SCAN_S`` ending at each sample, against the same
healthy segment and whitening as :func:`fdtde.detect.diagnosis.fit_bank`, and
:func:`first_change` returns the first time any *physical* hypothesis scores above the threshold
for ``HOLD_S`` on end. The threshold is learned at calibration (:func:`threshold_from`):
``MARGIN`` times the highest held score over the healthy logs, each scanned from its own healthy
start to its end — so a calibration on long logs covers how far a log drifts from its first seconds.

For a hypothesis with whitened signature columns ``S`` (k ≤ 2) and whitened residual change
``y``, both stacked over the equations, the window's ``GLR = bᵀG⁻¹b`` with ``G = SᵀS`` and
``b = Sᵀy``; ``G`` and ``b`` of every window come from cumulative sums, so a day-long log costs a few
array passes per hypothesis, not a least-squares solve per window.
"""

from __future__ import annotations

import numpy as np

#: sliding window [s]
SCAN_S = 1.0
#: the score must stay above the threshold this long [s]
HOLD_S = 0.25
#: the threshold is this factor on the highest held score over the calibration's healthy logs
MARGIN = 2.0
#: and never below this score (on a plant as clean as eq. 6 the healthy maxima are ~1)
FLOOR = 100.0


def _window_sums(x: np.ndarray, n: int) -> np.ndarray:
    """Sum over the ``n`` samples ending at each sample (fewer at the start), along axis 0."""
    c = np.cumsum(x, axis=0)
    out = c.copy()
    out[n:] -= c[:-n]
    return out


def scan(y: np.ndarray, cols: dict[str, np.ndarray], n_eff_per_sample: float, window: int,
         physical: dict[str, tuple[float, float]], judged: np.ndarray | None = None,
         min_share: float = 0.5) -> np.ndarray:
    """Best physical hypothesis score of the window ending at each sample.

    Parameters
    ----------
    y : ndarray, shape (T, E)
        Whitened residual change per equation.
    cols : dict of str to ndarray, shape (T, E, k)
        Whitened signature columns per hypothesis (the first is the size).
    n_eff_per_sample : float
        Effective samples per time sample (AR(1)-corrected, summed over the equations).
    window : int
        Window length [samples].
    physical : dict of str to (float, float)
        Open interval of physical sizes per hypothesis.
    judged : ndarray, shape (T, E), optional
        1 where an equation's sample may be judged, 0 where it may not (outside the model's range);
        default all.
    min_share : float
        An equation counts in a window only where at least this share of its samples are judged
        (a window mostly outside the range is not judged on the few samples left in it).

    Returns
    -------
    ndarray, shape (T,)
        The best score (``-inf`` where no hypothesis is physical or no equation counts).
    """
    T, E = y.shape
    best = np.full(T, -np.inf)
    n = np.minimum(np.arange(1, T + 1), window) * n_eff_per_sample
    pen = np.log(np.maximum(n, 2.0))
    if judged is None:
        judged = np.ones((T, E))
    y = y * judged
    active = (_window_sums(judged, window) >= min_share * window).astype(float)      # (T, E)
    if not np.any(active):
        return best
    for name, S in cols.items():
        keep = np.any(S != 0.0, axis=(0, 1))
        if not keep[0]:
            continue
        S = S[:, :, keep] * judged[:, :, None]
        k = S.shape[2]
        if k == 1:                         # one column (every fault here): scalars, no solves
            s1 = S[:, :, 0]
            G1 = np.einsum("te,te->t", active, _window_sums(s1 * s1, window))
            b1 = np.einsum("te,te->t", active, _window_sums(s1 * y, window))
            ok_g = G1 > 0
            theta0 = np.where(ok_g, b1 / np.where(ok_g, G1, 1.0), 0.0)
            glr = theta0 * b1
            trace_pos = ok_g
        else:
            G = np.einsum("te,teij->tij", active, _window_sums(np.einsum("tei,tej->teij", S, S), window))
            b = np.einsum("te,tei->ti", active, _window_sums(np.einsum("tei,te->tei", S, y), window))
            G = G + 1e-12 * np.eye(k)[None] * np.maximum(np.trace(G, axis1=1, axis2=2), 1e-300)[:, None, None]
            theta = np.linalg.solve(G, b[:, :, None])[:, :, 0]
            glr = np.einsum("ti,ti->t", b, theta)
            theta0 = theta[:, 0]
            trace_pos = np.trace(G, axis1=1, axis2=2) > 0
        lo, hi = physical[name]
        ok = (theta0 > lo) & (theta0 < hi)
        score = np.where(ok & trace_pos, glr - k * pen, -np.inf)
        best = np.maximum(best, score)
    return best


def held_max(time: np.ndarray, score: np.ndarray, hold_s: float = HOLD_S) -> float:
    """Highest level ``score`` stays above for ``hold_s`` on end.

    Parameters
    ----------
    time, score : ndarray, shape (T,)
    hold_s : float

    Returns
    -------
    float
    """
    tau = float(np.median(np.diff(time))) if time.size > 1 else 1.0
    need = max(1, int(round(hold_s / tau)))
    if score.size < need:
        return float(np.max(score, initial=-np.inf))
    return float(np.lib.stride_tricks.sliding_window_view(score, need).min(axis=1).max())


def threshold_from(healthy_max: list[float], margin: float = MARGIN) -> dict:
    """The bank's threshold from the held maxima of healthy logs: ``margin`` times the highest, at least :data:`FLOOR`.

    Parameters
    ----------
    healthy_max : list of float
        :func:`fdtde.detect.diagnosis.bank_healthy_max` of each healthy log.
    margin : float

    Returns
    -------
    dict
        ``threshold, healthy_max, runs, margin`` (stored in the calibration as ``bank``); empty when
        there is no log to learn from.
    """
    vals = [float(v) for v in healthy_max if v is not None and np.isfinite(v)]
    if not vals:
        return {}
    top = max(vals)
    return {"threshold": max(margin * top, FLOOR), "healthy_max": top, "runs": len(vals), "margin": margin}


def first_change(time: np.ndarray, score: np.ndarray, start: int, *, threshold: float,
                 hold_s: float = HOLD_S) -> float | None:
    """First time at or after sample ``start`` where ``score`` stays above ``threshold`` for ``hold_s``.

    Parameters
    ----------
    time, score : ndarray, shape (T,)
    start : int
        First sample a window may end at (a full window after the healthy segment).
    threshold, hold_s : float

    Returns
    -------
    float or None
        The time the hold began, or None.
    """
    tau = float(np.median(np.diff(time))) if time.size > 1 else 1.0
    need = max(1, int(round(hold_s / tau)))
    above = score[start:] > threshold
    if above.size < need:
        return None
    run = np.convolve(above.astype(np.int32), np.ones(need, np.int32), mode="valid")
    hit = np.flatnonzero(run == need)
    return float(time[start + hit[0]]) if hit.size else None


__all__ = ["SCAN_S", "HOLD_S", "MARGIN", "scan", "held_max", "threshold_from", "first_change"]
