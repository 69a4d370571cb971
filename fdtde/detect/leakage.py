"""Online estimate Ĉ_t of the internal leakage coefficient, and a detector on it.

The leak enters the TDE residual through a known signature (eq. 7 and Appendix A):
``g_a·f_a = C_t·φ`` with ``φ = −g_a·h_d·√|P_L|·sign(P_L)``. The healthy part of δ
is, to first order, ``−g_b·d1 + ḋ1 ≈ a + b·ẏ + c·ÿ`` (viscous and Coulomb friction,
load; ``tanh x2 ≈ x2`` at these speeds). So δ̂ is regressed on
``h = [1, ψ2, ψ3, φ]`` by a Kalman filter with a random-walk model of the
coefficients θ (``Q``: how fast each may drift), measurement noise ``r`` (the TDE
error level), and ``C_t = θ3``. Unlike a regression on φ alone (docs/design.md, "Measured facts"),
the friction and load terms have regressors of their own, so the healthy bias of
Ĉ_t is small; what remains is learned from healthy records by :meth:`fit` and
subtracted. The detector's statistic is ``Ĉ_t − bias`` (one-sided: a leak only adds
flow), and it reports the estimated fault size with its standard deviation.

Regressors are scaled to order one inside (ψ2 in mm/s, ψ3 in mm/s², φ per 1e-8
of C_t); the filter is the textbook one with the Joseph-form update, cross-checked
against ``filterpy.kalman.KalmanFilter`` in tests/test_leakage.py.
"""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Sequence

import numba as nb
import numpy as np

from fdtde._util.chunk_memo import MISS, ChunkMemo
from fdtde.detect.base import Detector, Score
from fdtde.detect.records import HealthyRecords
from fdtde.estimation.residual import SETTLE_S, Residual
from fdtde._util.errors import UsageError
from fdtde.model.params import I_GA, I_HD

#: the last leak estimate of each live chunk (:meth:`LeakageDetector.estimate`)
_ESTIMATES = ChunkMemo()
#: scale of C_t inside the filter
CT_UNIT = 1e-8
SCALES = (1.0, 1e3, 1e3, CT_UNIT)  # multipliers of [1, ψ2, ψ3, φ]


NUISANCE = ("coulomb", "at_rest", "breakaway")


def nuisance_regressors(res: Residual, names: Sequence[str]) -> np.ndarray:
    """Columns of the :data:`NUISANCE` terms ``names`` for one record, shape ``(T, len(names))``.

    Parameters
    ----------
    res : Residual
        One record.
    names : sequence of str
        Terms, in :data:`NUISANCE` order.

    Returns
    -------
    ndarray
    """
    from fdtde.detect.conditions import conditions

    cols = []
    cond = conditions(res) if {"at_rest", "breakaway"} & set(names) else {}
    for n in names:
        cols.append(np.tanh(res.psi[:, 1] / 1e-3) if n == "coulomb" else cond[n].astype(float))
    return np.column_stack(cols)


def regressors(psi2: np.ndarray, psi3: np.ndarray, p_l: np.ndarray, params: np.ndarray) -> np.ndarray:
    """``H (T, 4)``: ``[1, ψ2·1e3, ψ3·1e3, φ·1e-8]`` with ``φ = −g_a·h_d·√|P_L|·sign(P_L)``.

    Parameters
    ----------
    psi2, psi3 : ndarray
        Velocity and acceleration estimates.
    p_l : ndarray
        Load pressure [Pa].
    params : ndarray
        Packed model parameters.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    phi = -params[I_GA] * params[I_HD] * np.sqrt(np.abs(p_l)) * np.sign(p_l)
    return np.ascontiguousarray(
        np.stack([np.ones_like(psi2), psi2 * SCALES[1], psi3 * SCALES[2], phi * SCALES[3]], axis=1)
    )


def kalman_regression(
    H: np.ndarray,
    y: np.ndarray,
    q: np.ndarray,
    r: float,
    p0: np.ndarray,
    state: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Random-walk Kalman filter of ``y_k = H_k·θ_k + v``.

    Parameters
    ----------
    H : ndarray, shape (T, n)
        Regressors.
    y : ndarray, shape (T,)
        Measurements.
    q : ndarray, shape (n,)
        Random-walk step of each coefficient per sample.
    r : float
        Measurement noise standard deviation.
    p0 : ndarray, shape (n,)
        Initial variances.
    state : tuple of ndarray, optional
        ``(θ (n,), P (n, n))`` after the previous chunk of the record, updated in place (a record
        cut into chunks gives the same estimates bit for bit); default a record's start (θ = 0,
        ``P = diag(p0)``).

    Returns
    -------
    tuple of ndarray
        ``θ (T, n)`` and ``var θ (T, n)``.
    """
    if state is None:
        state = (np.zeros(H.shape[1]), np.diag(np.asarray(p0, float)))
    return _kalman(
        np.ascontiguousarray(H, dtype=float),
        np.ascontiguousarray(y, dtype=float),
        np.asarray(q, float),
        float(r),
        state[0],
        state[1],
    )


@nb.njit(cache=True, nogil=True)
def _kalman(
    H: np.ndarray, y: np.ndarray, q: np.ndarray, r: float, theta: np.ndarray, P: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    T, n = H.shape
    out = np.empty((T, n))
    var = np.empty((T, n))
    R = r * r
    Ph = np.empty(n)
    K = np.empty(n)
    B = np.empty((n, n))
    Bh = np.empty(n)
    for k in range(T):
        for i in range(n):
            P[i, i] += q[i] * q[i]
        s = R
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += P[i, j] * H[k, j]
            Ph[i] = acc
            s += H[k, i] * acc
        e = y[k]
        for i in range(n):
            e -= H[k, i] * theta[i]
        for i in range(n):
            K[i] = Ph[i] / s
            theta[i] += K[i] * e
        # Joseph form P = (I − K hᵀ) P (I − K hᵀ)ᵀ + K R Kᵀ, in O(n²): with P symmetric,
        # (I − K hᵀ) P = P − K (P h)ᵀ = B, and B (I − h Kᵀ) = B − (B h) Kᵀ. Loops of our own, no
        # allocation per sample, and a summation order that does not depend on the BLAS library
        for i in range(n):
            for j in range(n):
                B[i, j] = P[i, j] - K[i] * Ph[j]
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += B[i, j] * H[k, j]
            Bh[i] = acc
        for i in range(n):  # the upper triangle, mirrored: P stays symmetric
            for j in range(i, n):
                P[i, j] = B[i, j] - Bh[i] * K[j] + K[i] * R * K[j]
                P[j, i] = P[i, j]
        for i in range(n):
            out[k, i] = theta[i]
            var[k, i] = P[i, i]
    return out, var


class LeakageDetector(Detector):
    """Kalman estimate of ``C_t`` from the TDE residual; alarms on ``Ĉ_t − bias``.

    Parameters
    ----------
    r : float
        Measurement noise of δ̂ [m/s³] (about the RMS TDE error, 2.1 measured).
    q : tuple of float
        Random-walk step per sample of ``[const, ψ2, ψ3, C_t]`` coefficients (scaled units).
    bias : float, optional
        Healthy bias of Ĉ_t [m³/(s·Pa½)], learned by :meth:`fit` when not given.
    nuisance : tuple of str
        Extra regressors beside ``[1, ψ2, ψ3]`` (:data:`NUISANCE`): ``coulomb`` (the friction's
        sign, ``tanh(ψ2/1 mm/s)``), ``at_rest`` and ``breakaway`` (level shifts of δ̂ while the
        piston rests and just after, :func:`fdtde.detect.conditions.conditions`). A bench's
        friction and valve overlap put steps in δ̂ that, without them, the filter can only
        explain by a change of Ĉ_t.
    """

    name = "leakage"

    def __init__(
        self,
        *,
        r: float = 2.0,
        q: tuple[float, float, float, float] = (0.05, 0.002, 0.002, 0.02),
        bias: float | None = None,
        nuisance: tuple[str, ...] = (),
    ) -> None:
        if not (math.isfinite(r) and r > 0) or len(q) != 4 or min(q) < 0:
            raise UsageError("leakage detector needs r > 0 and four q >= 0")
        unknown = sorted(set(nuisance) - set(NUISANCE))
        if unknown:
            raise UsageError(f"unknown leakage nuisance term(s) {', '.join(unknown)} (known: {', '.join(NUISANCE)})")
        self.r = float(r)
        self.q = tuple(float(v) for v in q)
        self.bias = None if bias is None else float(bias)
        self.nuisance = tuple(n for n in NUISANCE if n in nuisance)

    def estimate(self, res: Residual, state: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``Ĉ_t (T,)`` and its standard deviation ``(T,)``, in m³/(s·Pa½), before bias removal.

        Parameters
        ----------
        res : Residual
            A record, or the next chunk of one.
        state : dict, optional
            The record's state (:meth:`Detector.start`) when it comes in chunks.

        Returns
        -------
        tuple of ndarray
        """
        if res.p_l is None:
            raise UsageError("the leakage estimate needs the load pressure of the record")
        kf = None
        if state is not None:
            kf = state.setdefault("kalman", None)
        # the estimate depends on the chunk, the filter's settings and its state only: every fold of a
        # calibration asks for the same chunks' (:mod:`fdtde._util.chunk_memo`)
        key = (self.r, self.q, self.nuisance, None if kf is None else (kf[0].tobytes(), kf[1].tobytes()))
        hit = _ESTIMATES.get(res, key)
        if hit is not MISS:
            c, sd, after = hit
            if state is not None:
                state["kalman"] = (after[0].copy(), after[1].copy())
            return c, sd
        c, sd, after = self._estimate(res, kf)
        c.flags.writeable = sd.flags.writeable = False
        _ESTIMATES.put(res, key, (c, sd, (after[0].copy(), after[1].copy())))
        if state is not None:
            state["kalman"] = after
        return c, sd

    def _estimate(
        self, res: Residual, kf: tuple[np.ndarray, np.ndarray] | None
    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        assert res.p_l is not None  # estimate() refuses a record without it
        H = regressors(res.psi[:, 1], res.psi[:, 2], res.p_l, res.model.plant.pack())
        q, p0 = list(self.q), [1e3, 1e2, 1e2, 1e2]
        if self.nuisance:
            extra = nuisance_regressors(res, self.nuisance)
            H = np.ascontiguousarray(np.column_stack([H[:, :3], extra, H[:, 3]]))
            q = q[:3] + [self.q[0]] * extra.shape[1] + q[3:]
            p0 = p0[:3] + [1e2] * extra.shape[1] + p0[3:]
        if kf is None:
            kf = (np.zeros(len(p0)), np.diag(np.asarray(p0, float)))
        theta, var = kalman_regression(H, res.delta_hat, np.asarray(q), self.r, np.asarray(p0), kf)
        return theta[:, -1] * CT_UNIT, np.sqrt(var[:, -1]) * CT_UNIT, kf

    def fit(self, healthy: "Sequence[Residual] | HealthyRecords", *, settle_s: float = SETTLE_S) -> "LeakageDetector":
        """Set the bias to the median healthy Ĉ_t after ``settle_s``; returns ``self``.

        The filter is run record by record.
        """
        from fdtde.detect.records import healthy_quantile

        self.bias = healthy_quantile(healthy, lambda r, st: self.estimate(r, st)[0][r.time >= settle_s], 0.5)
        return self

    def statistic(self, res: Residual) -> np.ndarray:
        """``Ĉ_t − bias`` [m³/(s·Pa½)]."""
        return self.score(res).statistic

    def score_chunk(self, res: Residual, state: dict) -> Score:
        """``Ĉ_t − bias`` as the statistic and as the fault size, with its standard deviation (one filter run)."""
        if self.bias is None:
            raise UsageError("leakage detector used before fit()")
        c, sd = self.estimate(res, state)
        c = c - self.bias
        return Score(statistic=c, size=c, size_std=sd)

    def params(self) -> dict[str, Any]:
        """``r``, ``q``, the nuisance terms and the fitted ``bias``."""
        return {"r": self.r, "q": list(self.q), "bias": self.bias, "nuisance": list(self.nuisance)}
