"""A bench-grade plant beside eq. (6): two chamber pressures, air, spool, overlap, real friction, drift.

The paper's model lumps the cylinder into ``P_L`` with a constant bulk modulus, an ideal
valve and smooth friction. A bench differs (docs/model.md, "A bench-grade plant"); this
plant has, each effect switchable in the preset's ``[bench]`` table:

* **Chamber pressures as states** with their own volumes ``V1,2 = V0 ± A·y`` (so ``P1 + P2``
  moves), continuity ``Ṗ1 = β(P1)/V1·(Q1 − A·ẏ − Q_i + Q_Li)``, ``Ṗ2 = β(P2)/V2·(Q2 + A·ẏ + Q_i − Q_Li)``
  with the internal leak ``Q_i = C0·(P1 − P2) + C_t·√|P1 − P2|·sign`` of eq. (3).
* **Entrained air**: ``β(P) = β_max·(1 − e^{−(P + p_atm)/p_air})`` (a saturating empirical fit of
  the usual air-content curves, e.g. Jelali & Kroll, *Hydraulic Servo-systems*, 2003, ch. 3),
  ``β_max`` set so that ``β(P_s/2) = beta_op``; ``p_air = 0`` keeps β constant.
* **Servo-valve spool** as a first-order lag of ``spool_hz`` (80 Hz, a Moog D633-class
  bandwidth), with an **overlap** of ``overlap_v`` of the 10 V command (1 %) where no flow
  passes; per-land orifice flows ``k_v·x·√ΔP`` to supply and tank (``p_tank``).
* **Friction**: viscous ``B(T)·ẏ`` plus Coulomb and Stribeck,
  ``(F_c + (F_s − F_c)·e^{−(ẏ/v_s)²})·tanh(ẏ/v_ε)``; the viscous coefficient follows the oil
  temperature, ``B(T) = B·e^{−temp_coeff·(T − T_ref)}`` (about −2 %/K for mineral oil), with a
  day's temperature offset drawn from the *day seed* (±``temp_day_k``) and a warm-up of
  ``warmup_k`` over ``warmup_s`` within a run.
* **Sensors** (applied by the loop): pressure bias per chamber drawn from the day seed
  (``p_bias_std``), a first-order pressure-sensor lag ``p_lag_s``, jittered log time stamps
  (``stamp_jitter_s``), and ``delay_samples``
  periods between the logged command and the valve (a controller's computation time).

The physical parameters come from the preset's normalized ones (Table 1), so that linearized
at ``y = 0``, ``P1 = P2 = P_s/2`` and the speed ``op_speed`` the plant has the preset's
``g_a, g_b, h_a, h_b, h_c`` (``fdtde preset show`` prints both): ``A = k_t·h_c/h_a``,
``m = A/g_a``, ``V0 = 2·beta_op/h_d``, ``k_v = √2·k_t``, ``C0 = h_b/h_d``,
``B = (g_b + k_f + f_c)·m`` (the paper's ``f_c·tanh(ẏ)`` is linear at these speeds) and the
load ``F_ext·m``; ``Q_Li`` enters as the matched disturbance.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from fdtde._util.errors import UsageError
from fdtde.model.faults import K_EXT, K_FRICTION, K_GAIN, K_SUPPLY, level
from fdtde.model.params import EhaParams

P_ATM = 1e5
T_REF_K = 0.0  # temperatures are offsets from the reference at which B holds

# packed vector of the compiled bench plant
(
    B_A,
    B_M,
    B_V0,
    B_KV,
    B_C0,
    B_B,
    B_FEXT,
    B_QLI,
    B_PS,
    B_PT,
    B_BMAX,
    B_PAIR,
    B_BOP,
    B_WSP,
    B_OVL,
    B_FC,
    B_FS,
    B_VS,
    B_VEPS,
    B_TC,
    B_TDAY,
    B_WARM,
    B_WARMS,
    B_UMAX,
    B_CE,
) = range(25)
N_BENCH = 25  # B_CE: an external leak out of chamber 1 (a fault, 0 when healthy)


@dataclass(frozen=True)
class BenchEffects:
    """The ``[bench]`` table of a preset: which effects a bench plant has, and how strong.

    Parameters
    ----------
    beta_op : float
        Effective bulk modulus at ``P_s/2`` [Pa]; with ``h_d`` it sets the chamber volume.
    p_air : float
        Pressure scale of the air-laden bulk modulus [Pa]; 0: constant ``beta_op``.
    p_tank : float
        Tank (return) pressure [Pa].
    spool_hz : float
        Spool bandwidth [Hz]; 0: an ideal spool.
    overlap_v : float
        Spool overlap in command units [V]; 0: critically centred.
    coulomb_n, stribeck_n : float
        Coulomb and breakaway (static) friction [N].
    stribeck_v : float
        Stribeck velocity [m/s].
    smooth_v : float
        Velocity scale of the friction's ``tanh`` [m/s].
    temp_coeff : float
        Viscous friction's temperature coefficient [1/K].
    temp_day_k : float
        Day-to-day oil temperature spread [K] (uniform ±, from the day seed).
    warmup_k, warmup_s : float
        Temperature rise within a run [K] and its time constant [s].
    p_bias_std : float
        Standard deviation of each pressure sensor's bias [Pa] (from the day seed).
    p_lag_s : float
        Pressure sensor time constant [s].
    delay_samples : float
        Periods between the logged command and the valve (0 or 1).
    op_speed : float
        Speed of the operating point the linearization is stated at [m/s].
    stamp_jitter_s : float
        Scale of the logged time stamps' jitter [s]: samples are taken on time, a logging thread
        stamps each one late by ``|N(0, σ²)|``, at most 40 % of a period.
    """

    beta_op: float = 1.0e9
    p_air: float = 1.0e6
    p_tank: float = 0.0
    spool_hz: float = 80.0
    overlap_v: float = 0.1
    coulomb_n: float = 0.8
    stribeck_n: float = 1.2
    stribeck_v: float = 1e-3
    smooth_v: float = 1e-4
    temp_coeff: float = 0.02
    temp_day_k: float = 10.0
    warmup_k: float = 2.0
    warmup_s: float = 600.0
    p_bias_std: float = 3e4
    p_lag_s: float = 1e-3
    delay_samples: float = 0.0
    op_speed: float = 0.01
    stamp_jitter_s: float = 2e-4

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise UsageError(f"bench parameter {f.name} must be a finite number >= 0, got {v}")
        if self.beta_op <= 0 or self.smooth_v <= 0 or self.stribeck_v <= 0 or self.warmup_s <= 0:
            raise UsageError("bench beta_op, smooth_v, stribeck_v and warmup_s must be positive")
        if self.delay_samples not in (0.0, 1.0):
            raise UsageError("bench delay_samples must be 0 or 1")

    def to_dict(self) -> dict[str, float]:
        """Plain dictionary of every field."""
        return dataclasses.asdict(self)

    def physical(self, plant: EhaParams) -> dict[str, float]:
        """The physical parameters that reproduce ``plant`` when linearized (module docstring).

        Parameters
        ----------
        plant : EhaParams
            The normalized parameters (Table 1).

        Returns
        -------
        dict
            ``A`` [m²], ``m`` [kg], ``V0`` [m³], ``k_v`` [m³/(s·V·√Pa)], ``C0`` [m³/(s·Pa)],
            ``B`` [N·s/m], ``F_ext`` [N], ``beta_max`` [Pa].
        """
        A = plant.k_t * plant.h_c / plant.h_a
        m = A / plant.g_a
        h_d = plant.h_a / plant.k_t
        if self.p_air > 0:
            beta_max = self.beta_op / (1.0 - math.exp(-(0.5 * plant.P_s + P_ATM) / self.p_air))
        else:
            beta_max = self.beta_op
        return {
            "A": A,
            "m": m,
            "V0": 2.0 * self.beta_op / h_d,
            "k_v": math.sqrt(2.0) * plant.k_t,
            "C0": plant.h_b / h_d,
            "B": (plant.g_b + plant.k_f + plant.f_c) * m,
            "F_ext": plant.F_ext * m,
            "beta_max": beta_max,
        }

    def pack(self, plant: EhaParams, *, day_temp_k: float = 0.0) -> np.ndarray:
        """The vector the compiled bench plant reads, for a day ``day_temp_k`` off the reference.

        Parameters
        ----------
        plant : EhaParams
            The normalized parameters.
        day_temp_k : float
            That day's oil temperature offset [K].

        Returns
        -------
        ndarray, shape (N_BENCH,)
        """
        ph = self.physical(plant)
        v = np.zeros(N_BENCH)
        v[B_A], v[B_M], v[B_V0], v[B_KV], v[B_C0] = ph["A"], ph["m"], ph["V0"], ph["k_v"], ph["C0"]
        v[B_B], v[B_FEXT], v[B_QLI] = ph["B"], ph["F_ext"], plant.Q_Li
        v[B_PS], v[B_PT], v[B_BMAX], v[B_PAIR], v[B_BOP] = (
            plant.P_s,
            self.p_tank,
            ph["beta_max"],
            self.p_air,
            self.beta_op,
        )
        v[B_WSP] = 2 * math.pi * self.spool_hz
        v[B_OVL] = self.overlap_v
        v[B_FC], v[B_FS], v[B_VS], v[B_VEPS] = self.coulomb_n, self.stribeck_n, self.stribeck_v, self.smooth_v
        v[B_TC], v[B_TDAY], v[B_WARM], v[B_WARMS] = self.temp_coeff, day_temp_k, self.warmup_k, self.warmup_s
        v[B_UMAX] = plant.u_max
        return v

    def linearized(self, plant: EhaParams) -> dict[str, float]:
        """``g_a, g_b, h_a, h_b, h_c`` of the bench plant linearized at the operating point.

        At ``y = 0``, ``P1 = P2 = P_s/2``, speed ``op_speed``, the reference temperature and a
        command past the overlap: ``g_b`` includes the slope of the Coulomb/Stribeck friction
        there; the hydraulic terms use ``β(P_s/2)`` and the chamber volumes at mid-stroke.

        Parameters
        ----------
        plant : EhaParams
            The normalized parameters the bench was built from.

        Returns
        -------
        dict of str to float
        """
        ph = self.physical(plant)
        v = self.op_speed
        x = v / self.smooth_v
        fric = self.coulomb_n + (self.stribeck_n - self.coulomb_n) * math.exp(-((v / self.stribeck_v) ** 2))
        dfric = fric * (1.0 - math.tanh(x) ** 2) / self.smooth_v + (self.stribeck_n - self.coulomb_n) * math.exp(
            -((v / self.stribeck_v) ** 2)
        ) * (-2 * v / self.stribeck_v**2) * math.tanh(x)
        h_d = 2.0 * self.beta_op / ph["V0"]  # 4β/V_c with V_c = 2·V0
        return {
            "g_a": ph["A"] / ph["m"],
            "g_b": (ph["B"] + dfric) / ph["m"] - plant.k_f - plant.f_c,
            "h_a": h_d * ph["k_v"] / math.sqrt(2.0),
            "h_b": h_d * ph["C0"],
            "h_c": h_d * ph["A"],
        }


@nb.njit(cache=True, inline="always")
def _ssqrt(a: float) -> float:
    return math.sqrt(a) if a >= 0.0 else -math.sqrt(-a)


@nb.njit(cache=True, inline="always")
def bulk_modulus(P: float, b: np.ndarray) -> float:
    """Effective bulk modulus at pressure ``P`` [Pa] (constant when ``p_air = 0``).

    Parameters
    ----------
    P : float
        Chamber pressure [Pa].
    b : ndarray
        Packed bench parameters.

    Returns
    -------
    float
    """
    if b[B_PAIR] <= 0.0:
        return b[B_BOP]
    return b[B_BMAX] * (1.0 - math.exp(-(max(P, 0.0) + P_ATM) / b[B_PAIR]))


@nb.njit(cache=True)
def bench_rhs(x: np.ndarray, dx: np.ndarray, u_valve: float, ct: float, t: float, b: np.ndarray) -> None:
    """Time derivative of the bench state ``x = [y, ẏ, P1, P2, x_v]`` into ``dx``.

    Parameters
    ----------
    x : ndarray, shape (5,)
        Position [m], velocity [m/s], chamber pressures [Pa], spool position [V].
    dx : ndarray, shape (5,)
        Filled with the derivatives.
    u_valve : float
        Command reaching the valve [V].
    ct : float
        Internal leakage fault coefficient C_t.
    t : float
        Time [s] (the warm-up).
    b : ndarray
        Packed bench parameters.
    """
    y, v, p1, p2, xv = x[0], x[1], x[2], x[3], x[4]
    ps, pt, kv, A = b[B_PS], b[B_PT], b[B_KV], b[B_A]
    ovl = b[B_OVL]
    umax = b[B_UMAX]
    if xv > ovl:
        xe = (xv - ovl) * umax / (umax - ovl)
    elif xv < -ovl:
        xe = (xv + ovl) * umax / (umax - ovl)
    else:
        xe = 0.0
    if xe >= 0.0:
        q1 = kv * xe * _ssqrt(ps - p1)
        q2 = -kv * xe * _ssqrt(p2 - pt)
    else:
        q1 = kv * xe * _ssqrt(p1 - pt)
        q2 = -kv * xe * _ssqrt(ps - p2)
    pl = p1 - p2
    qi = b[B_C0] * pl + ct * _ssqrt(pl)
    V1 = b[B_V0] + A * y
    V2 = b[B_V0] - A * y
    temp = b[B_TDAY] + b[B_WARM] * (1.0 - math.exp(-t / b[B_WARMS]))
    visc = b[B_B] * math.exp(-b[B_TC] * temp)
    fric = (b[B_FC] + (b[B_FS] - b[B_FC]) * math.exp(-((v / b[B_VS]) ** 2))) * math.tanh(v / b[B_VEPS])
    dx[0] = v
    dx[1] = (A * pl - visc * v - fric - b[B_FEXT]) / b[B_M]
    qe = b[B_CE] * _ssqrt(p1 - pt) if b[B_CE] != 0.0 else 0.0  # external leak to tank (a fault)
    dx[2] = bulk_modulus(p1, b) / V1 * (q1 - A * v - qi + b[B_QLI] - qe)
    dx[3] = bulk_modulus(p2, b) / V2 * (q2 + A * v + qi - b[B_QLI])
    dx[4] = (u_valve - xv) * b[B_WSP] if b[B_WSP] > 0.0 else 0.0


@nb.njit(cache=True)
def bench_rk4(x: np.ndarray, u_valve: float, ct: float, t: float, h: float, b: np.ndarray, k: np.ndarray) -> None:
    """One classical Runge-Kutta step of ``h`` in place (``k``: scratch, shape (5, 5)).

    Parameters
    ----------
    x : ndarray, shape (5,)
        State, advanced in place.
    u_valve : float
        Command reaching the valve [V], held.
    ct : float
        Leakage fault coefficient, held.
    t : float
        Time at the step's start [s].
    h : float
        Step [s].
    b : ndarray
        Packed bench parameters.
    k : ndarray, shape (5, 5)
        Scratch space.
    """
    if b[B_WSP] <= 0.0:
        x[4] = u_valve  # an ideal spool follows the command
    n = 5
    for i in range(n):
        k[4, i] = x[i]
    bench_rhs(x, k[0], u_valve, ct, t, b)
    for i in range(n):
        x[i] = k[4, i] + 0.5 * h * k[0, i]
    bench_rhs(x, k[1], u_valve, ct, t + 0.5 * h, b)
    for i in range(n):
        x[i] = k[4, i] + 0.5 * h * k[1, i]
    bench_rhs(x, k[2], u_valve, ct, t + 0.5 * h, b)
    for i in range(n):
        x[i] = k[4, i] + h * k[2, i]
    bench_rhs(x, k[3], u_valve, ct, t + h, b)
    for i in range(n):
        x[i] = k[4, i] + h / 6.0 * (k[0, i] + 2 * k[1, i] + 2 * k[2, i] + k[3, i])


def bench_from_dict(table: dict[str, Any], where: str) -> BenchEffects:
    """A :class:`BenchEffects` from a preset's ``[bench]`` table, refusing unknown keys.

    Parameters
    ----------
    table : dict
        The table.
    where : str
        Named in errors.

    Returns
    -------
    BenchEffects
    """
    from fdtde._util.errors import InputError

    known = {f.name for f in dataclasses.fields(BenchEffects)}
    unknown = sorted(set(table) - known - {"kind"})
    if unknown:
        raise InputError(f"unknown [bench] key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})", path=where)
    try:
        return BenchEffects(**{k: float(v) for k, v in table.items() if k != "kind"})
    except (ValueError, UsageError) as exc:
        raise InputError(str(exc), path=where) from None


@nb.njit(cache=True, inline="always")
def apply_bench_faults(b: np.ndarray, b0: np.ndarray, f: np.ndarray, t: float) -> None:
    """Set the faulty bench parameters at ``t`` in ``b`` from the healthy ``b0``.

    Valve gain loss scales the orifice coefficient ``k_v``, a supply drop ``P_s``, a friction
    increase the viscous, Coulomb and breakaway forces; an external leak sets ``B_CE``
    (:mod:`fdtde.model.faults`).

    Parameters
    ----------
    b : ndarray, shape (N_BENCH,)
        The run's packed bench parameters, updated in place.
    b0 : ndarray, shape (N_BENCH,)
        The healthy ones.
    f : ndarray, shape (K, 3)
        :func:`fdtde.model.faults.fault_array`.
    t : float
        Time [s].
    """
    b[B_KV] = b0[B_KV] * (1.0 - level(t, f, K_GAIN))
    b[B_PS] = b0[B_PS] * (1.0 - level(t, f, K_SUPPLY))
    fr = 1.0 + level(t, f, K_FRICTION)
    b[B_B] = b0[B_B] * fr
    b[B_FC] = b0[B_FC] * fr
    b[B_FS] = b0[B_FS] * fr
    b[B_CE] = level(t, f, K_EXT)
