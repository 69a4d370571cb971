"""Time-delay estimation (TDE) of the lumped disturbance δ, eq. (20)-(22).

Not to be confused with estimating a time delay (cross-correlation): here a
*delayed* copy of the known dynamics estimates the unknown disturbance,
``δ̂(t) = ψ̇3(t − t_d) − v(t − t_d)`` with ``t_d`` one sample period.

Discrete form used everywhere (closed loop and offline replay alike, through
:func:`residual_step`)::

    δ̂_k = (ψ3_k − ψ3_{k−1}) / τ − v(ψ2_{k−1}, P_L,k−1, u_{k−1})

The forward difference over ``[t_{k−1}, t_k]`` pairs with the command ``u_{k−1}``
held by the zero-order hold over exactly that interval, so δ̂_k is the average of
δ over the last period: the estimate is delayed by half a period to one period.

ψ1 and ψ2 come from the SOED (:mod:`fdtde.estimation.soed`). The acceleration ψ3,
used by the controller and differenced by the TDE for the jerk ``ψ̇3``, has three
sources (``psi3``):

* ``"fused"`` (default): ``ψ3 = a + d̂1`` with the model acceleration
  ``a = g_a·P_L − g_b·ψ2`` from the pressure sensors and ``d̂1`` a first-order
  low-pass (time constant ``psi3_tc``) of ``ψ3_SOED − a``: a complementary filter.
  The fast part of the acceleration comes from the pressures, the slowly varying
  mismatched disturbance ``d1`` (which ``a`` lacks) from the position.
* ``"model"``: ``ψ3 = a``. Its derivative is ``v + g_a·Δ − g_b·d1``, so δ̂ estimates
  ``δ − ḋ1``; but in the controller the missing ``d1`` biases the sliding variable
  to ``s ≈ −k2·d1/k_s`` (about 4 m/s² here), outside the boundary layer, and the
  adaptive gain then grows without end.
* ``"soed"``: ``ψ3`` is the SOED's second derivative of the position, as eq. (19)
  has it. At 5 ms and 0.005 mm quantization it is both noisy and slow: its jerk
  makes δ̂ tens of times noisier, and in the loop the tracking error grows to about
  1 mm (measured in tests/test_tde.py).
"""

from __future__ import annotations

from typing import Any

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from fdtde._util.errors import UsageError
from fdtde.estimation.fbl import model_acceleration, virtual_input
from fdtde.estimation.soed import N_SETTINGS, Soed, soed_step

PSI3_SOURCES = {"fused": 0, "model": 1, "soed": 2}

#: longest command delay (periods between the logged command and the valve) the estimator replays
MAX_DELAY = 4
# Estimator state vector: SOED (3), previous ψ2, P_L, ψ3, started flag, low-passed d̂1, the
# commands logged over the last MAX_DELAY periods (newest first).
# Then the damping correction Δb̂ and its five exponentially weighted sums (see _adapt_damping).
E_Z, E_PSI2, E_PL, E_PSI3, E_STARTED, E_D1, E_U = 0, 3, 4, 5, 6, 7, 8
E_DB = E_U + MAX_DELAY
E_SUMS = E_DB + 1
E_ZF, E_XF = E_SUMS + 5, E_SUMS + 6
N_ESTATE = E_SUMS + 7
# Settings: the SOED settings, the ψ3 source, the fusion time constant, the command delay,
# the damping adaptation's time constant (0: off) and its prior velocity.
S_PSI3, S_TC, S_DELAY, S_DAMP, S_DPRIOR = (N_SETTINGS, N_SETTINGS + 1, N_SETTINGS + 2, N_SETTINGS + 3, N_SETTINGS + 4)
N_ESETTINGS = N_SETTINGS + 5


@nb.njit(cache=True, inline="always")
def _adapt_damping(es: np.ndarray, st: np.ndarray, z: float, x: float, tau: float) -> float:
    """Exponentially weighted least squares of ``z = −Δb·x + c``; returns Δb̂.

    ``z = ψ3_SOED − a`` is what the model acceleration misses, ``x = ψ2`` the velocity, both
    low-passed with the fusion's time constant first: above it the SOED's lag makes ``z``
    lead to a negative apparent damping, which in the loop would feed an oscillation. The
    sums forget with the time constant ``st[S_DAMP]``; a ridge prior ``Δb = 0`` weighted as
    data of RMS velocity ``st[S_DPRIOR]`` keeps Δb̂ at 0 through holds (no covariance wind-up).
    """
    f = tau / (st[S_TC] + tau)
    es[E_ZF] += f * (z - es[E_ZF])
    es[E_XF] += f * (x - es[E_XF])
    z = es[E_ZF]
    x = es[E_XF]
    w = tau / (st[S_DAMP] + tau)
    k = E_SUMS
    es[k] += w * (x * x - es[k])
    es[k + 1] += w * (x - es[k + 1])
    es[k + 2] += w * (1.0 - es[k + 2])
    es[k + 3] += w * (z * x - es[k + 3])
    es[k + 4] += w * (z - es[k + 4])
    n = es[k + 2]
    var = es[k] * n - es[k + 1] * es[k + 1]
    cov = es[k + 3] * n - es[k + 4] * es[k + 1]
    prior = st[S_DPRIOR] * st[S_DPRIOR] * n * n
    return -cov / (var + prior)


@nb.njit(cache=True, inline="always")
def residual_step(es: np.ndarray, st: np.ndarray, p: np.ndarray, y: float, pl: float, u_prev: float, tau: float):
    """One sample of ψ and δ̂; the single implementation used online and offline.

    Parameters
    ----------
    es : ndarray, shape (N_ESTATE,)
        Estimator state, updated in place.
    st : ndarray
        Settings (:meth:`ResidualEstimator.settings`).
    p : ndarray
        Packed model parameters the estimator assumes.
    y, pl : float
        New position [m] and load pressure [Pa] samples.
    u_prev : float
        Command logged one period ago [V]. With a command delay of ``d`` periods
        (settings), the valve held the one logged ``d`` periods before it, which the
        estimator keeps in its state.
    tau : float
        Sample period [s].

    Returns
    -------
    tuple of float
        ``(ψ1, ψ2, ψ3, δ̂)``; δ̂ is 0 on the first sample.
    """
    if es[E_STARTED] == 0.0:
        es[E_Z] = y
        es[E_Z + 1] = 0.0
        es[E_Z + 2] = 0.0
        psi1, psi2, psi3 = y, 0.0, 0.0
    else:
        psi1, psi2, psi3 = soed_step(es, E_Z, y, tau, st)
    src = st[S_PSI3]
    if src != 2.0:
        a = model_acceleration(psi2, pl, p)
        if src == 0.0:
            if es[E_STARTED] != 0.0:
                if st[S_DAMP] > 0.0:
                    es[E_DB] = _adapt_damping(es, st, psi3 - a, psi2, tau)
                    a -= es[E_DB] * psi2
                beta = tau / (st[S_TC] + tau)
                es[E_D1] += beta * (psi3 - a - es[E_D1])
            psi3 = a + es[E_D1]
        else:
            psi3 = a
    d = int(st[S_DELAY])
    if d > 0:
        u_valve = es[E_U + d - 1]
        for j in range(d - 1, 0, -1):
            es[E_U + j] = es[E_U + j - 1]
        es[E_U] = u_prev
    else:
        u_valve = u_prev
    if es[E_STARTED] == 0.0:
        dhat = 0.0
        es[E_STARTED] = 1.0
    else:
        dhat = (psi3 - es[E_PSI3]) / tau - virtual_input(es[E_PSI2], es[E_PL], u_valve, p)
    es[E_PSI2] = psi2
    es[E_PL] = pl
    es[E_PSI3] = psi3
    return psi1, psi2, psi3, dhat


@nb.njit(cache=True, nogil=True)
def _residual_run(
    y: np.ndarray,
    pl: np.ndarray,
    u: np.ndarray,
    st: np.ndarray,
    p: np.ndarray,
    tau: float,
    es: np.ndarray,
    carry: np.ndarray,
) -> np.ndarray:
    # es (the estimator's state) and carry[0] (the previous command) are read and left as they
    # are after the last sample: the next chunk of the same record continues exactly
    T = y.shape[0]
    out = np.empty((T, 4))
    u_prev = carry[0]
    for k in range(T):
        a, b, c, d = residual_step(es, st, p, y[k], pl[k], u_prev, tau)
        out[k, 0] = a
        out[k, 1] = b
        out[k, 2] = c
        out[k, 3] = d
        u_prev = u[k]
    carry[0] = u_prev
    return out


@dataclass
class EstimatorState:
    """What :meth:`ResidualEstimator.run_chunk` carries from one chunk of a record to the next.

    Attributes
    ----------
    es : ndarray, shape (N_ESTATE,)
        SOED, filter, TDE and damping-adaptation state.
    carry : ndarray, shape (1,)
        The previous sample's command.
    samples : int
        Samples processed so far.
    """

    es: np.ndarray = field(default_factory=lambda: np.zeros(N_ESTATE))
    carry: np.ndarray = field(default_factory=lambda: np.zeros(1))
    samples: int = 0


@dataclass(frozen=True)
class ResidualEstimator:
    """SOED + FBL + TDE: from samples ``(y, P_L, u)`` to ``ψ`` and the residual ``δ̂``.

    Parameters
    ----------
    soed : Soed
        The differentiator giving ψ.
    psi3 : {"fused", "model", "soed"}
        Source of the acceleration ψ3 (see the module docstring).
    psi3_tc : float
        Time constant of the low-pass in the ``"fused"`` source [s].
    command_delay : int
        Periods between a logged command and the valve acting on it (a controller's
        computation time; ``fdtde identify`` estimates it). The TDE pairs each interval
        with the command the valve held over it.
    damping_tc : float
        Time constant [s] of the damping adaptation in the ``"fused"`` source; 0 (default, the
        paper's) is off. When on, the model acceleration ``a`` is corrected by ``−Δb̂·ψ2`` with
        ``Δb̂`` the damping the model lacks, fitted by exponentially weighted least squares
        to ``ψ3_SOED − a`` (oil temperature moves the viscous friction by ±20 % over days on a
        bench; docs/estimation.md).
    damping_prior_v : float
        RMS velocity [m/s] the ridge prior ``Δb = 0`` weighs as; below it Δb̂ stays near 0.
    """

    soed: Soed = field(default_factory=Soed)
    psi3: str = "fused"
    psi3_tc: float = 0.05
    command_delay: int = 0
    damping_tc: float = 0.0
    damping_prior_v: float = 1e-3

    def __post_init__(self) -> None:
        if self.psi3 not in PSI3_SOURCES:
            raise UsageError(f"unknown psi3 source {self.psi3!r} (known: {', '.join(PSI3_SOURCES)})")
        if not self.psi3_tc > 0:
            raise UsageError(f"psi3_tc must be positive, got {self.psi3_tc}")
        if self.command_delay != int(self.command_delay) or not 0 <= self.command_delay <= MAX_DELAY:
            raise UsageError(
                f"command_delay must be a whole number of periods 0..{MAX_DELAY}, got {self.command_delay}"
            )
        object.__setattr__(self, "command_delay", int(self.command_delay))
        if not (self.damping_tc >= 0 and self.damping_prior_v > 0):
            raise UsageError(
                f"damping_tc must be >= 0 and damping_prior_v > 0, got {self.damping_tc}, {self.damping_prior_v}"
            )

    def settings(self) -> np.ndarray:
        """Settings vector read by :func:`residual_step`."""
        st = np.empty(N_ESETTINGS)
        st[:N_SETTINGS] = self.soed.settings()
        st[S_PSI3] = PSI3_SOURCES[self.psi3]
        st[S_TC] = self.psi3_tc
        st[S_DELAY] = self.command_delay
        st[S_DAMP] = self.damping_tc
        st[S_DPRIOR] = self.damping_prior_v
        return st

    def to_dict(self) -> dict[str, object]:
        """Settings for provenance."""
        return {
            "differentiator": self.soed.to_dict(),
            "psi3": self.psi3,
            "psi3_tc": self.psi3_tc,
            "command_delay": self.command_delay,
            "damping_tc": self.damping_tc,
            "damping_prior_v": self.damping_prior_v,
            "tde_delay": "one sample period",
        }

    def with_overrides(self, changes: dict) -> "ResidualEstimator":
        """These settings with some changed: ``changes`` in :meth:`from_preset_table`'s flat keys.

        What a command line's estimator flags mean: the log's own settings (its command delay, its
        damping adaptation) with only the flags given replaced.

        Parameters
        ----------
        changes : dict
            ``psi3``, ``psi3_tc``, ``command_delay``, ``damping_tc``, ``damping_prior_v``,
            ``lipschitz``, ``discretization``.

        Returns
        -------
        ResidualEstimator
        """
        d = self.to_dict()
        diff = dict(d["differentiator"])  # type: ignore[call-overload]
        for k, v in changes.items():
            if k in ("lipschitz", "discretization"):
                diff[k] = v
            else:
                d[k] = v
        d["differentiator"] = diff
        return type(self).from_dict(d)

    @classmethod
    def from_preset_table(cls, table: dict | None) -> "ResidualEstimator":
        """The estimator of a preset's ``[estimator]`` table (flat keys), or the defaults.

        Parameters
        ----------
        table : dict, optional
            ``psi3``, ``psi3_tc``, ``command_delay``, ``damping_tc``, ``damping_prior_v``,
            ``lipschitz``, ``discretization``.

        Returns
        -------
        ResidualEstimator
        """
        t = dict(table or {})
        diff = {k: t.pop(k) for k in ("lipschitz", "discretization") if k in t}
        return cls.from_dict({"differentiator": diff, **t})

    @classmethod
    def from_dict(cls, d: dict) -> "ResidualEstimator":
        """Rebuild an estimator from :meth:`to_dict` (logs, calibration files).

        Keys that are missing take the class defaults, so the defaults live here only.

        Parameters
        ----------
        d : dict
            A dictionary written by :meth:`to_dict`.

        Returns
        -------
        ResidualEstimator
        """
        diff = dict(d.get("differentiator") or {})
        soed_kw = {k: diff[k] for k in ("lipschitz", "discretization") if k in diff}
        if "gains" in diff:
            soed_kw["gains"] = tuple(float(g) for g in diff["gains"])
        kw = {k: d[k] for k in ("psi3", "psi3_tc", "command_delay", "damping_tc", "damping_prior_v") if k in d}
        return cls(soed=Soed(**soed_kw), **kw)

    def run(self, y: np.ndarray, pl: np.ndarray, u: np.ndarray, *, params: np.ndarray, dt: float) -> np.ndarray:
        """Residual over whole records (offline replay of a log).

        Parameters
        ----------
        y, pl, u : ndarray, shape (T,)
            Position [m], load pressure [Pa] and command [V] at the samples.
        params : ndarray
            Packed model parameters (:meth:`EhaParams.pack`).
        dt : float
            Sample period [s].

        Returns
        -------
        ndarray, shape (T, 4)
            Columns ``ψ1, ψ2, ψ3, δ̂``.
        """
        return self.run_chunk(EstimatorState(), y, pl, u, params=params, dt=dt)

    def run_chunk(
        self, state: EstimatorState, y: np.ndarray, pl: np.ndarray, u: np.ndarray, *, params: np.ndarray, dt: float
    ) -> np.ndarray:
        """Residual of the next chunk of a record, continuing from ``state`` (updated in place).

        A record cut into chunks anywhere gives, chunk after chunk, exactly the samples
        :meth:`run` gives for the whole record (bit for bit; ``tests/test_tde.py``): :meth:`run`
        is this with one chunk.

        Parameters
        ----------
        state : EstimatorState
            ``EstimatorState()`` for a record's first chunk, then the same object.
        y, pl, u : ndarray, shape (T,)
            The chunk's position [m], load pressure [Pa] and command [V].
        params : ndarray
            Packed model parameters (:meth:`EhaParams.pack`).
        dt : float
            Sample period [s].

        Returns
        -------
        ndarray, shape (T, 4)
            Columns ``ψ1, ψ2, ψ3, δ̂``.
        """
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (y, pl, u)]
        kernel: Any = _residual_run  # a Numba dispatcher: its signature is not the Python one's
        out = kernel(*arrays, self.settings(), np.ascontiguousarray(params), float(dt), state.es, state.carry)
        state.samples += out.shape[0]
        return out
