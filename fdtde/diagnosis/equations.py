"""Four residual equations of a log, and the signature each fault leaves in them.

With the logged ``y, P1, P2, u`` and the model (a preset), offline and at zero phase
(Savitzky–Golay derivatives over ``SG_S``), four residuals are computed per sample:

* **mechanics** ``r_m = ÿ − g_a·P_L + b·ẏ`` with ``b = g_b + k_f + f_c`` [m/s²];
* **hydraulics** ``r_h = Ṗ_L + h_b·P_L + h_c·ẏ − h_a·√(P_s − P_L·sign u_e)·u_e`` [Pa/s], ``u_e`` the
  command through the model's valve overlap;
* **chamber rate** ``r_r = Ṗ1 + Ṗ2 − (q̇1 + q̇2)`` [Pa/s], ``q̇1, q̇2`` the valve's per-land pressure
  rates with the measured chamber pressures (:func:`lands`; half of eq. 6's valve term each when
  ``P1 + P2 = P_s``). The piston flow and an internal leak cancel in it; a leak to tank, the supply
  and the lands' own flows do not. (Eq. 6's logs have no such equation: their P1, P2 are
  ``(P_s ± P_L)/2``.) It is a small difference of two large land flows, so its model error is taken
  as :data:`LAND_ERROR` of their magnitudes, per sample;
* **chamber level** ``r_l = P1 + P2 − P_s`` [Pa]: a symmetric valve's lands hold the chamber sum at
  the supply (tank at 0) whatever the motion — measured on the bench, 7 kPa of spread in motion, and
  a valve gain loss, an internal leak, friction or a position drift move it by < 4 kPa. A
  pressure-sensor bias moves it by exactly the bias, a supply drop by ``−P_s·f``, a leak to tank pulls
  it down by megapascals (nonlinearly in its size: a free level of its own in its signature). The
  rate equation above cannot see a constant bias; this one sees 0.3 MPa at 40 healthy spreads. The
  bank *detects* with it (:mod:`fdtde.diagnosis.bank_scan`) but leaves it out of the isolation fit
  (:func:`fdtde.diagnosis.bank.fit_bank`: its weight would drown what tells a supply drop from a leak
  to tank). Left out (all zero) where the level has no such anchor: eq. (6)'s logs and a pump
  circuit, whose low side sits at its charge pressure.

A fault of size θ changes them by ``θ·s(x)``, its *signature* (first order in θ; the columns of
:func:`signatures`, one row per equation):

=========================  =========  ================================  ====================  =============
fault (size)               mechanics  hydraulics                        chamber rate          chamber level
=========================  =========  ================================  ====================  =============
internal-leakage (C_t)     —          −h_d·√|P_L|·sign P_L              —                     —
external-leakage (C_e)     —          −(h_d/2)·√P1                      −(h_d/2)·√P1          free
valve-gain-loss (f)        —          −h_a·√(P_s − P_L·sgn u)·u         −(q̇1 + q̇2)            —
supply-pressure-drop (f)   —          −h_a·u·P_s/(2√(P_s − P_L·sgn u))  −P_s·∂(q̇1 + q̇2)/∂P_s  −P_s
friction-increase (k − 1)  −b·ẏ       —                                 —                     —
pressure-sensor-bias (b)   −g_a       +h_b                              −∂q̇1/∂P1              +1
position-sensor-drift (r)  +b         +h_c                              —                     —
=========================  =========  ================================  ====================  =============

("free": the external leak's level is a second, nuisance column of its signature, fitted beside its
size.) Where the level settles also sizes a supply drop (:mod:`fdtde.diagnosis.bank`). The bank fits
each column to the change of the residuals after an alarm.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dataclasses import dataclass

import numba as nb
import numpy as np

from fdtde.model.params import EhaParams
from fdtde.model.plant import effective_commands, input_factor

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.io.run import Run

#: window of the zero-phase derivatives [s]
SG_S = 0.1
#: the chamber-sum rate is a small difference of two large land flows: its model error is taken as
#: this share of their magnitudes (per sample), added to the healthy spread
LAND_ERROR = 0.01
#: the same for the mechanics and hydraulics: a share of the magnitude of their model terms
TERM_ERROR = 0.02
#: the chamber level's model error, a share of the supply pressure: the lands hold P1 + P2 at P_s only
#: to first order (compressibility in transients; a supply drop's or a leak's level not quite linear).
#: Measured on the bench (6 runs a fault): at 0.3 % a 0.5 MPa P1 bias is named in 12 of 12 (0.3 MPa:
#: 4 of 6), with a supply drop and external leak still named; at 1 % half the 0.5 MPa biases go unseen;
#: at 0 the level's 7 kPa healthy spread outweighs every other equation and a supply drop is unknown
LEVEL_ERROR = 0.003
EQUATIONS = ("mechanics", "hydraulics", "chamber_rate", "chamber_level")


@dataclass(frozen=True)
class EquationResiduals:
    """Per-sample residual equations of a log and the signals the signatures need.

    Attributes
    ----------
    time : ndarray, shape (T,)
    r : ndarray, shape (T, 4)
        ``r_m, r_h, r_r, r_l`` (:data:`EQUATIONS`).
    v, a, p_l, p1, u_e, sq, p2 : ndarray, shape (T,)
        Velocity, acceleration, load pressure, chamber-1 pressure, effective command,
        ``√(P_s − P_L·sign u_e)`` and chamber-2 pressure.
    model_error : ndarray, shape (T, 4)
        Per-sample model-error scale of each equation (added to the healthy spread when whitening).
    """

    time: np.ndarray
    r: np.ndarray
    v: np.ndarray
    a: np.ndarray
    p_l: np.ndarray
    p1: np.ndarray
    u_e: np.ndarray
    sq: np.ndarray
    p2: np.ndarray
    model_error: np.ndarray


def residual_equations(
    time: np.ndarray,
    y: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    u: np.ndarray,
    plant: EhaParams,
    *,
    command_delay: int = 0,
    chambers: bool = True,
) -> EquationResiduals:
    """The four residuals of the module docstring.

    Parameters
    ----------
    time, y, p1, p2, u : ndarray, shape (T,)
        A log's samples (SI).
    plant : EhaParams
        The model.
    command_delay : int
        Periods between the logged command and the valve.
    chambers : bool
        The chamber pressures are measured states. False for a log of eq. (6), whose ``P1, P2``
        are ``(P_s ± P_L)/2``: its chamber-rate and chamber-level residuals are then left out (all zero).

    Returns
    -------
    EquationResiduals
    """
    from fdtde._util.savgol import savgol_filter

    tau = float(np.median(np.diff(time)))
    win = max(7, int(round(SG_S / tau)) | 1)
    v = savgol_filter(y, win, 3, deriv=1, delta=tau)
    a = savgol_filter(y, win, 3, deriv=2, delta=tau)
    pl = plant.load_pressure(p1, p2)
    plf = savgol_filter(pl, win, 2)
    dpl = savgol_filter(pl, win, 2, deriv=1, delta=tau)
    d = int(command_delay)
    ud = np.concatenate([np.zeros(d), u[: u.size - d]]) if d else np.asarray(u, float)
    ue = effective_commands(ud, plant)
    # the valve acts on the command held over each period: centre it like the derivatives
    ue = 0.5 * (ue + np.concatenate([ue[:1], ue[:-1]]))
    sq = input_factor(plf, ue, plant)
    b = plant.g_b + plant.k_f + plant.f_c
    r_m = a - plant.g_a * plf + b * v
    r_h = dpl + plant.h_b * plf + plant.h_c * v - plant.h_a * sq * ue
    p1f, p2f = savgol_filter(p1, win, 1), savgol_filter(p2, win, 1)
    land = lands(p1f, p2f, ue, plant)
    r_r = savgol_filter(p1 + p2, win, 2, deriv=1, delta=tau) - (land[0] + land[1])
    r_l = p1f + p2f - plant.P_s
    if not chambers:
        r_r = np.zeros_like(r_r)
        r_l = np.zeros_like(r_l)
    err = np.column_stack(
        [
            TERM_ERROR * (np.abs(plant.g_a * plf) + np.abs(b * v)),
            TERM_ERROR * (np.abs(plant.h_b * plf) + np.abs(plant.h_c * v) + np.abs(plant.h_a * sq * ue)),
            LAND_ERROR * (np.abs(land[0]) + np.abs(land[1])) * chambers,
            np.full_like(r_l, LEVEL_ERROR * plant.P_s * chambers),
        ]
    )
    return EquationResiduals(
        time=np.asarray(time, float),
        r=np.column_stack([r_m, r_h, r_r, r_l]),
        v=v,
        a=a,
        p_l=plf,
        p1=p1f,
        u_e=ue,
        sq=sq,
        p2=p2f,
        model_error=err,
    )


def lands(p1: np.ndarray, p2: np.ndarray, ue: np.ndarray, plant: EhaParams, p_s: float | None = None):
    """Per-chamber valve pressure rates ``(Ṗ1, Ṗ2)`` of a symmetric critical-centre valve [Pa/s].

    Half of eq. (6)'s ``h_a·√(P_s − P_L·sign u)·u`` per chamber when ``P1 + P2 = P_s``; with the
    measured pressures otherwise (tank at 0).

    Parameters
    ----------
    p1, p2 : ndarray, shape (T,)
        Chamber pressures [Pa].
    ue : ndarray, shape (T,)
        The command through the valve's overlap [V].
    plant : EhaParams
        The model (``h_a``, ``P_s``).
    p_s : float, optional
        Supply pressure [Pa]; default the model's.

    Returns
    -------
    q1, q2 : ndarray, shape (T,)
        The lands' pressure rates [Pa/s].
    """
    ps = plant.P_s if p_s is None else p_s
    k = plant.h_a / np.sqrt(2.0)
    p1, p2, ue = (np.ascontiguousarray(a, dtype=float) for a in (p1, p2, ue))
    q1, q2 = np.empty(ue.shape), np.empty(ue.shape)
    _lands(p1.ravel(), p2.ravel(), ue.ravel(), float(ps), float(k), q1.ravel(), q2.ravel())
    return q1, q2


@nb.njit(cache=True)
def _lands(p1, p2, ue, ps, k, q1, q2):  # pragma: no cover - compiled
    """:func:`lands` sample by sample, with NumPy's operations in its order (``np.maximum`` keeps NaN and −0)."""
    mk = -k
    for i in range(ue.shape[0]):
        u = ue[i]
        a = ps - p1[i] if u >= 0.0 else p1[i]
        b = p2[i] if u >= 0.0 else ps - p2[i]
        a = a if (a >= 0.0 or a != a) else 0.0
        b = b if (b >= 0.0 or b != b) else 0.0
        q1[i] = k * u * np.sqrt(a)
        q2[i] = mk * u * np.sqrt(b)


def equation_residuals(run: Run, plant: EhaParams, *, command_delay: int = 0) -> EquationResiduals:
    """:func:`residual_equations` of a log (its chamber equations left out for a log of eq. 6 or a pump).

    Parameters
    ----------
    run : Run
        The log.
    plant : EhaParams
        The model.
    command_delay : int
        Periods between the logged command and the valve.

    Returns
    -------
    EquationResiduals
    """
    return residual_equations(
        run.time,
        run["y"],
        run["p1"],
        run["p2"],
        run["u"],
        plant,
        command_delay=command_delay,
        # a pump circuit's low-pressure side is held by its charge circuit, not by a valve's lands:
        # the chamber-sum equations are left out, as for a log of eq. (6)
        chambers=run.metadata.get("plant_kind") != "eq6" and not plant.pump,
    )
