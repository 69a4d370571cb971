"""Performance indices of eq. (39): the RMS of a tracking error and of a command."""

from __future__ import annotations

import numpy as np


def rms(x: np.ndarray, axis: int = -1) -> np.ndarray | float:
    """Root mean square along ``axis`` (eq. 39).

    Parameters
    ----------
    x : array_like
        Values; batch dimension first.
    axis : int
        Axis of time.

    Returns
    -------
    float or ndarray
    """
    r = np.sqrt(np.mean(np.square(np.asarray(x, dtype=float)), axis=axis))
    return float(r) if np.ndim(r) == 0 else r


def tracking_indices(error: np.ndarray, u: np.ndarray) -> tuple:
    """Index 1 (RMS tracking error [mm]) and index 2 (RMS command [V]) of eq. (39).

    Parameters
    ----------
    error : array_like, shape (..., T)
        Tracking error ``y − y_d`` [m].
    u : array_like, shape (..., T)
        Valve command [V].

    Returns
    -------
    tuple
        ``(index1_mm, index2_v)``, floats or arrays over the batch.
    """
    e = rms(error)
    return e * 1e3, rms(u)
