"""The signature each fault leaves in the four residual equations (:mod:`fdtde.diagnosis.equations`).

A fault of size θ changes the equation residuals by ``θ·s(x)``; :func:`signatures` gives the
columns ``s`` (the table in :mod:`fdtde.diagnosis.equations`).
"""

from __future__ import annotations

import numpy as np

from fdtde.diagnosis.equations import EquationResiduals, lands
from fdtde.model.params import EhaParams


def signatures(res: EquationResiduals, plant: EhaParams, *, damping: float | None = None) -> dict[str, np.ndarray]:
    """Each fault's signature, shape ``(T, 4, k)``: ``k`` columns (size, and free nuisance parameters).

    The first column of each is the fault's size in its unit (:data:`fdtde.model.faults.UNITS`;
    ``friction-increase``: ``k − 1``); ``k = 1`` for every fault but ``external-leakage``, whose second
    column is a free chamber level (a leak to tank pulls ``P1 + P2`` down nonlinearly in its size).

    Parameters
    ----------
    res : EquationResiduals
        :func:`residual_equations` of the log.
    plant : EhaParams
        The model.
    damping : float, optional
        The log's own damping ``b`` [1/s] where a healthy segment measured it (oil temperature moves
        it by tens of percent); friction and a position drift act through it. Default the model's.

    Returns
    -------
    dict of str to ndarray
    """
    T = res.time.size
    z = np.zeros(T)
    one = np.ones(T)
    b = plant.g_b + plant.k_f + plant.f_c if damping is None else float(damping)
    h_d = plant.h_d

    def col(m, h, r, lev=z):
        return np.stack([m, h, r, lev], axis=1)

    level = one if np.any(res.r[:, 3]) else z  # the chamber level exists on this log

    q1, q2 = lands(res.p1, res.p2, res.u_e, plant)
    # the sum rate's change per unit fault, by a small step of the model (supply, P1 offset)
    eps_s = 1e-3
    s1, s2 = lands(res.p1, res.p2, res.u_e, plant, p_s=plant.P_s * (1.0 - eps_s))
    d_supply = ((s1 + s2) - (q1 + q2)) / eps_s
    eps_p = 1e3
    b1, _ = lands(res.p1 + eps_p, res.p2, res.u_e, plant)
    d_bias = -(b1 - q1) / eps_p
    leak1 = -0.5 * h_d * np.sqrt(np.maximum(res.p1, 0.0))
    if not np.any(res.r[:, 2]):  # no chamber-rate equation (eq. 6's log, a pump)
        d_supply, d_bias, q1, q2 = z, z, z, z
        leak_r = z
    else:
        leak_r = leak1
    ext = col(z, leak1, leak_r)
    return {
        "internal-leakage": col(z, -h_d * np.sqrt(np.abs(res.p_l)) * np.sign(res.p_l), z)[:, :, None],
        "external-leakage": np.stack([ext, col(z, z, z, plant.P_s * level)], axis=2),  # level in units of P_s
        "valve-gain-loss": col(z, -plant.h_a * res.sq * res.u_e, -(q1 + q2))[:, :, None],
        "supply-pressure-drop": col(z, -plant.h_a * res.u_e * plant.P_s / (2.0 * res.sq), d_supply, -plant.P_s * level)[
            :, :, None
        ],
        "friction-increase": col(-b * res.v, z, z)[:, :, None],
        "pressure-sensor-bias": col(-plant.g_a * one, plant.h_b * one, d_bias, level)[:, :, None],
        "position-sensor-drift": col(b * one, plant.h_c * one, z)[:, :, None],
    }
