"""The signature each fault leaves in the four residual equations (:mod:`fdtde.diagnosis.equations`).

A fault of size θ changes the equation residuals by ``θ·s(x)``; :func:`signatures` gives the
columns ``s`` (the table in :mod:`fdtde.diagnosis.equations`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

from fdtde.diagnosis.equations import EquationResiduals, lands
from fdtde.model.faults import ALL as NAMES  # every fault, in signatures()' order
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
    return dict(Signatures(res, plant, damping=damping).items())


class Signatures(Mapping):
    """:func:`signatures` made when asked for, one fault at a time (the same values).

    A calibration's bank scans stretches of a million samples: seven signatures at once are
    ~300 MB there, one at a time ~40 MB (the terms several faults share are made once).

    Parameters
    ----------
    res, plant, damping
        As :func:`signatures`.
    """

    def __init__(self, res: EquationResiduals, plant: EhaParams, *, damping: float | None = None) -> None:
        self.res, self.plant = res, plant
        self.b = plant.g_b + plant.k_f + plant.f_c if damping is None else float(damping)
        self._shared: dict[str, np.ndarray] | None = None

    def __iter__(self) -> Iterator[str]:
        return iter(NAMES)

    def __len__(self) -> int:
        return len(NAMES)

    def _terms(self) -> dict[str, np.ndarray]:
        if self._shared is not None:
            return self._shared
        res, plant = self.res, self.plant
        T = res.time.size
        z = np.zeros(T)
        h_d = plant.h_d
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
        self._shared = {
            "z": z,
            "one": np.ones(T),
            "level": np.ones(T) if np.any(res.r[:, 3]) else z,  # the chamber level exists on this log
            "q12": q1 + q2,
            "d_supply": d_supply,
            "d_bias": d_bias,
            "leak1": leak1,
            "leak_r": leak_r,
        }
        return self._shared

    def __getitem__(self, name: str) -> np.ndarray:
        return np.stack([np.stack(c, axis=1) for c in self.columns(name)], axis=2)

    def columns(self, name: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Fault ``name``'s signature unstacked: per column (size, then nuisance), its four equations' arrays.

        ``self[name][:, e, j]`` is ``self.columns(name)[j][e]`` (the same arrays, without the copy
        into one ``(T, 4, k)`` array; the zero column is one shared array).
        """
        res, plant, b = self.res, self.plant, self.b
        t = self._terms()
        z, one, level = t["z"], t["one"], t["level"]

        def col(m, h, r, lev=z):
            return (m, h, r, lev)

        if name == "internal-leakage":
            return [col(z, -plant.h_d * np.sqrt(np.abs(res.p_l)) * np.sign(res.p_l), z)]
        if name == "external-leakage":  # level in units of P_s
            return [col(z, t["leak1"], t["leak_r"]), col(z, z, z, plant.P_s * level)]
        if name == "valve-gain-loss":
            return [col(z, -plant.h_a * res.sq * res.u_e, -t["q12"])]
        if name == "supply-pressure-drop":
            h = -plant.h_a * res.u_e * plant.P_s / (2.0 * res.sq)
            return [col(z, h, t["d_supply"], -plant.P_s * level)]
        if name == "friction-increase":
            return [col(-b * res.v, z, z)]
        if name == "pressure-sensor-bias":
            return [col(-plant.g_a * one, plant.h_b * one, t["d_bias"], level)]
        if name == "position-sensor-drift":
            return [col(b * one, plant.h_c * one, z)]
        raise KeyError(name)


def signature_columns(sigs: Mapping[str, np.ndarray], name: str, sl: slice) -> list[tuple[np.ndarray, ...]]:
    """Fault ``name``'s signature over ``sl`` as :meth:`Signatures.columns` gives it, from any mapping of them.

    A :class:`Signatures` gives its arrays (views); a mapping of ``(T, 4, k)`` arrays contiguous copies
    of each column.

    Parameters
    ----------
    sigs : mapping of str to ndarray, or Signatures
    name : str
    sl : slice

    Returns
    -------
    list of tuple of ndarray, shape (n,)
    """
    if isinstance(sigs, Signatures):
        return [tuple(np.ascontiguousarray(a[sl]) for a in c) for c in sigs.columns(name)]
    S = sigs[name][sl]
    return [tuple(np.ascontiguousarray(S[:, e, j]) for e in range(S.shape[1])) for j in range(S.shape[2])]
