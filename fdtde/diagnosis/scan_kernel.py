"""The bank's window GLR of one hypothesis in one compiled pass (:func:`fdtde.diagnosis.bank_scan.scan`).

:func:`score_into` does, sample by sample, what the scan once did in whole-array NumPy passes —
whiten and mask the signature (``s·W·J``), form the products ``s1·s1, s1·y, s1·s2, s2·s2, s2·y``,
their cumulative sums, the window sums (the cumulative sum minus itself ``window`` samples
earlier), the sum over the counted equations, the closed-form GLR and the penalised score — with
the same floating-point operations in the same order, so its scores are bit for bit those of the
NumPy formulation (tests/test_scan_kernel.py keeps it as the reference). Its only state is a ring
of ``window`` cumulative sums: a stretch of a million samples needs no temporaries of its length,
where the NumPy passes held ~10 arrays of ``(T, 4)`` float64 and took ~1 µs a sample for the seven
hypotheses against 0.14-0.25 µs here (memory-bound: each hypothesis reads the stretch's ``y``, weights and masks).

The one order that is NumPy's own is the sum over the four equations: ``np.einsum("te,te->t", a, w)``
adds ``(a0·w0 + a2·w2) + (a1·w1 + a3·w3)`` (two SIMD lanes); the kernel adds in that order.
"""

from __future__ import annotations

import numba as nb
import numpy as np

#: the equations the kernel sums over (fdtde.diagnosis.equations.EQUATIONS)
E = 4


@nb.njit(cache=True)
def _column(cols: tuple, e: int, t: int) -> float:  # pragma: no cover - compiled
    """Sample ``t`` of equation ``e``'s column (a tuple indexed by a literal branch: no dynamic tuple index)."""
    if e == 0:
        return cols[0][t]
    if e == 1:
        return cols[1][t]
    if e == 2:
        return cols[2][t]
    return cols[3][t]


@nb.njit(cache=True)
def _push(cum: np.ndarray, old: np.ndarray, ws: np.ndarray, i: int, x: float, full: bool) -> None:  # pragma: no cover
    """Add ``x`` to running sum ``i``; its window sum is that minus the sum ``window`` samples ago (kept in ``old``)."""
    c = cum[i] + x
    cum[i] = c
    ws[i] = c - old[i] if full else c
    old[i] = c


@nb.njit(cache=True)
def _over_equations(active: np.ndarray, t: int, ws: np.ndarray, q: int) -> float:  # pragma: no cover - compiled
    """Product ``q``'s window sum over the counted equations, in ``np.einsum``'s order ``(0 + 2) + (1 + 3)``."""
    o = q * E
    return (active[t, 0] * ws[o] + active[t, 2] * ws[o + 2]) + (active[t, 1] * ws[o + 1] + active[t, 3] * ws[o + 3])


@nb.njit(cache=True)
def any_weighted(cols: tuple, weight: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``np.any(s·W)`` over the four equations' columns (NaN counts, as in NumPy).

    Parameters
    ----------
    cols : tuple of four ndarray, shape (T,)
        A signature column per equation, unwhitened.
    weight : ndarray, shape (T, 4)
        The whitening weight.

    Returns
    -------
    bool
    """
    for t in range(weight.shape[0]):
        for e in range(E):
            if cols[e][t] * weight[t, e] != 0.0:
                return True
    return False


@nb.njit(cache=True)
def score_into(
    best: np.ndarray,
    y: np.ndarray,
    judged: np.ndarray,
    active: np.ndarray,
    weight: np.ndarray,
    first: tuple,
    second: tuple,
    two: bool,
    window: int,
    pen: np.ndarray,
    lo: float,
    hi: float,
) -> None:  # pragma: no cover - compiled
    """Raise ``best`` to one hypothesis's penalised window GLR where it scores higher (NaN wins, as ``np.maximum``).

    Parameters
    ----------
    best : ndarray, shape (T,)
        The best score so far, updated in place.
    y, judged, active, weight : ndarray, shape (T, 4)
        Whitened residual change; 1/0 where a sample may be judged; 1/0 where an equation counts
        in the window ending there; the signature's whitening weight.
    first, second : tuple of four ndarray, shape (T,)
        The hypothesis's size column and nuisance column per equation, unwhitened (``second`` is
        ignored unless ``two``).
    two : bool
        Fit the nuisance column too (closed-form 2 × 2 solve where it is determined).
    window : int
        Window length [samples].
    pen : ndarray, shape (T,)
        The BIC penalty per parameter at each sample.
    lo, hi : float
        Open interval of physical sizes.
    """
    T = y.shape[0]
    nq = 5 if two else 2
    cum = np.zeros(nq * E)  # the running sums, product-major: cum[q * E + e]
    ring = np.empty((window, nq * E))  # the running sums of the last ``window`` samples
    ws = np.empty(nq * E)  # the window sums at this sample
    for t in range(T):
        old = ring[t % window]
        full = t >= window
        for e in range(E):
            j = judged[t, e]
            w = weight[t, e]
            ye = y[t, e] * j
            s1 = _column(first, e, t) * w * j
            _push(cum, old, ws, e, s1 * s1, full)
            _push(cum, old, ws, E + e, s1 * ye, full)
            if two:
                s2 = _column(second, e, t) * w * j
                _push(cum, old, ws, 2 * E + e, s1 * s2, full)
                _push(cum, old, ws, 3 * E + e, s2 * s2, full)
                _push(cum, old, ws, 4 * E + e, s2 * ye, full)
        G, b = _over_equations(active, t, ws, 0), _over_equations(active, t, ws, 1)
        seen = G > 0
        theta0 = b / G if seen else 0.0
        glr = theta0 * b
        k = 1.0
        if two:
            G12, G22 = _over_equations(active, t, ws, 2), _over_equations(active, t, ws, 3)
            b2 = _over_equations(active, t, ws, 4)
            gg = G * G22
            det = gg - G12 * G12
            floor = 1e-300 if gg <= 1e-300 else gg  # np.maximum(gg, 1e-300), NaN kept
            if seen and G22 > 0 and det > 1e-12 * floor:
                t0 = (G22 * b - G12 * b2) / det
                t1 = (G * b2 - G12 * b) / det
                theta0, glr, k = t0, t0 * b + t1 * b2, 2.0
        if seen and theta0 > lo and theta0 < hi:
            score = glr - k * pen[t]
            if score != score or score > best[t]:
                best[t] = score


__all__ = ["any_weighted", "score_into"]
