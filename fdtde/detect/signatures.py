"""Three residual equations of a log, and the signature each fault leaves in them.

With the logged ``y, P1, P2, u`` and the model (a preset), offline and at zero phase
(Savitzky–Golay derivatives over ``SG_S``), three residuals are computed per sample:

* **mechanics** ``r_m = ÿ − g_a·P_L + b·ẏ`` with ``b = g_b + k_f + f_c`` [m/s²];
* **hydraulics** ``r_h = Ṗ_L + h_b·P_L + h_c·ẏ − h_a·√(P_s − P_L·sign u_e)·u_e`` [Pa/s], ``u_e`` the
  command through the model's valve overlap;
* **chamber sum** ``r_s = P1 + P2`` [Pa]: its level is the supply pressure's business (eq. 6 fixes
  it at ``P_s``; two chamber pressures let it move).

A fault of size θ changes them by ``θ·s(x)``, its *signature* (first order in θ; the columns of
:func:`signatures`, one row per equation):

=========================  =========================  ===========================  ==============
fault (size)               mechanics                  hydraulics                   chamber sum
=========================  =========================  ===========================  ==============
internal-leakage (C_t)     —                          −h_d·√|P_L|·sign P_L         —
external-leakage (C_e)     —                          −(h_d/2)·√P1                 free level ↓
valve-gain-loss (f)        —                          −h_a·√(P_s − P_L·sgn u)·u    —
supply-pressure-drop (f)   —                          −h_a·u·P_s/(2√(P_s − P_L·sgn u))  −P_s
friction-increase (k − 1)  −b·ẏ                       —                            —
pressure-sensor-bias (b)   −g_a                       +h_b                         +1
position-sensor-drift (r)  +b                         +h_c                         —
=========================  =========================  ===========================  ==============

(An external leak's effect on the level depends on the valve's flows, so it gets a free level
parameter of its own.) The bank (:mod:`fdtde.detect.diagnosis`) fits each column to the change of
the residuals after an alarm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdtde.model.params import EhaParams

#: window of the zero-phase derivatives [s]
SG_S = 0.1
EQUATIONS = ("mechanics", "hydraulics", "chamber_sum")


@dataclass(frozen=True)
class Residuals:
    """Per-sample residual equations of a log and the signals the signatures need.

    Attributes
    ----------
    time : ndarray, shape (T,)
    r : ndarray, shape (T, 3)
        ``r_m, r_h, r_s`` (:data:`EQUATIONS`).
    v, a, p_l, p1, u_e, sq : ndarray, shape (T,)
        Velocity, acceleration, load pressure, chamber-1 pressure, effective command and
        ``√(P_s − P_L·sign u_e)``.
    """

    time: np.ndarray
    r: np.ndarray
    v: np.ndarray
    a: np.ndarray
    p_l: np.ndarray
    p1: np.ndarray
    u_e: np.ndarray
    sq: np.ndarray


def residual_equations(time: np.ndarray, y: np.ndarray, p1: np.ndarray, p2: np.ndarray, u: np.ndarray,
                       plant: EhaParams, *, command_delay: int = 0) -> Residuals:
    """The three residuals of the module docstring.

    Parameters
    ----------
    time, y, p1, p2, u : ndarray, shape (T,)
        A log's samples (SI).
    plant : EhaParams
        The model.
    command_delay : int
        Periods between the logged command and the valve.

    Returns
    -------
    Residuals
    """
    from scipy.signal import savgol_filter
    tau = float(np.median(np.diff(time)))
    win = max(7, int(round(SG_S / tau)) | 1)
    v = savgol_filter(y, win, 3, deriv=1, delta=tau)
    a = savgol_filter(y, win, 3, deriv=2, delta=tau)
    pl = p1 - p2
    plf = savgol_filter(pl, win, 2)
    dpl = savgol_filter(pl, win, 2, deriv=1, delta=tau)
    d = int(command_delay)
    ud = np.concatenate([np.zeros(d), u[:u.size - d]]) if d else np.asarray(u, float)
    o = plant.overlap_v
    ue = np.sign(ud) * np.maximum(np.abs(ud) - o, 0.0) if o > 0 else ud
    # the valve acts on the command held over each period: centre it like the derivatives
    ue = 0.5 * (ue + np.concatenate([ue[:1], ue[:-1]]))
    sq = np.sqrt(np.maximum(plant.P_s - plf * np.sign(ue), 0.01 * plant.P_s))
    b = plant.g_b + plant.k_f + plant.f_c
    r_m = a - plant.g_a * plf + b * v
    r_h = dpl + plant.h_b * plf + plant.h_c * v - plant.h_a * sq * ue
    r_s = savgol_filter(p1 + p2, win, 1)
    return Residuals(time=np.asarray(time, float), r=np.column_stack([r_m, r_h, r_s]), v=v, a=a, p_l=plf,
                     p1=savgol_filter(p1, win, 1), u_e=ue, sq=sq)


def signatures(res: Residuals, plant: EhaParams) -> dict[str, np.ndarray]:
    """Each fault's signature, shape ``(T, 3, k)``: ``k`` columns (size, and free nuisance parameters).

    The first column of each is the fault's size in its unit (:data:`fdtde.model.faults.UNITS`;
    ``friction-increase``: ``k − 1``); the external leak's second column is its free level.

    Parameters
    ----------
    res : Residuals
        :func:`residual_equations` of the log.
    plant : EhaParams
        The model.

    Returns
    -------
    dict of str to ndarray
    """
    T = res.time.size
    z = np.zeros(T)
    one = np.ones(T)
    b = plant.g_b + plant.k_f + plant.f_c
    h_d = plant.h_d

    def col(m, h, s):
        return np.stack([m, h, s], axis=1)
    return {
        "internal-leakage": col(z, -h_d * np.sqrt(np.abs(res.p_l)) * np.sign(res.p_l), z)[:, :, None],
        "external-leakage": np.stack([col(z, -0.5 * h_d * np.sqrt(np.maximum(res.p1, 0.0)), z),
                                      col(z, z, -one)], axis=2),
        "valve-gain-loss": col(z, -plant.h_a * res.sq * res.u_e, z)[:, :, None],
        "supply-pressure-drop": col(z, -plant.h_a * res.u_e * plant.P_s / (2.0 * res.sq),
                                    -plant.P_s * one)[:, :, None],
        "friction-increase": col(-b * res.v, z, z)[:, :, None],
        "pressure-sensor-bias": col(-plant.g_a * one, plant.h_b * one, one)[:, :, None],
        "position-sensor-drift": col(b * one, plant.h_c * one, z)[:, :, None],
    }
