"""Identification's design matrices, and the model terms beyond eq. (6) chosen on held-out data.

The log is cut into consecutive windows (:class:`Windows`); in each, eq. (6) is written in
integral form (no measured signal is differentiated; see :func:`fdtde.analysis.identify.identify`).
Beside the paper's terms, a bench may need (docs/bench-logs.md, "Identification"):

* ``delay_samples``: the valve acts on the command logged ``d`` periods earlier (a
  controller's computation time);
* ``overlap_v``: a spool overlap, no flow for ``|u| ≤ o`` (``u → sign(u)·max(|u| − o, 0)``);
* ``spool_hz``: a first-order spool lag of this bandwidth between command and flow;
* ``coulomb``: a friction force ``F_c·sign(ẏ)`` beside the viscous one (the paper's
  ``f_c·tanh(ẏ)`` is linear at these speeds);
* ``viscous_drift``: a viscous coefficient drifting linearly over the log (oil warming).

Each term is taken only when it cuts the unexplained variance (1 − R²) *on held-out
windows* — fitted on the first 70 % of the windows, scored on the last 30 % — by at least
:data:`MIN_GAIN`; terms are tried greedily, the best one first, until none helps. The fitting
data never choose a term.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde.estimation.lumped_tde import MAX_DELAY
from fdtde.model.params import EhaParams
from fdtde.model.plant import input_factor

#: share of the windows, at the end of the log, held out from every fit that chooses a term
HELD_OUT = 0.3
#: a term must cut the held-out unexplained variance by this fraction to be taken
MIN_GAIN = 0.1

GRIDS: dict[str, tuple] = {
    "delay_samples": tuple(range(1, MAX_DELAY + 1)),
    "overlap_v": tuple(round(0.01 * k, 2) for k in range(1, 51)),
    "spool_hz": (20.0, 40.0, 80.0, 160.0),
    "coulomb": (True,),
    "viscous_drift": (True,),
}
MECHANICS_TERMS = ("coulomb", "viscous_drift")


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
    """

    delay_samples: int = 0
    overlap_v: float = 0.0
    spool_hz: float = 0.0
    coulomb: bool = False
    viscous_drift: bool = False

    def active(self) -> dict[str, Any]:
        """The terms that differ from eq. (6)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v}


@dataclass(frozen=True)
class Windows:
    """Consecutive windows of a log, shape ``(W, n)`` each.

    Parameters
    ----------
    y, pl, psi2 : ndarray
        Position [m], load pressure [Pa], SOED velocity [m/s].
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
    psi2: np.ndarray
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
    psi2: np.ndarray,
    *,
    tau: float,
    window_s: float,
    settle_s: float,
) -> Windows:
    """Cut a log into consecutive windows of ``window_s`` after ``settle_s``.

    Parameters
    ----------
    time, y, pl, u, psi2 : ndarray, shape (T,)
        Time [s], position, load pressure, command, SOED velocity.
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
        psi2=psi2[cut].reshape(W, n),
        u_full=np.asarray(u, float),
        first=first,
        tau=tau,
        start_s=time[first : first + W * n : n].copy(),
    )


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

    Parameters
    ----------
    w : Windows
        The log's windows.
    terms : Terms
        ``coulomb`` and ``viscous_drift`` add their columns.

    Returns
    -------
    tuple
        ``(X (W, n, k), target (W, n), column names)``, each window's initial speed projected out.
    """
    t = w.t
    dy = w.y - w.y[:, :1]
    idy = _cumtrapz(dy, w.tau)
    cols = [_cumtrapz(_cumtrapz(w.pl, w.tau), w.tau), -idy, np.broadcast_to(0.5 * t * t, dy.shape)]
    names = ["g_a", "b", "c"]
    if terms.coulomb:
        cols.append(-_cumtrapz(_cumtrapz(np.tanh(w.psi2 / 1e-4), w.tau), w.tau))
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
    period's mean pressure; ``h_c`` and ``P_s`` come from ``plant``.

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


def select_terms(w: Windows, plant: EhaParams) -> tuple[Terms, list[dict[str, Any]]]:
    """Greedy forward selection of model terms on held-out windows (see the module docstring).

    Parameters
    ----------
    w : Windows
        The log's windows.
    plant : EhaParams
        Base parameters.

    Returns
    -------
    tuple
        ``(terms, steps)``; each step names the term taken, its value and the held-out R²
        before and after.
    """
    terms = Terms()
    steps: list[dict[str, Any]] = []
    for equation in ("mechanics", "hydraulics"):
        names = [k for k in GRIDS if (k in MECHANICS_TERMS) == (equation == "mechanics")]
        current = _score(w, terms, plant, equation)
        while names:
            trials = []
            for name in names:
                for value in GRIDS[name]:
                    cand = dataclasses.replace(terms, **{name: value})
                    trials.append((_score(w, cand, plant, equation), name, value, cand))
            best = max(trials, key=lambda x: x[0] if np.isfinite(x[0]) else -np.inf)
            if not (np.isfinite(best[0]) and (1 - best[0]) < (1 - MIN_GAIN) * (1 - current)):
                break
            steps.append(
                {
                    "equation": equation,
                    "term": best[1],
                    "value": best[2],
                    "held_out_r2_before": current,
                    "held_out_r2_after": best[0],
                }
            )
            terms, current = best[3], best[0]
            names.remove(best[1])
    return terms, steps
