"""The resampler's hot loops compiled, each giving NumPy's floats bit for bit (tests/test_resample_kernel.py).

:class:`~fdtde.io.foreign.resample.Aligner` puts a mapped log's signals onto ``t_k = t0 + k·τ``.
For a day at 1 kHz (86 M samples, five signals) its NumPy form — ``np.interp``, ``np.searchsorted``
and the checks of each stretch of samples, one array pass per check — was about a fifth of
`fdtde detect --map`'s CPU time. Here each is one pass:

* :func:`interp_grid` is ``np.interp(t0 + k * tau, xp, fp)`` over consecutive ``k``: the grid is
  increasing, so the interval is found by walking forward, not by bisection; every value is
  NumPy's expression (``slope * (x - xp[j]) + fp[j]``, its NaN fallbacks, the exact hit);
* :func:`hold_grid` is the zero-order hold ``v[clip(searchsorted(t, grid + tol, 'right') - 1)]``;
* :func:`steady_stretch` says whether a stretch of samples is the common case (finite, strictly
  increasing, no gap) and, if so, its largest step deviation; anything else goes through the
  NumPy checks, which word the error or the repair.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def interp_grid(t0: float, tau: float, k0: int, k1: int, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(t0 + k * tau, xp, fp)`` for ``k = k0 … k1 - 1`` (``xp`` strictly increasing, ≥ 2 points).

    Parameters
    ----------
    t0, tau : float
        The grid's start and period.
    k0, k1 : int
        The grid indices, ``k0`` included, ``k1`` not.
    xp, fp : ndarray
        Sample times (strictly increasing) and values.

    Returns
    -------
    ndarray, shape (k1 - k0,)
    """
    n = xp.shape[0]
    out = np.empty(k1 - k0)
    j = 0
    for i in range(k1 - k0):
        x = t0 + np.float64(k0 + i) * tau
        if x > xp[n - 1]:
            out[i] = fp[n - 1]
            continue
        if x < xp[0]:
            out[i] = fp[0]
            continue
        while j + 1 < n and xp[j + 1] <= x:
            j += 1
        if j == n - 1 or xp[j] == x:
            out[i] = fp[j]
            continue
        slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
        r = slope * (x - xp[j]) + fp[j]
        if np.isnan(r):  # NumPy tries from the interval's other end, then a flat interval's value
            r = slope * (x - xp[j + 1]) + fp[j + 1]
            if np.isnan(r) and fp[j] == fp[j + 1]:
                r = fp[j]
        out[i] = r
    return out


@nb.njit(cache=True, nogil=True)
def hold_grid(t0: float, tau: float, k0: int, k1: int, tol: float, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The zero-order hold of ``v`` at ``t0 + k * tau``: the last sample at or before ``grid + tol`` (the first before).

    ``v[clip(searchsorted(t, (t0 + k * tau) + tol, side="right") - 1, 0, len - 1)]``.

    Parameters
    ----------
    t0, tau : float
        The grid's start and period.
    k0, k1 : int
        The grid indices, ``k0`` included, ``k1`` not.
    tol : float
        How far after an instant a sample still counts as at it [s].
    t, v : ndarray
        Sample times (increasing, at least one) and values.

    Returns
    -------
    ndarray, shape (k1 - k0,)
    """
    n = t.shape[0]
    out = np.empty(k1 - k0)
    p = 0  # samples at or before the key so far
    for i in range(k1 - k0):
        key = (t0 + np.float64(k0 + i) * tau) + tol
        while p < n and t[p] <= key:
            p += 1
        out[i] = v[min(max(p - 1, 0), n - 1)]
    return out


@nb.njit(cache=True, nogil=True)
def steady_stretch(t: np.ndarray, v: np.ndarray, last_t: float, kept: int, med: float, gap: float) -> tuple:
    """Whether a stretch is the common case, and its largest ``|step - med|``.

    The common case: every time and value finite, every time after the one before (and after
    ``last_t``), no step longer than ``gap``. The steps are the resampler's: from ``last_t`` to the
    first time when samples were kept before (``kept > 0``), else between this stretch's own.

    Parameters
    ----------
    t, v : ndarray
        The stretch's times (relative to the log's base) and values.
    last_t : float
        The last kept time (``-inf`` before any).
    kept : int
        Samples kept so far.
    med : float
        The median step the deviation is measured from.
    gap : float
        A step longer than this is a gap.

    Returns
    -------
    steady : bool
    jitter : float
        ``max(|step - med|)`` over the steps (``-1.0`` when there are none); meaningful only when steady.
    """
    n = t.shape[0]
    prev = last_t
    jitter = -1.0
    for i in range(n):
        ti = t[i]
        if not (np.isfinite(ti) and np.isfinite(v[i])):
            return False, 0.0
        if not ti > prev:  # backward or repeated (or NaN, refused above)
            return False, 0.0
        if i > 0 or kept > 0:
            d = ti - prev
            if d > gap:
                return False, 0.0
            dev = abs(d - med)
            if dev > jitter:
                jitter = dev
        prev = ti
    return True, jitter
