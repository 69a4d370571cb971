"""Identification's design matrices, and the model terms beyond eq. (6) chosen on held-out data.

The log is cut into consecutive windows (:class:`Windows`); in each, eq. (6) is written in
integral form (no measured signal is differentiated; see :func:`fdtde.identification.identify.identify`).
Beside the paper's terms, a bench may need (docs/bench-logs.md, "Identification"):

* ``delay_samples``: the valve acts on the command logged ``d`` periods earlier (a
  controller's computation time);
* ``overlap_v``: a spool overlap, no flow for ``|u| ≤ o`` (``u → sign(u)·max(|u| − o, 0)``);
* ``spool_hz``: a first-order spool lag of this bandwidth between command and flow;
* ``coulomb``: a friction force ``F_c·sign(ẏ)`` beside the viscous one (the paper's
  ``f_c·tanh(ẏ)`` is linear at these speeds). The sign is the one of a zero-phase velocity
  (:data:`SIGN_VELOCITY_S`, a Savitzky–Golay derivative of the position: identification is
  offline), not the SOED's causal ``ψ2``, which lags and flips at each reversal: on the held-out
  variant the mechanics' held-out R² went from 0.944-0.974 to 0.987-0.996 (8 days);
* ``viscous_drift``: a viscous coefficient drifting linearly over the log (oil warming);
* ``pressure_lag_s``: pressure sensors that lag the chambers (first order, ``τ_p``, a datasheet
  figure: *given*, never chosen). The force is ``A·(P_m + τ_p·Ṗ_m)``, so ``g_a``'s column becomes
  ``I[I[P_L]] + τ_p·I[P_L]`` (no derivative taken); the measured pressure is the lagged true one,
  so the valve's flow enters the hydraulics through the same lag. The data cannot choose
  ``τ_p``: on the held-out variant the mechanics' held-out R² rises monotonically through the
  true 1 ms to 4 ms (0.944 → 0.972) while ``g_a`` goes from +2 % to −26 % — with a mechanical
  time constant of 8 ms (``1/b``), a lag trades against the mass.

The command delay and the spool lag are chosen together (one step over their product grid): a
lag of 60 Hz looks like half a period of extra delay, and chosen one after the other the
greedy step takes the delay that mimics the lag and the lag is left out.

Each term is taken only when it cuts the unexplained variance (1 − R²) *on held-out
windows* — fitted on the first 70 % of the windows, scored on the last 30 % — by at least
:data:`MIN_GAIN`; terms are tried greedily, the best one first, until none helps. The fitting
data never choose a term.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde.estimation.lumped_tde import MAX_DELAY
from fdtde.model.params import EhaParams
from fdtde.model.plant import input_factor

#: share of the windows, at the end of the log, held out from every fit that chooses a term
HELD_OUT = 0.3
#: span of the zero-phase velocity whose sign the Coulomb column takes [s] (order 2)
SIGN_VELOCITY_S = 0.05
#: a term must cut the held-out unexplained variance by this fraction to be taken
MIN_GAIN = 0.1

GRIDS: dict[str, tuple] = {
    "delay_samples": tuple(range(1, MAX_DELAY + 1)),
    "overlap_v": tuple(round(0.01 * k, 2) for k in range(1, 51)),
    "spool_hz": (20.0, 30.0, 40.0, 60.0, 80.0, 120.0, 160.0),
    "coulomb": (True,),
    "viscous_drift": (True,),
}
MECHANICS_TERMS = ("coulomb", "viscous_drift")
#: terms chosen together, over the product of their grids (each may also stay off)
JOINT = (("delay_samples", "spool_hz"),)


@dataclass(frozen=True)
class Terms:
    """Model terms beyond eq. (6) (all off: the paper's model).

    Parameters
    ----------
    delay_samples : int
        Periods between the logged command and the valve.
    overlap_v : float
        Spool overlap [V].
    spool_hz : float
        Spool bandwidth [Hz]; 0: none.
    coulomb : bool
        A ``sign(ẏ)`` friction force.
    viscous_drift : bool
        A viscous coefficient drifting linearly over the log.
    pressure_lag_s : float
        Pressure sensors' time constant [s] (given, not chosen); 0: none.
    """

    delay_samples: int = 0
    overlap_v: float = 0.0
    spool_hz: float = 0.0
    coulomb: bool = False
    viscous_drift: bool = False
    pressure_lag_s: float = 0.0

    def active(self) -> dict[str, Any]:
        """The terms that differ from eq. (6)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v}


@dataclass(frozen=True)
class Windows:
    """Consecutive windows of a log, shape ``(W, n)`` each.

    Parameters
    ----------
    y, pl, v : ndarray
        Position [m], load pressure [Pa], velocity [m/s] (:func:`sign_velocity`).
    u_full : ndarray, shape (T,)
        The whole logged command (delays reach before a window).
    first : int
        Index of the first window's first sample in the log.
    tau : float
        Sample period [s].
    start_s : ndarray, shape (W,)
        Start time of each window [s].
    """

    y: np.ndarray
    pl: np.ndarray
    v: np.ndarray
    u_full: np.ndarray
    first: int
    tau: float
    start_s: np.ndarray

    @property
    def t(self) -> np.ndarray:
        """Time since each window's start [s], shape ``(n,)``."""
        return np.arange(self.y.shape[1]) * self.tau

    def block(self, x: np.ndarray) -> np.ndarray:
        """A whole-log signal cut like the windows."""
        W, n = self.y.shape
        return x[self.first : self.first + W * n].reshape(W, n)


def windows(
    time: np.ndarray,
    y: np.ndarray,
    pl: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    *,
    tau: float,
    window_s: float,
    settle_s: float,
) -> Windows:
    """Cut a log into consecutive windows of ``window_s`` after ``settle_s``.

    Parameters
    ----------
    time, y, pl, u, v : ndarray, shape (T,)
        Time [s], position, load pressure, command, velocity (:func:`sign_velocity`).
    tau : float
        Sample period [s].
    window_s, settle_s : float
        Window length and samples skipped at the start [s].

    Returns
    -------
    Windows

    Raises
    ------
    InputError
        Fewer than 4 windows.
    """
    n = max(2, int(round(window_s / tau)))
    first = int(np.searchsorted(time, settle_s))
    W = (len(y) - first) // n
    if W < 4:
        raise InputError(f"identification needs at least {4 * window_s + settle_s:g} s of log")
    cut = slice(first, first + W * n)
    return Windows(
        y=y[cut].reshape(W, n),
        pl=pl[cut].reshape(W, n),
        v=v[cut].reshape(W, n),
        u_full=np.asarray(u, float),
        first=first,
        tau=tau,
        start_s=time[first : first + W * n : n].copy(),
    )


def sign_velocity(y: np.ndarray, tau: float) -> np.ndarray:
    """The velocity whose sign the Coulomb column takes: a zero-phase Savitzky–Golay derivative.

    Parameters
    ----------
    y : ndarray, shape (T,)
        Position [m].
    tau : float
        Sample period [s].

    Returns
    -------
    ndarray, shape (T,)
        Velocity [m/s], over :data:`SIGN_VELOCITY_S` (at least 5 samples).
    """
    from fdtde._util.savgol import savgol_filter

    y = np.asarray(y, float)
    window = max(5, 2 * int(round(0.5 * SIGN_VELOCITY_S / tau)) + 1)
    if y.size < window:
        return np.gradient(y, tau) if y.size > 1 else np.zeros_like(y)
    return savgol_filter(y, window, 2, deriv=1, delta=tau)


def _cumtrapz(x: np.ndarray, tau: float) -> np.ndarray:
    out = np.zeros_like(x)
    out[:, 1:] = np.cumsum(0.5 * (x[:, 1:] + x[:, :-1]), axis=1) * tau
    return out


def valve_command(u: np.ndarray, terms: Terms, tau: float) -> np.ndarray:
    """The command as the flow sees it: delayed, through the overlap, through the spool lag.

    Parameters
    ----------
    u : ndarray, shape (T,)
        Logged command [V].
    terms : Terms
        The valve terms.
    tau : float
        Sample period [s].

    Returns
    -------
    ndarray, shape (T,)
    """
    d = int(terms.delay_samples)
    ue = np.concatenate([np.zeros(d), u[: u.size - d]]) if d else np.asarray(u, float)
    if terms.overlap_v > 0:
        ue = np.sign(ue) * np.maximum(np.abs(ue) - terms.overlap_v, 0.0)
    if terms.spool_hz > 0:
        from scipy.signal import lfilter

        a = np.exp(-2.0 * np.pi * terms.spool_hz * tau)
        ue = lfilter([1.0 - a], [1.0, -a], ue)
    return ue


def _project_out_speed(X: np.ndarray, y: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove each window's unknown initial speed ``v0·t`` (least squares per window)."""
    tt = float(t @ t)
    y = y - np.outer(y @ t / tt, t)
    X = X - (np.einsum("wnk,n->wk", X, t) / tt)[:, None, :] * t[None, :, None]
    return X, y


def mechanics_design(w: Windows, terms: Terms) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``y − y0 = v0·t + g_a·I[I[P_L]] − b·I[y − y0] + c·t²/2 (− F_c·I[I[sign ẏ]] − b1·s·I[y − y0])``.

    With a pressure lag ``g_a``'s column is ``I[I[P_L]] + τ_p·I[P_L]``.

    Parameters
    ----------
    w : Windows
        The log's windows.
    terms : Terms
        ``coulomb`` and ``viscous_drift`` add their columns, ``pressure_lag_s`` its
        ``τ_p·I[P_L]`` to ``g_a``'s.

    Returns
    -------
    tuple
        ``(X (W, n, k), target (W, n), column names)``, each window's initial speed projected out.
    """
    t = w.t
    dy = w.y - w.y[:, :1]
    idy = _cumtrapz(dy, w.tau)
    ipl = _cumtrapz(w.pl, w.tau)
    cols = [_cumtrapz(ipl, w.tau) + terms.pressure_lag_s * ipl, -idy, np.broadcast_to(0.5 * t * t, dy.shape)]
    names = ["g_a", "b", "c"]
    if terms.coulomb:
        cols.append(-_cumtrapz(_cumtrapz(np.tanh(w.v / 1e-4), w.tau), w.tau))
        names.append("coulomb")
    if terms.viscous_drift:
        mid, span = 0.5 * (w.start_s[0] + w.start_s[-1]), max(np.ptp(w.start_s), w.tau)
        cols.append(-idy * ((w.start_s - mid) / span)[:, None])
        names.append("b_drift")
    X, y = _project_out_speed(np.stack(cols, axis=-1), dy, t)
    return X, y, names


def hydraulics_design(w: Windows, terms: Terms, plant: EhaParams) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``P_L − P_L0 + h_c·(y − y0) = −h_b·I[P_L] + h_a·I[√(P_s − P_L·sign u_e)·u_e] + d·t``.

    ``u_e`` is :func:`valve_command`, held over each period (zero-order hold) with the
    period's mean pressure; ``h_c`` and ``P_s`` come from ``plant``; with ``pressure_lag_s``
    the valve's term passes the sensors' lag.

    Parameters
    ----------
    w : Windows
        The log's windows.
    terms : Terms
        The valve terms.
    plant : EhaParams
        Base parameters (supply pressure, ``h_c``).

    Returns
    -------
    tuple
        ``(X (W, n, 3), target (W, n), column names)``.
    """
    ue = w.block(valve_command(w.u_full, terms, w.tau))
    pm = 0.5 * (w.pl[:, 1:] + w.pl[:, :-1])
    vh = input_factor(pm, ue[:, :-1], plant, floor=0.0) * ue[:, :-1]
    if terms.pressure_lag_s > 0:  # the sensors see the flow's effect through their lag
        from scipy.signal import lfilter

        a = np.exp(-w.tau / terms.pressure_lag_s)
        vh = lfilter([1.0 - a], [1.0, -a], vh, axis=1, zi=a * vh[:, :1])[0]
    ivalve = np.concatenate([np.zeros((vh.shape[0], 1)), np.cumsum(vh, axis=1) * w.tau], axis=1)
    X = np.stack([-_cumtrapz(w.pl, w.tau), ivalve, np.broadcast_to(w.t, w.pl.shape)], axis=-1)
    target = w.pl - w.pl[:, :1] + plant.h_c * (w.y - w.y[:, :1])
    return X, target, ["h_b", "h_a", "d2"]


def scaled_lstsq(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares with the columns scaled to unit spread first (they differ by 1e13 in size).

    Parameters
    ----------
    X : ndarray, shape (N, k)
        Design.
    y : ndarray, shape (N,)
        Target.

    Returns
    -------
    ndarray, shape (k,)
    """
    s = np.std(X, axis=0)
    s[s == 0] = 1.0  # the columns differ by 1e13 in size
    b, *_ = np.linalg.lstsq(X / s, y, rcond=None)
    return b / s


def held_out_r2(X: np.ndarray, target: np.ndarray) -> float:
    """R² on the last :data:`HELD_OUT` of the windows of a fit on the others.

    Parameters
    ----------
    X : ndarray, shape (W, n, k)
        Design per window.
    target : ndarray, shape (W, n)
        Target per window.

    Returns
    -------
    float
    """
    W = X.shape[0]
    n_fit = min(W - 1, max(2, int(round(W * (1 - HELD_OUT)))))
    b = scaled_lstsq(X[:n_fit].reshape(-1, X.shape[2]), target[:n_fit].ravel())
    e = (target[n_fit:] - X[n_fit:] @ b).ravel()
    y = target[n_fit:].ravel()
    ss = float(np.sum((y - y.mean()) ** 2))
    return float(1.0 - (e @ e) / ss) if ss > 0 else float("nan")


def ols(X: np.ndarray, y: np.ndarray, blocks: int = 20, seed: int = 0) -> dict[str, Any]:
    """Least squares with standard errors floored by a moving-block bootstrap.

    Parameters
    ----------
    X : ndarray, shape (N, k)
        Design.
    y : ndarray, shape (N,)
        Target.
    blocks : int
        Blocks per bootstrap sample (the residuals are autocorrelated).
    seed : int
        Bootstrap seed.

    Returns
    -------
    dict
        ``beta, se, r2, residual``.
    """
    scale = np.std(X, axis=0)
    scale[scale == 0] = 1.0
    Xs = X / scale
    bs, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    beta = bs / scale
    r = y - X @ beta
    dof = max(1, X.shape[0] - X.shape[1])
    cov = (r @ r / dof) * np.linalg.pinv(Xs.T @ Xs) / np.outer(scale, scale)
    se = np.sqrt(np.abs(np.diag(cov)))
    rng = np.random.default_rng(seed)
    n = X.shape[0]
    size = max(10, n // blocks)
    boot = []
    for _ in range(100):
        idx = np.concatenate([np.arange(s, s + size) for s in rng.integers(0, n - size, blocks)])
        b, *_ = np.linalg.lstsq(Xs[idx], y[idx], rcond=None)
        boot.append(b / scale)
    se_boot = np.std(np.array(boot), axis=0, ddof=1)
    r2 = 1.0 - (r @ r) / np.sum((y - y.mean()) ** 2)
    return {"beta": beta, "se": np.maximum(se, se_boot), "r2": float(r2), "residual": r}


def _score(w: Windows, terms: Terms, plant: EhaParams, equation: str) -> float:
    if equation == "mechanics":
        X, y, _ = mechanics_design(w, terms)
    else:
        X, y, _ = hydraulics_design(w, terms, plant)
    return held_out_r2(X, y)


def select_terms(w: Windows, plant: EhaParams, *, pressure_lag_s: float = 0.0) -> tuple[Terms, list[dict[str, Any]]]:
    """Greedy forward selection of model terms on held-out windows (see the module docstring).

    Parameters
    ----------
    w : Windows
        The log's windows.
    plant : EhaParams
        Base parameters.
    pressure_lag_s : float
        The pressure sensors' time constant [s], given (not chosen).

    Returns
    -------
    tuple
        ``(terms, steps)``; each step names the term taken, its value and the held-out R²
        before and after.
    """
    terms = Terms(pressure_lag_s=float(pressure_lag_s))
    steps: list[dict[str, Any]] = []
    for equation in ("mechanics", "hydraulics"):
        names = [k for k in GRIDS if (k in MECHANICS_TERMS) == (equation == "mechanics")]
        current = _score(w, terms, plant, equation)
        while names:
            trials = []
            for group in _groups(names):
                for values in _grid(group, terms):
                    cand = dataclasses.replace(terms, **dict(zip(group, values)))
                    if cand != terms:
                        trials.append((_score(w, cand, plant, equation), group, values, cand))
            if not trials:
                break
            best = max(trials, key=lambda x: x[0] if np.isfinite(x[0]) else -np.inf)
            if not (np.isfinite(best[0]) and (1 - best[0]) < (1 - MIN_GAIN) * (1 - current)):
                break
            for name, value in zip(best[1], best[2]):
                if value != getattr(terms, name):
                    steps.append(
                        {
                            "equation": equation,
                            "term": name,
                            "value": value,
                            "held_out_r2_before": current,
                            "held_out_r2_after": best[0],
                        }
                    )
            terms, current = best[3], best[0]
            for name in best[1]:
                if getattr(terms, name):
                    names.remove(name)
    return terms, steps


def _groups(names: list[str]) -> list[tuple[str, ...]]:
    """The selection's steps: the :data:`JOINT` groups still open, then single terms."""
    out: list[tuple[str, ...]] = []
    for group in JOINT:
        open_ = tuple(k for k in group if k in names)
        if open_:
            out.append(open_)
    joint = {k for g in out for k in g}
    return out + [(k,) for k in names if k not in joint]


def _grid(group: tuple[str, ...], terms: Terms) -> list[tuple]:
    """The values a step tries: each term's grid, or its current value, over the group's product."""
    axes = [(getattr(terms, k),) + tuple(GRIDS[k]) if len(group) > 1 else tuple(GRIDS[k]) for k in group]
    return list(itertools.product(*axes))
