"""Sensor faults added to a recorded or simulated log: dead, stuck and biased readings.

Added to a recording, a fault on a sensor the controller does not read is *exact*: the loop, and so
every other signal, would have been the same (the pump rig's loop reads position and motor speed
only). On a sensor the loop reads, the result is an approximation (the loop would have reacted).

=========  ====================================================  =======================
fault      the reading from ``onset_s``                          size
=========  ====================================================  =======================
dead       0 (a transducer that lost power reads zero)           none
stuck      frozen at its value at the onset                      none
bias       ``+ b·(1 − e^{−α(t − onset)})`` (abrupt with α None)  ``b`` in the signal's unit
=========  ====================================================  =======================
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from fdtde._util.errors import UsageError

SENSOR_FAULTS = ("dead", "stuck", "bias")


def bias_profile(t: np.ndarray, size: float, onset_s: float, alpha: float | None) -> np.ndarray:
    """``b(t)``: 0 before the onset, then ``size·(1 − e^{−α(t − onset)})`` (abrupt with α None).

    Parameters
    ----------
    t : ndarray
        Time [s].
    size : float
        Final bias.
    onset_s : float
        Onset [s].
    alpha : float or None
        Evolution rate [1/s].

    Returns
    -------
    ndarray
    """
    after = t >= onset_s
    if alpha is None:
        return np.where(after, size, 0.0)
    return size * (1.0 - np.exp(-alpha * np.maximum(t - onset_s, 0.0))) * after


def faulty_reading(
    t: np.ndarray, x: np.ndarray, fault: str, *, onset_s: float, size: float = 0.0, alpha: float | None = 8.0
) -> np.ndarray:
    """One signal with a sensor fault from ``onset_s`` (the module docstring).

    Parameters
    ----------
    t, x : ndarray, shape (T,)
        Time [s] and the healthy reading.
    fault : {"dead", "stuck", "bias"}
    onset_s : float
        Onset [s], on the same clock as ``t``.
    size : float
        The bias (``bias`` only).
    alpha : float or None
        The bias's evolution rate (default 8 /s, the paper's; None: abrupt).

    Returns
    -------
    ndarray
        A new array.
    """
    x = np.asarray(x, float)
    after = t >= onset_s
    if fault == "dead":
        return np.where(after, 0.0, x)
    if fault == "stuck":
        k = int(np.argmax(after)) if after.any() else x.size
        held = x[k - 1] if k > 0 else x[0]
        return np.where(after, held, x)
    if fault == "bias":
        return x + bias_profile(t, size, onset_s, alpha)
    raise UsageError(f"unknown sensor fault {fault!r} (known: {', '.join(SENSOR_FAULTS)})")


def with_sensor_fault(
    run: Any, signal: str, fault: str, *, onset_s: float, size: float = 0.0, alpha: float | None = 8.0
) -> Any:
    """A copy of ``run`` whose ``signal`` has the sensor fault, its metadata saying so.

    Parameters
    ----------
    run : Run
        A healthy log (:class:`fdtde.io.run.Run`; the model layer does not import it).
    signal : str
        Internal name (``p1``, ``p2``, ``y``, ``aux_speed``...).
    fault : {"dead", "stuck", "bias"}
    onset_s : float
        Onset [s since the log's first sample].
    size : float
        The bias (``bias`` only), in the signal's SI unit.
    alpha : float or None
        The bias's evolution rate.

    Returns
    -------
    Run
    """
    if signal not in run.signals:
        raise UsageError(f"the log has no signal {signal!r}")
    t = np.asarray(run.time, float)
    t0 = float(t[0]) + float(onset_s)
    signals = dict(run.signals)
    signals[signal] = faulty_reading(t, run.signals[signal], fault, onset_s=t0, size=size, alpha=alpha)
    meta = dict(run.metadata)
    meta["healthy"] = False
    meta["sensor_fault"] = {"signal": signal, "fault": fault, "onset_s": t0, "size": float(size), "alpha": alpha}
    return replace(run, signals=signals, metadata=meta)
