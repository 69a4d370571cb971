"""How the healthy residual depends on the operating point: ``z = (δ̂ − m(x)) / s(x)``.

On a bench the healthy TDE residual is not white noise around zero: friction the model lacks
leaves a mean that follows the velocity's sign and size, the valve's overlap one that follows
the command, and its spread grows with speed and acceleration (the loop works harder). A
fixed threshold on ``|δ̂|`` must then sit above the worst operating point seen, and a profile
that dwells where the residual is large raises alarms the residual alone explains.

:class:`OperatingPointModel`, learned from healthy records only, removes both:

* the mean ``m(x) = θ·f(x)`` with ``f = [1, tanh(ψ2/v_c), ψ2, ψ3, P_L, |ψ2|, rest, breakaway]``
  (constant, Coulomb sign, viscous velocity, inertia, load, speed-dependent friction, the piston
  at rest and breaking away from rest, :func:`fdtde.detect.conditions.conditions`; scaled to order
  one), fitted by least squares;
* the spread ``s(x) = exp(w·g(x))`` with ``g = [1, |ψ2|, |ψ3|, |P_L|, rest, breakaway]``, fitted by least
  squares on ``log|r|`` (a multiplicative-heteroscedasticity model; ``+ 0.635`` corrects
  ``E log|N(0, σ²)| = log σ − 0.635``), floored at ``S_FLOOR`` of its median;

after a causal moving average of ``smooth_s`` on ``δ̂ − m(x)`` (the loop's 20-30 Hz chatter on a
bench averages out; a leak, slower than ``1/α``, does not). ``z`` is in units of the healthy
spread *at that operating point*, so one threshold serves every operating point the
calibration covered. Operating points it did not cover are the envelope's business
(:mod:`fdtde.detect.conditions`): an alarm there is reported as outside calibration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

import numba as nb
import numpy as np

from fdtde._util.chunk_memo import MISS, ChunkMemo
from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual
    from fdtde.detect.records import HealthyRecords

#: velocity scale of the Coulomb sign [m/s]
V_COULOMB = 1e-3
#: scales that make the features of order one
V_SCALE, A_SCALE, P_SCALE = 1e-2, 0.1, 1e7
S_FLOOR = 0.1
#: ridge of both least-squares fits, per row
RIDGE = 1e-6
LOG_BIAS = 0.635
MEAN_FEATURES = ("const", "coulomb_sign", "velocity", "acceleration", "load_pressure", "speed", "at_rest", "breakaway")
SPREAD_FEATURES = ("const", "speed", "abs_acceleration", "abs_load_pressure", "at_rest", "breakaway")


#: the features of records still alive: a calibration's held-out folds fit the model again on the same
#: kept records (20 folds of 20 short logs: 2500 computations of 400 distinct ones)
_FEATURES = ChunkMemo()
#: the last ``z`` of each record still alive, with the model and moving-average state it was computed
#: from: the normalized detectors of one calibration (``auto``'s three, each fold's fit and scores) ask
#: for the same record's ``z`` under the same model several times
_NORMALIZED = ChunkMemo()


def _features(res: "Residual") -> tuple[np.ndarray, np.ndarray]:
    """The mean's and the spread's regressors of each sample of ``res`` (read-only: they may be shared)."""
    hit = _FEATURES.get(res, None)
    if hit is not MISS:
        return hit
    f, g = _compute_features(res)
    f.flags.writeable = g.flags.writeable = False
    _FEATURES.put(res, None, (f, g))
    return f, g


def _compute_features(res: "Residual") -> tuple[np.ndarray, np.ndarray]:
    from fdtde.detect.conditions import conditions

    v, a = res.psi[:, 1], res.psi[:, 2]
    p = res.p_l if res.p_l is not None else np.zeros_like(v)
    cond = conditions(res)
    hold, brk = cond["at_rest"].astype(float), cond["breakaway"].astype(float)
    one = np.ones_like(v)
    f = np.column_stack(
        [one, np.tanh(v / V_COULOMB), v / V_SCALE, a / A_SCALE, p / P_SCALE, np.abs(v) / V_SCALE, hold, brk]
    )
    g = np.column_stack([one, np.abs(v) / V_SCALE, np.abs(a) / A_SCALE, np.abs(p) / P_SCALE, hold, brk])
    return f, g


def _rowdot(F: np.ndarray, w) -> np.ndarray:
    # F @ w summed column by column: the same rounding for every row whatever the number of rows
    # (a BLAS product's summation order depends on the matrix size, so chunks would differ in the last bit)
    out = F[:, 0] * w[0]
    for j in range(1, F.shape[1]):
        out = out + F[:, j] * w[j]
    return out


def trailing_mean(x: np.ndarray, n: int, state: np.ndarray | None = None) -> np.ndarray:
    """Causal moving average over the last ``n`` samples (fewer at the start).

    A running sum, summed afresh over the window every ``n`` samples of the record (so it does
    not drift over a day and a record cut into chunks gives the same values bit for bit).

    Parameters
    ----------
    x : ndarray, shape (T,)
        Input.
    n : int
        Window length in samples (1: ``x`` itself).
    state : ndarray, shape (n + 2,), optional
        :func:`moving_state` for a record's first chunk, then the same array (updated in place);
        default a record of one chunk.

    Returns
    -------
    ndarray, shape (T,)
    """
    if n <= 1:
        return np.asarray(x, float).copy()
    st = moving_state(n) if state is None else state
    return _moving_mean(np.ascontiguousarray(x, dtype=float), n, st)


def moving_state(n: int) -> np.ndarray:
    """The state of :func:`trailing_mean` at a record's start: samples seen, running sum, window."""
    return np.zeros(max(n, 1) + 2)


@nb.njit(cache=True, nogil=True)
def _moving_mean(x: np.ndarray, n: int, st: np.ndarray) -> np.ndarray:
    out = np.empty(x.shape[0])
    k = int(st[0])
    acc = st[1]
    ring = st[2:]
    for i in range(x.shape[0]):
        j = k % n
        if k >= n:
            acc -= ring[j]
        ring[j] = x[i]
        acc += x[i]
        k += 1
        if k % n == 0:  # the window afresh, oldest first
            acc = 0.0
            for m in range(n):
                acc += ring[m]
        out[i] = acc / min(k, n)
    st[0] = k
    st[1] = acc
    return out


@dataclass(frozen=True)
class OperatingPointModel:
    """``m(x)`` and ``s(x)`` of the module docstring; ``fit`` learns them, ``normalize`` applies them.

    Parameters
    ----------
    mean : tuple of float
        Coefficients of ``m`` on :data:`MEAN_FEATURES` [m/s³].
    spread : tuple of float
        Coefficients of ``log s`` on :data:`SPREAD_FEATURES`.
    floor : float
        Least ``s`` [m/s³].
    smooth_s : float
        Causal moving average on ``δ̂ − m`` [s].
    """

    mean: tuple[float, ...]
    spread: tuple[float, ...]
    floor: float
    smooth_s: float

    @classmethod
    def fit(
        cls, healthy: "Sequence[Residual] | HealthyRecords", *, smooth_s: float = 0.05, settle_s: float = SETTLE_S
    ) -> "OperatingPointModel":
        """Learn ``m`` and ``s`` from healthy residuals.

        Parameters
        ----------
        healthy : sequence of Residual or HealthyRecords
            Healthy records.
        smooth_s : float
            Causal moving average on ``δ̂ − m`` [s].
        settle_s : float
            Samples before this time [s] are ignored.

        Returns
        -------
        OperatingPointModel
        """
        from fdtde.detect.records import HealthyRecords

        h = HealthyRecords.of(healthy)
        key = ("operating-point", float(smooth_s), float(settle_s))
        if key not in h.memo:  # the same records fit the same model for every detector that asks
            h.memo[key] = cls._fit(h, smooth_s=smooth_s, settle_s=settle_s)
        return h.memo[key]

    @classmethod
    def _fit(cls, h: "HealthyRecords", *, smooth_s: float, settle_s: float) -> "OperatingPointModel":
        from fdtde.detect.records import healthy_quantile
        from fdtde._util.normal_sums import NormalSums

        mean = NormalSums(len(MEAN_FEATURES))
        for r, _ in h.chunks():  # pass 1: the mean
            f, _ = _features(r)
            ok = (r.time >= settle_s) & np.isfinite(r.delta_hat)
            mean.add(f[ok], r.delta_hat[ok])
        theta = mean.solve(RIDGE)
        spread = NormalSums(len(SPREAD_FEATURES))
        for r, st in h.chunks():  # pass 2: the spread of the smoothed remainder
            _, g = _features(r)
            ok = r.time >= settle_s
            if "ma" not in st:
                st["ma"] = moving_state(cls.window(r, smooth_s))
            e = cls._smoothed(r, theta, smooth_s, st["ma"])[ok]
            spread.add(g[ok], np.log(np.abs(e) + 1e-9))
        w = spread.solve(RIDGE)
        w[0] += LOG_BIAS
        # passes 3-4: the median spread, for the floor
        med = healthy_quantile(h, lambda r, st: np.exp(_rowdot(_features(r)[1][r.time >= settle_s], w)), 0.5)
        return cls(
            mean=tuple(float(v) for v in theta),
            spread=tuple(float(v) for v in w),
            floor=float(S_FLOOR * med),
            smooth_s=float(smooth_s),
        )

    @staticmethod
    def window(res: "Residual", smooth_s: float) -> int:
        """Samples in the moving average of ``smooth_s`` at ``res``'s sample period.

        Parameters
        ----------
        res : Residual
            A record (its :attr:`~fdtde.estimation.residual.Residual.period`).
        smooth_s : float
            Averaging time [s].

        Returns
        -------
        int
            At least 1.
        """
        tau = res.period
        return max(1, int(round(smooth_s / tau)))

    @staticmethod
    def _smoothed(res: "Residual", theta, smooth_s: float, state: np.ndarray | None = None) -> np.ndarray:
        f, _ = _features(res)
        return trailing_mean(
            np.nan_to_num(res.delta_hat - _rowdot(f, theta)), OperatingPointModel.window(res, smooth_s), state
        )

    def normalize(self, res: "Residual", state: np.ndarray | None = None) -> np.ndarray:
        """``z = MA(δ̂ − m(x)) / s(x)`` of one record, one value per sample.

        Parameters
        ----------
        res : Residual
            One residual record, or the next chunk of one.
        state : ndarray, optional
            The moving average's state (:func:`moving_state`) for a record cut into chunks.

        Returns
        -------
        ndarray, shape (T,)
        """
        key = (self, None if state is None else state.tobytes())
        hit = _NORMALIZED.get(res, key)
        if hit is not MISS:
            z, after = hit
            if state is not None:  # the moving average where this chunk left it
                state[:] = after
            return z
        _, g = _features(res)
        s = np.maximum(np.exp(_rowdot(g, self.spread)), self.floor)
        z = self._smoothed(res, self.mean, self.smooth_s, state) / s
        z.flags.writeable = False
        _NORMALIZED.put(res, key, (z, None if state is None else state.copy()))
        return z

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with the feature names."""
        return {
            "mean": list(self.mean),
            "spread": list(self.spread),
            "floor": self.floor,
            "smooth_s": self.smooth_s,
            "mean_features": list(MEAN_FEATURES),
            "spread_features": list(SPREAD_FEATURES),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "OperatingPointModel":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            A dictionary written by :meth:`to_dict`.

        Returns
        -------
        OperatingPointModel
        """
        return cls(
            mean=tuple(d["mean"]), spread=tuple(d["spread"]), floor=float(d["floor"]), smooth_s=float(d["smooth_s"])
        )
