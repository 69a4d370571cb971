"""Sensor model: sampled, quantized position and noisy chamber pressures.

The plant state holds the load pressure ``P_L`` only. The chamber pressures are
obtained as ``P1 = (P_s + P_L)/2`` and ``P2 = (P_s − P_L)/2``: for a double-rod
(symmetric) cylinder fed by a matched, critically centred servo valve with zero
return pressure, the two chamber flows are equal and opposite and
``P1 + P2 = P_s`` holds (Merritt, Hydraulic Control Systems, sec. 5.2). Each
chamber pressure then gets independent white noise; the logged ``P_L = P1 − P2``
therefore carries noise of ``√2`` times the per-chamber level. The position is
rounded to the transducer resolution (0.005 mm, Table 3).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from fdtde.model.params import I_AR, I_PC, I_PS, I_PUMP


@nb.njit(cache=True, inline="always")
def quantize(y: float, quantum: float) -> float:
    """Round ``y`` to a multiple of ``quantum`` (no rounding when ``quantum == 0``).

    Parameters
    ----------
    y : float
        Position [m].
    quantum : float
        Resolution [m].

    Returns
    -------
    float
    """
    if quantum <= 0.0:
        return y
    return np.rint(y / quantum) * quantum  # np.round(x) (half to even) without its ndigits code


@nb.njit(cache=True, inline="always")
def chamber_pressures(pl: np.ndarray, supply: float):
    """Noise-free ``(P1, P2) = ((P_s + P_L)/2, (P_s − P_L)/2)`` (floats or arrays).

    Used by the simulated sensors and by ingest of logs that record ``P_L`` only.

    Parameters
    ----------
    pl : float or ndarray
        Load pressure [Pa].
    supply : float
        Supply pressure P_s [Pa].

    Returns
    -------
    tuple
        ``(P1, P2)`` [Pa].
    """
    return 0.5 * (supply + pl), 0.5 * (supply - pl)


@nb.njit(cache=True, inline="always")
def chambers(pl: float, p: np.ndarray):
    """Noise-free chamber pressures ``(P_A, P_B)`` of the load pressure ``pl`` for the packed model ``p``.

    A valve-controlled plant: :func:`chamber_pressures`. A pump-controlled one (closed circuit with
    a charge pressure ``charge_p`` kept on the low-pressure side by check valves): for
    ``P_L ≥ (1 − area_ratio)·charge_p`` ``P_B = charge_p`` and ``P_A = P_L + area_ratio·charge_p``,
    else ``P_A = charge_p`` and ``P_B = (charge_p − P_L)/area_ratio``; either way
    ``P_A − area_ratio·P_B = P_L``, neither below ``charge_p``, continuous where both equal it.

    Parameters
    ----------
    pl : float
        Load pressure [Pa].
    p : ndarray
        Packed model parameters.

    Returns
    -------
    tuple of float
        ``(P_A, P_B)`` [Pa].
    """
    if p[I_PUMP] > 0.0:
        pc = p[I_PC]
        r = p[I_AR]
        if pl >= (1.0 - r) * pc:
            return pl + r * pc, pc
        return pc, (pc - pl) / r
    return 0.5 * (p[I_PS] + pl), 0.5 * (p[I_PS] - pl)


def pressure_noise(seed: int, n_samples: int, std: float) -> np.ndarray:
    """Seeded white noise for both chambers, shape (n_samples, 2) [Pa].

    Parameters
    ----------
    seed : int
        The run's noise seed.
    n_samples : int
        Samples.
    std : float
        Standard deviation per chamber [Pa].

    Returns
    -------
    ndarray
    """
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_samples, 2)) * std
