"""The bank's window GLR of one hypothesis in one compiled pass (:func:`fdtde.diagnosis.bank_scan.scan`).

:func:`score_into` does, sample by sample, what the scan once did in whole-array NumPy passes —
whiten and mask the signature (``s·W·J``), form the products ``s1·s1, s1·y, s1·s2, s2·s2, s2·y``,
their cumulative sums, the window sums (the cumulative sum minus itself ``window`` samples
earlier), the sum over the counted equations, the closed-form GLR and the penalised score — with
the same floating-point operations in the same order, so its scores are bit for bit those of the
NumPy formulation (tests/test_scan_kernel.py keeps it as the reference). Its only state is a ring
of ``window`` cumulative sums: a stretch of a million samples needs no temporaries of its length,
where the NumPy passes held ~10 arrays of ``(T, 4)`` float64 and took ~1 µs a sample for the seven
hypotheses against ~0.05 µs here.

The one order that is NumPy's own is the sum over the four equations: ``np.einsum("te,te->t", a, w)``
adds ``(a0·w0 + a2·w2) + (a1·w1 + a3·w3)`` (two SIMD lanes); :func:`equation_sum` does the same.
"""

from __future__ import annotations

import numba as nb
import numpy as np

#: the equations the kernel sums over (fdtde.diagnosis.equations.EQUATIONS)
E = 4


@nb.njit(cache=True, inline="always")
def equation_sum(a: np.ndarray, w: np.ndarray, t: int, q: int) -> float:  # pragma: no cover - compiled
    """``einsum("te,te->t")``'s sum of ``a[t, e]·w[q, e]`` over the four equations, in its order."""
    return (a[t, 0] * w[q, 0] + a[t, 2] * w[q, 2]) + (a[t, 1] * w[q, 1] + a[t, 3] * w[q, 3])


@nb.njit(cache=True)
def any_weighted(cols: tuple, weight: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``np.any(s·W)`` over the four equations' columns (NaN counts, as in NumPy)."""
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
    cum = np.zeros((nq, E))
    ring = np.empty((window, nq, E))
    x = np.empty((nq, E))
    ws = np.empty((nq, E))
    s = np.empty(nq)
    for t in range(T):
        slot = t % window
        for e in range(E):
            j = judged[t, e]
            ye = y[t, e] * j
            s1 = first[e][t] * weight[t, e] * j
            x[0, e] = s1 * s1
            x[1, e] = s1 * ye
            if two:
                s2 = second[e][t] * weight[t, e] * j
                x[2, e] = s1 * s2
                x[3, e] = s2 * s2
                x[4, e] = s2 * ye
            for q in range(nq):
                c = cum[q, e] + x[q, e]
                cum[q, e] = c
                ws[q, e] = c - ring[slot, q, e] if t >= window else c
                ring[slot, q, e] = c
        for q in range(nq):
            s[q] = equation_sum(active, ws, t, q)
        G, b = s[0], s[1]
        seen = G > 0
        theta0 = b / G if seen else 0.0
        glr = theta0 * b
        k = 1.0
        if two:
            G12, G22, b2 = s[2], s[3], s[4]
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


__all__ = ["any_weighted", "equation_sum", "score_into"]
