"""Savitzky–Golay smoothing and derivatives in NumPy alone (``scipy.signal.savgol_filter``'s ``interp`` mode).

``scipy.signal`` takes about 0.5-0.8 s to import, more than the whole diagnosis bank's filtering
of a log; this is the same filter without it: the least-squares polynomial's coefficients for
the centre of each window, a convolution over the interior, and at each end a polynomial fitted
to the first (last) window and evaluated at the samples it covers. It agrees with SciPy's to
rounding (tests/test_savgol.py: within 1e-9 of the signal's scale).
"""

from __future__ import annotations

import math

import numpy as np


def savgol_coeffs(window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Convolution coefficients of the filter (odd ``window``).

    Parameters
    ----------
    window : int
        Odd window length [samples].
    order : int
        Polynomial order (< ``window``).
    deriv : int
        Derivative order.
    delta : float
        Sample spacing (derivatives are per unit of it).

    Returns
    -------
    ndarray, shape (window,)
    """
    half = window // 2
    x = np.arange(half, -half - 1, -1, dtype=float)  # reversed: coefficients for a convolution
    A = x ** np.arange(order + 1).reshape(-1, 1)
    y = np.zeros(order + 1)
    y[deriv] = math.factorial(deriv) / delta**deriv
    return np.linalg.lstsq(A, y, rcond=None)[0]


def savgol_filter(x: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Savitzky–Golay filter of a 1-D signal, the ends fitted by a polynomial (SciPy's ``mode="interp"``).

    Parameters
    ----------
    x : ndarray, shape (T,)
        The signal (``T >= window``).
    window : int
        Odd window length [samples].
    order : int
        Polynomial order.
    deriv : int
        Derivative order.
    delta : float
        Sample spacing.

    Returns
    -------
    ndarray, shape (T,)
    """
    x = np.asarray(x, dtype=float)
    if window % 2 == 0 or window > x.size or order >= window:
        raise ValueError(f"savgol_filter needs an odd window <= {x.size} above the order, got {window}")
    y = np.convolve(x, savgol_coeffs(window, order, deriv, delta), mode="same")
    half = window // 2
    for lo, at in ((0, slice(0, half)), (x.size - window, slice(x.size - half, x.size))):
        p = np.polyfit(np.arange(window, dtype=float), x[lo : lo + window], order)
        for _ in range(deriv):
            p = np.polyder(p)
        y[at] = np.polyval(p, np.arange(at.start - lo, at.stop - lo, dtype=float)) / delta**deriv
    return y
