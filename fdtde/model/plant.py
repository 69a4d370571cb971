"""The EHA plant, eq. (6)-(8): pure functions, compiled kernels with numpy wrappers.

State ``x = [y, ẏ, P_L]`` (m, m/s, Pa). The Coulomb term uses ``tanh(x2)``
(Remark 2). Every square root is taken of a non-negative number or as a signed
root, so no state produces NaN: the valve term is
``h_a·u·ssqrt(P_s − sign(u)·P_L)`` with ``ssqrt(a) = sign(a)·√|a|`` (flow reverses
when the load pressure exceeds the supply, as through a real orifice). A pump-controlled
plant (``kind = "pump"``, the packed flag ``I_PUMP``) has no orifice: its flow is ``h_a·u`` with
``u`` the motor speed (:func:`flow_factor`), and its load may depend on position
(``load_k``, ``load_y``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from fdtde.model.params import (
    I_FC,
    I_FEXT,
    I_FV,
    I_GA,
    I_GB,
    I_HA,
    I_HB,
    I_HC,
    I_HD,
    I_KF,
    I_LK,
    I_LY,
    I_OVL,
    I_PS,
    I_PUMP,
    I_QLI,
    EhaParams,
)


@nb.njit(cache=True, inline="always")
def ssqrt(a: float) -> float:
    """Signed square root ``sign(a)·√|a|``."""
    return math.sqrt(a) if a >= 0.0 else -math.sqrt(-a)


@nb.njit(cache=True, inline="always")
def sgn(a: float) -> float:
    """Signum with ``sgn(0) = 0``."""
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)


@nb.njit(cache=True, inline="always")
def position_load(x1: float, p: np.ndarray) -> float:
    """The position-dependent load per unit mass ``load_k·max(x1 − load_y, 0)`` [m/s²] (0 in eq. 8).

    Parameters
    ----------
    x1 : float
        Position [m].
    p : ndarray
        Packed plant parameters.

    Returns
    -------
    float
    """
    e = x1 - p[I_LY]
    return p[I_LK] * e if e > 0.0 else 0.0


@nb.njit(cache=True, inline="always")
def mismatched_disturbance(x1: float, x2: float, p: np.ndarray) -> float:
    """``d1 = −k_f·x2 − f_c·tanh(x2/friction_v) − F_ext − load_k·max(x1 − load_y, 0)``, eq. (8) with Remark 2.

    Parameters
    ----------
    x1 : float
        Position [m] (only the position-dependent load reads it).
    x2 : float
        Velocity [m/s].
    p : ndarray
        Packed plant parameters.

    Returns
    -------
    float
        [m/s²]
    """
    return -p[I_KF] * x2 - p[I_FC] * math.tanh(x2 / p[I_FV]) - p[I_FEXT] - position_load(x1, p)


@nb.njit(cache=True, inline="always")
def flow_factor(x3: float, ue: float, p: np.ndarray) -> float:
    """What multiplies ``h_a·u`` in the pressure equation: ``ssqrt(P_s − sign(u)·P_L)`` or 1 (pump).

    Parameters
    ----------
    x3 : float
        Load pressure [Pa].
    ue : float
        Effective command (after the dead band).
    p : ndarray
        Packed plant parameters.

    Returns
    -------
    float
        [Pa^½] for a valve; 1 for a pump (its flow does not depend on the load pressure).
    """
    if p[I_PUMP] > 0.0:
        return 1.0
    return ssqrt(p[I_PS] - sgn(ue) * x3)


@nb.njit(cache=True, inline="always")
def hydraulic_disturbance(x3: float, ct: float, p: np.ndarray) -> float:
    """``Δ = d2 + f_a = h_d·Q_Li − h_d·C_t·√|P_L|·sign(P_L)``, eq. (7).

    Parameters
    ----------
    x3 : float
        Load pressure [Pa].
    ct : float
        Leakage coefficient C_t [m³/(s·Pa½)].
    p : ndarray
        Packed plant parameters.

    Returns
    -------
    float
        [Pa/s]
    """
    return p[I_HD] * (p[I_QLI] - ct * ssqrt(x3))


@nb.njit(cache=True, inline="always")
def effective_command(u: float, p: np.ndarray) -> float:
    """The command the valve passes flow for: ``sign(u)·max(|u| − overlap_v, 0)``.

    Parameters
    ----------
    u : float
        Command [V].
    p : ndarray
        Packed model parameters (``overlap_v`` 0: ``u`` itself).

    Returns
    -------
    float
        [V]
    """
    o = p[I_OVL]
    if o <= 0.0:
        return u
    if u > o:
        return u - o
    if u < -o:
        return u + o
    return 0.0


# inlined at Numba's IR level into :func:`rk4_step`'s one call site (four call sites made the closed
# loop's first compile 47 s instead of 19 s); called, not inlined, it cost a call with its status check
# per stage, 40 a sample
@nb.njit(cache=True, inline="always")
def rhs(x1: float, x2: float, x3: float, u: float, ct: float, p: np.ndarray):
    """Right-hand side of eq. (6) for one actuator.

    Parameters
    ----------
    x1, x2, x3 : float
        Position [m], velocity [m/s], load pressure [Pa].
    u : float
        Command [V].
    ct : float
        Leakage coefficient C_t.
    p : ndarray
        Packed plant parameters.

    Returns
    -------
    tuple of float
        ``(ẋ1, ẋ2, ẋ3)``.
    """
    d1 = mismatched_disturbance(x1, x2, p)
    dx2 = p[I_GA] * x3 - p[I_GB] * x2 + d1
    ue = effective_command(u, p)
    valve = p[I_HA] * ue * flow_factor(x3, ue, p)
    dx3 = -p[I_HB] * x3 - p[I_HC] * x2 + valve + hydraulic_disturbance(x3, ct, p)
    return x2, dx2, dx3


@nb.njit(cache=True, inline="always")
def lumped_disturbance(x1: float, x2: float, x3: float, ct: float, p: np.ndarray) -> float:
    """True lumped disturbance ``δ = ḋ1 − g_b·d1 + g_a·Δ`` of Appendix A.

    ``ḋ1 = −(k_f + f_c·(1 − tanh²x2))·ẋ2 − load_k·ẋ1·[x1 > load_y]`` with the true acceleration ``ẋ2``.

    Parameters
    ----------
    x1 : float
        Position [m].
    x2 : float
        Velocity [m/s].
    x3 : float
        Load pressure [Pa].
    ct : float
        Leakage coefficient C_t.
    p : ndarray
        Packed plant parameters.

    Returns
    -------
    float
        δ [m/s³]
    """
    d1 = mismatched_disturbance(x1, x2, p)
    dx2 = p[I_GA] * x3 - p[I_GB] * x2 + d1
    th = math.tanh(x2 / p[I_FV])
    dd1 = -(p[I_KF] + p[I_FC] * (1.0 - th * th) / p[I_FV]) * dx2
    if x1 > p[I_LY]:
        dd1 -= p[I_LK] * x2
    return dd1 - p[I_GB] * d1 + p[I_GA] * hydraulic_disturbance(x3, ct, p)


# A compiled function of its own, with NumPy's error model (a zero divisor gives inf or NaN, as in C, instead
# of raising ZeroDivisionError; every divisor here is a validated parameter): with nothing to raise, Numba
# needs no reference counts on ``p`` and LLVM inlines the step into the loops. Inlined at Numba's IR level
# instead, each step took and dropped a reference to ``p`` (two atomic operations, ten steps a sample).
@nb.njit(cache=True, error_model="numpy")
def rk4_step(x1: float, x2: float, x3: float, u: float, ct: float, h: float, p: np.ndarray, w: float = 0.0):
    """One classical Runge-Kutta step of length ``h`` with ``u``, ``C_t`` and ``w`` held.

    Parameters
    ----------
    x1, x2, x3 : float
        State.
    u : float
        Command [V].
    ct : float
        Leakage coefficient C_t.
    h : float
        Step [s].
    p : ndarray
        Packed plant parameters.
    w : float
        Extra load-pressure rate [Pa/s] (the digital twin injects a reconstructed lumped
        disturbance through it); 0 for the model of eq. (6) alone.

    Returns
    -------
    tuple of float
        The state after the step.
    """
    # the four stages in one loop, so that `rhs` is inlined once; the same operations in the same order
    # as the four stages written out (a1 + 2·b1 + 2·c1 + e1 summed left to right), bit for bit
    k1 = k2 = k3 = 0.0
    s1 = s2 = s3 = 0.0
    for stage in range(4):
        z1, z2, z3 = x1, x2, x3
        if stage > 0:
            f = h if stage == 3 else 0.5 * h
            z1, z2, z3 = x1 + f * k1, x2 + f * k2, x3 + f * k3
        k1, k2, k3 = rhs(z1, z2, z3, u, ct, p)
        if stage == 0:
            s1, s2, s3 = k1, k2, k3
        elif stage == 3:
            s1, s2, s3 = s1 + k1, s2 + k2, s3 + k3
        else:
            s1, s2, s3 = s1 + 2 * k1, s2 + 2 * k2, s3 + 2 * k3
    s = h / 6.0
    return x1 + s * s1, x2 + s * s2, x3 + s * s3 + h * w


@nb.njit(cache=True)
def _derivatives_batch(x: np.ndarray, u: np.ndarray, ct: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = rhs(x[i, 0], x[i, 1], x[i, 2], u[i], ct[i], p)
    return out


@nb.njit(cache=True)
def _delta_batch(x: np.ndarray, ct: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = lumped_disturbance(x[i, 0], x[i, 1], x[i, 2], ct[i], p)
    return out


def effective_commands(u: np.ndarray, params: EhaParams) -> np.ndarray:
    """:func:`effective_command` of an array of commands: ``sign(u)·max(|u| − overlap_v, 0)``.

    Parameters
    ----------
    u : ndarray
        Commands.
    params : EhaParams
        The model (``overlap_v`` 0: ``u`` itself).

    Returns
    -------
    ndarray
    """
    o = params.overlap_v
    return np.sign(u) * np.maximum(np.abs(u) - o, 0.0) if o > 0 else u


def input_factor(p_l: np.ndarray, ue: np.ndarray, params: EhaParams, floor: float = 0.01) -> np.ndarray:
    """``√(P_s − P_L·sign u)`` (argument floored at ``floor·P_s``) for a valve, ones for a pump, per sample.

    The array form of the factor that multiplies ``h_a·u`` (:func:`flow_factor`, and the
    floored one of :func:`fdtde.estimation.fbl.valve_gain`), for the regressions of
    identification and diagnosis.

    Parameters
    ----------
    p_l : ndarray
        Load pressure [Pa].
    ue : ndarray
        Effective command (its sign is what matters).
    params : EhaParams
        The model.
    floor : float
        Fraction of ``P_s`` the root's argument is floored at.

    Returns
    -------
    ndarray
    """
    p_l = np.asarray(p_l, dtype=float)
    if params.pump:
        return np.ones(np.broadcast(p_l, np.asarray(ue)).shape)
    return np.sqrt(np.maximum(params.P_s - p_l * np.sign(ue), floor * params.P_s))


def derivatives(x: np.ndarray, u: np.ndarray, ct: np.ndarray | float, params: EhaParams) -> np.ndarray:
    """State derivative of eq. (6) for a batch of actuators.

    Parameters
    ----------
    x : ndarray, shape (n, 3)
        States ``[y, ẏ, P_L]`` in m, m/s, Pa.
    u : ndarray, shape (n,)
        Valve commands [V] (not saturated here; the controller saturates).
    ct : ndarray, shape (n,), or float
        Leakage fault coefficient ``C_t`` of eq. (3)-(4).
    params : EhaParams
        Plant parameters.

    Returns
    -------
    ndarray, shape (n, 3)
        ``ẋ``; no hidden state, inputs are not modified.
    """
    x = np.ascontiguousarray(np.atleast_2d(x), dtype=float)
    n = x.shape[0]
    u = np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy()
    ct = np.broadcast_to(np.asarray(ct, dtype=float), (n,)).copy()
    return _derivatives_batch(x, u, ct, params.pack())


def true_lumped_disturbance(x: np.ndarray, ct: np.ndarray | float, params: EhaParams) -> np.ndarray:
    """True ``δ`` of Appendix A for a batch of states.

    Parameters
    ----------
    x : ndarray, shape (n, 3)
        States ``[x1, x2, x3]``.
    ct : ndarray or float
        Leakage coefficient C_t per state.
    params : EhaParams
        The plant.

    Returns
    -------
    ndarray, shape (n,)
    """
    x = np.ascontiguousarray(np.atleast_2d(x), dtype=float)
    ct = np.broadcast_to(np.asarray(ct, dtype=float), (x.shape[0],)).copy()
    return _delta_batch(x, ct, params.pack())


@nb.njit(cache=True)
def _free_run(x0: np.ndarray, u: np.ndarray, p: np.ndarray, tau: float, substeps: int) -> np.ndarray:
    n, T = u.shape
    out = np.empty((n, T, 3))
    h = tau / substeps
    for i in range(n):
        x1, x2, x3 = x0[i, 0], x0[i, 1], x0[i, 2]
        for k in range(T):
            out[i, k, 0], out[i, k, 1], out[i, k, 2] = x1, x2, x3
            for _ in range(substeps):
                x1, x2, x3 = rk4_step(x1, x2, x3, u[i, k], 0.0, h, p)
    return out


def free_run(x0: np.ndarray, u: np.ndarray, params: EhaParams, tau: float, substeps: int = 10) -> np.ndarray:
    """Open-loop simulation of eq. (6) from given states under given commands, no fault.

    Parameters
    ----------
    x0 : ndarray, shape (n, 3)
        Initial states ``[y, ẏ, P_L]``.
    u : ndarray, shape (n, T)
        Command held over each period [V] (through the model's ``overlap_v``).
    params : EhaParams
        The model.
    tau : float
        Period [s].
    substeps : int
        RK4 steps per period.

    Returns
    -------
    ndarray, shape (n, T, 3)
        The state at each sample (the first is ``x0``).
    """
    return _free_run(
        np.ascontiguousarray(np.atleast_2d(x0), dtype=float),
        np.ascontiguousarray(np.atleast_2d(u), dtype=float),
        params.pack(),
        float(tau),
        int(substeps),
    )
