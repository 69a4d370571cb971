"""Feedback-linearization quantities of eq. (14)-(17) and Appendix A.

With ``ξ = y`` and states ``x = [y, ẏ, P_L]``:

* ``L_φ³ξ = −g_b·(g_a·x3 − g_b·x2) − g_a·(h_b·x3 + h_c·x2)`` (the drift of ``ψ3``);
* ``L_φ L_φ²ξ = g_a·h_a·√(P_s − x3·sign(u))`` (the input gain; ``g_a·h_a``, a constant, for a
  pump-controlled plant whose input is the motor speed);
* ``v = L_φ³ξ + L_φ L_φ²ξ·u`` (eq. 16), with ``u`` through the valve's dead band when
  the model states one (``overlap_v``, not in the paper);
* the model acceleration ``ψ3 = g_a·x3 − g_b·x2`` (``L_φ²ξ``), used when ``ψ3`` is
  taken from the pressure sensors instead of the differentiator.

The square-root argument of the input gain is floored at ``GAIN_FLOOR·P_s`` so
that neither the inversion (34) nor the TDE ever divides by zero or takes the
root of a negative number when ``|P_L|`` approaches the supply.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from fdtde.model.params import I_GA, I_GB, I_HA, I_HB, I_HC, I_OVL, I_PS, I_PUMP
from fdtde.model.plant import effective_command

GAIN_FLOOR = 0.01


@nb.njit(cache=True, inline="always")
def drift(x2: float, x3: float, p: np.ndarray) -> float:
    """``L_φ³ξ`` at velocity ``x2`` and load pressure ``x3``.

    Parameters
    ----------
    x2 : float
        Velocity [m/s].
    x3 : float
        Load pressure [Pa].
    p : ndarray
        Packed model parameters.

    Returns
    -------
    float
    """
    ga = p[I_GA]
    gb = p[I_GB]
    return -gb * (ga * x3 - gb * x2) - ga * (p[I_HB] * x3 + p[I_HC] * x2)


@nb.njit(cache=True, inline="always")
def valve_gain(x3: float, u_sign: float, p: np.ndarray) -> float:
    """``h_a·√(P_s − x3·sign(u))`` of the pressure equation, argument floored at ``GAIN_FLOOR·P_s``; ``h_a`` for a pump.

    Parameters
    ----------
    x3 : float
        Load pressure [Pa].
    u_sign : float
        Sign of the command.
    p : ndarray
        Packed model parameters.

    Returns
    -------
    float
    """
    if p[I_PUMP] > 0.0:  # a pump's flow h_a·u does not depend on the load pressure
        return p[I_HA]
    a = p[I_PS] - x3 * u_sign
    floor = GAIN_FLOOR * p[I_PS]
    return p[I_HA] * math.sqrt(a if a > floor else floor)


@nb.njit(cache=True, inline="always")
def input_gain(x3: float, u_sign: float, p: np.ndarray) -> float:
    """``L_φ L_φ²ξ = g_a·h_a·√(P_s − x3·sign(u))`` (see :func:`valve_gain`).

    Parameters
    ----------
    x3 : float
        Load pressure [Pa].
    u_sign : float
        Sign of the command.
    p : ndarray
        Packed model parameters.

    Returns
    -------
    float
    """
    return p[I_GA] * valve_gain(x3, u_sign, p)


@nb.njit(cache=True, inline="always")
def virtual_input(x2: float, x3: float, u: float, p: np.ndarray) -> float:
    """``v = L_φ³ξ + L_φ L_φ²ξ·u`` of eq. (16).

    Parameters
    ----------
    x2 : float
        Velocity [m/s].
    x3 : float
        Load pressure [Pa].
    u : float
        Command [V].
    p : ndarray
        Packed model parameters.

    Returns
    -------
    float
        [m/s³]
    """
    ue = effective_command(u, p)
    us = 1.0 if ue > 0.0 else (-1.0 if ue < 0.0 else 0.0)
    return drift(x2, x3, p) + input_gain(x3, us, p) * ue


@nb.njit(cache=True, inline="always")
def invert(v_star: float, x2: float, x3: float, p: np.ndarray) -> float:
    """Control law (34): the ``u`` with ``virtual_input(x2, x3, u) = v_star`` (unsaturated).

    The gain is positive, so ``sign(u) = sign(v_star − L_φ³ξ)`` and the inverse is explicit;
    a valve dead band (``overlap_v``) is added back outside it (dead-band inverse).

    Parameters
    ----------
    v_star : float
        Desired virtual input v* [m/s³].
    x2 : float
        Velocity [m/s].
    x3 : float
        Load pressure [Pa].
    p : ndarray
        Packed model parameters.

    Returns
    -------
    float
        The command u [V].
    """
    num = v_star - drift(x2, x3, p)
    us = 1.0 if num > 0.0 else (-1.0 if num < 0.0 else 0.0)
    u = num / input_gain(x3, us, p)
    o = p[I_OVL]
    if o > 0.0:
        u += us * o
    return u


@nb.njit(cache=True, inline="always")
def model_acceleration(x2: float, x3: float, p: np.ndarray) -> float:
    """``L_φ²ξ = g_a·x3 − g_b·x2``.

    Parameters
    ----------
    x2 : float
        Velocity [m/s].
    x3 : float
        Load pressure [Pa].
    p : ndarray
        Packed model parameters.

    Returns
    -------
    float
        [m/s²]
    """
    return p[I_GA] * x3 - p[I_GB] * x2
