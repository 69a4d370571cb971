"""``fdtde identify``: g_a, g_b, h_a, h_b, h_c (Remark 1) by least squares from a healthy log.

The position is quantized (0.005 mm) and its acceleration tiny (0.008 m/s² at the
paper's reference), so differentiating it fails (measured: g_a off by 25-60 % with a
Savitzky-Golay derivative). The regressions of eq. (6) are therefore written in
integral form over short windows (see :func:`identify`):

* mechanics: ``ÿ = g_a·P_L − b·ẏ + c`` with ``b = g_b + k_f + f_c`` (``tanh ẏ ≈ ẏ`` at
  these speeds) and ``c = −F_ext``; friction cannot be told apart from viscous damping
  by the data, so ``g_b = b − k_f − f_c`` takes ``k_f, f_c`` from the base preset (Remark 1:
  "k_f is computed from the servo valve's datasheet");
* hydraulics: ``Ṗ_L = −h_b·P_L − h_c·ẏ + h_a·√(P_s − P_L·sign u)·u + d`` with the supply
  pressure from the base preset and ``d = h_d·Q_Li`` the matched disturbance. ``h_c·ẏ``
  is below 0.1 % of the valve flow at the paper's speeds (2e7 Pa/m × 12.6 mm/s against
  ~4e8 Pa/s); fitted freely it came out 100-4000 times off and dragged h_a and h_b with
  it, so it is held at the base preset's value and reported as fixed.

The 95 % intervals are the larger of the ordinary least-squares and a moving-block
bootstrap standard error (the residuals are autocorrelated).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fdtde._util.errors import InputError
from fdtde._util.atomic import write_text_atomic
from fdtde.model.params import Preset
from fdtde.estimation.residual import SETTLE_S
from fdtde.io.run import Run

PARAMS = ("g_a", "g_b", "h_a", "h_b", "h_c")


def _ols(X: np.ndarray, y: np.ndarray, blocks: int = 20, seed: int = 0) -> dict[str, Any]:
    scale = np.std(X, axis=0)
    scale[scale == 0] = 1.0
    Xs = X / scale                                 # the columns differ by 1e13 in size
    bs, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    beta = bs / scale
    r = y - X @ beta
    dof = max(1, X.shape[0] - X.shape[1])
    cov = (r @ r / dof) * np.linalg.pinv(Xs.T @ Xs) / np.outer(scale, scale)
    se = np.sqrt(np.abs(np.diag(cov)))
    # moving-block bootstrap of the coefficient spread, for autocorrelated residuals
    rng = np.random.default_rng(seed)
    n = X.shape[0]
    size = max(10, n // blocks)
    boot = []
    for _ in range(100):
        starts = rng.integers(0, n - size, blocks)
        idx = np.concatenate([np.arange(s, s + size) for s in starts])
        b, *_ = np.linalg.lstsq(Xs[idx], y[idx], rcond=None)
        boot.append(b / scale)
    se_boot = np.std(np.array(boot), axis=0, ddof=1)
    r2 = 1.0 - (r @ r) / np.sum((y - y.mean()) ** 2)
    return {"beta": beta, "se": np.maximum(se, se_boot), "se_ols": se, "r2": float(r2), "residual": r}


def _cumtrapz(x: np.ndarray, tau: float) -> np.ndarray:
    out = np.zeros_like(x)
    out[1:] = np.cumsum(0.5 * (x[1:] + x[:-1])) * tau
    return out


@dataclass(frozen=True)
class Identification:
    """Plant parameters identified from a log, with intervals and the data of the fit.

    Attributes
    ----------
    estimates : dict of str to float
        ``g_a, g_b, h_a, h_b, h_c`` in SI units.
    ci95 : dict of str to [float, float]
        95 % intervals (OLS with a moving-block bootstrap floor).
    r2 : dict of str to float
        Fit R² of the mechanics and hydraulics equations.
    extras : dict
        Damping, load and matched term found beside the parameters.
    fixed : dict of str to str
        Parameters held at the base preset's value, and why.
    fit : dict of str to ndarray
        Measured and fitted window signals (``time, acc, acc_fit, dpl, dpl_fit``).
    settings : dict
        Window, settling time, number of windows.
    base : str
        Name of the base preset (friction, supply, sensors).
    held_out_r2 : dict of str to float
        R² of each equation on the last 30 % of the windows, with parameters fitted on the first 70 %.
    refused : list of str
        Why the result cannot be trusted (empty when it can); see :func:`refusal_reasons`.
    """

    estimates: dict[str, float]
    ci95: dict[str, list[float]]
    r2: dict[str, float]
    extras: dict[str, float]
    fixed: dict[str, str]
    fit: dict[str, np.ndarray]
    settings: dict[str, Any]
    base: str
    held_out_r2: dict[str, float] = field(default_factory=dict)
    refused: list[str] = field(default_factory=list)

    @property
    def trusted(self) -> bool:
        """True when no refusal rule (:func:`refusal_reasons`) fired."""
        return not self.refused

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: everything but the fit data."""
        return {"estimates": self.estimates, "ci95": self.ci95, "r2": self.r2, "held_out_r2": self.held_out_r2,
                "trusted": self.trusted, "refused": self.refused, "extras": self.extras,
                "fixed": self.fixed, "settings": self.settings, "base": self.base}

    def to_dataframe(self) -> pd.DataFrame:
        """The fit data: window time, measured and fitted ``y − y0`` and ``P_L − P_L0``."""
        return pd.DataFrame(self.fit)


def identify(run: Run, base: Preset, *, window_s: float = 0.5, settle_s: float = SETTLE_S) -> Identification:
    """Identify the plant parameters of ``run``.

    Integral form, so no measured signal is differentiated (the position is quantized):
    over windows of ``window_s`` starting at ``t0``, with ``I[x](t) = ∫_{t0}^{t} x``,

    * ``y − y0 = v0·(t − t0) + g_a·I[I[P_L]] − b·I[y − y0] + c·(t − t0)²/2`` (one unknown
      initial speed ``v0`` per window);
    * ``P_L − P_L0 + h_c·(y − y0) = −h_b·I[P_L] + h_a·I[√(P_s − P_L·sign u)·u] + d·(t − t0)``.

    Parameters
    ----------
    run : Run
        A healthy log.
    base : Preset
        Friction, supply pressure and sensors come from here; ``h_c`` is held at its value.
    window_s : float
        Integration window [s].
    settle_s : float
        Samples before this time [s] are not used.

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        Too short a log, or one that does not excite the actuator enough.
    """
    tau = run.sample_period
    if not (tau > 0) or len(run) < 200:
        raise InputError("identification needs at least 200 uniformly sampled points")
    n_w = max(2, int(round(window_s / tau)))
    p = base.plant
    t_all = run.time
    y_all, pl_all, u_all = run["y"], run["p1"] - run["p2"], run["u"]
    starts = np.arange(np.searchsorted(t_all, settle_s), len(run) - n_w, n_w)
    if starts.size < 3:
        raise InputError(f"identification needs at least {3 * window_s + settle_s:g} s of log")
    rows_m, rows_h, ym, yh, win = [], [], [], [], []
    for j, s0 in enumerate(starts):
        sl = slice(s0, s0 + n_w)
        t = t_all[sl] - t_all[s0]
        y, pl, u = y_all[sl], pl_all[sl], u_all[sl]
        ipl = _cumtrapz(pl, tau)
        rows_m.append(np.column_stack([_cumtrapz(ipl, tau), -_cumtrapz(y - y[0], tau), 0.5 * t * t]))
        ym.append(y - y[0])
        # u is held over each period (zero-order hold): integrate the valve term with the command
        # of the period's start and the mean pressure of the period
        pm = 0.5 * (pl[1:] + pl[:-1])
        vh = np.sqrt(np.maximum(p.P_s - pm * np.sign(u[:-1]), 0.0)) * u[:-1]
        ivalve = np.concatenate([[0.0], np.cumsum(vh) * tau])
        rows_h.append(np.column_stack([-ipl, ivalve, t]))
        yh.append(pl - pl[0] + p.h_c * (y - y[0]))   # h_c held (see the module docstring)
        win.append(np.full(t.size, j))
    Xm = np.vstack(rows_m)
    win = np.concatenate(win)
    tt = np.concatenate([t_all[s0:s0 + n_w] - t_all[s0] for s0 in starts])
    V = np.zeros((tt.size, starts.size))
    V[np.arange(tt.size), win] = tt            # one initial speed per window
    mech = _ols(np.hstack([Xm, V]), np.concatenate(ym))
    hyd = _ols(np.vstack(rows_h), np.concatenate(yh))
    g_a, b, c = mech["beta"][:3]
    h_b, h_a, d = hyd["beta"]
    h_c = p.h_c
    friction = p.k_f + p.f_c
    est = {"g_a": g_a, "g_b": b - friction, "h_a": h_a, "h_b": h_b, "h_c": h_c}
    se = {"g_a": mech["se"][0], "g_b": mech["se"][1], "h_a": hyd["se"][1], "h_b": hyd["se"][0],
          "h_c": 0.0}
    held_out = _held_out_r2(rows_m, ym, rows_h, yh, starts, t_all, n_w)
    ci = {k: [float(est[k] - 1.96 * se[k]), float(est[k] + 1.96 * se[k])] for k in est}
    return Identification(
        refused=refusal_reasons(est, ci, held_out),
        held_out_r2=held_out,
        estimates={k: float(v_) for k, v_ in est.items()},
        ci95=ci,
        r2={"mechanics": mech["r2"], "hydraulics": hyd["r2"]},
        extras={"damping_b": float(b), "F_ext": float(-c), "d2": float(d), "friction_from_preset": friction},
        fixed={"h_c": "held at the base preset's value: h_c·ẏ is below 0.1 % of the valve "
                      "flow, so the data cannot tell it (free, it came out 100-4000x off)"},
        fit={"time": np.concatenate([t_all[s0:s0 + n_w] for s0 in starts]),
             "acc": np.concatenate(ym), "acc_fit": np.concatenate(ym) - mech["residual"],
             "dpl": np.concatenate(yh), "dpl_fit": np.concatenate(yh) - hyd["residual"]},
        settings={"window_s": window_s, "settle_s": settle_s, "windows": int(starts.size)}, base=base.name)


#: refusal rules: the least held-out R² of each equation, the widest 95 % interval (relative)
MIN_HELD_OUT_R2 = 0.9
MAX_REL_CI = 0.25
HELD_OUT = 0.3


def _held_out_r2(rows_m, ym, rows_h, yh, starts, t_all, n_w) -> dict[str, float]:
    """R² of both equations on the last HELD_OUT of the windows, fitted on the others."""
    n_fit = int(round(len(starts) * (1 - HELD_OUT)))
    if n_fit < 2 or len(starts) - n_fit < 1:
        return {}
    tt = [t_all[s0:s0 + n_w] - t_all[s0] for s0 in starts]
    Xm = np.vstack(rows_m[:n_fit])
    V = np.zeros((Xm.shape[0], n_fit))
    row = 0
    for j in range(n_fit):
        V[row:row + tt[j].size, j] = tt[j]
        row += tt[j].size
    XV = np.hstack([Xm, V])
    sc = _scale(XV)
    bm, *_ = np.linalg.lstsq(XV / sc, np.concatenate(ym[:n_fit]), rcond=None)
    bm = (bm / sc)[:3]
    Xh = np.vstack(rows_h[:n_fit])
    sh = _scale(Xh)
    bh, *_ = np.linalg.lstsq(Xh / sh, np.concatenate(yh[:n_fit]), rcond=None)
    bh = bh / sh
    em, eh, ym_ho, yh_ho = [], [], [], []
    for j in range(n_fit, len(starts)):
        r = ym[j] - rows_m[j] @ bm
        t = tt[j]
        v0 = float(t @ r) / float(t @ t) if t @ t > 0 else 0.0      # each window's own initial speed
        em.append(r - v0 * t)
        ym_ho.append(ym[j])
        eh.append(yh[j] - rows_h[j] @ bh)
        yh_ho.append(yh[j])

    def r2(e, y):
        e, y = np.concatenate(e), np.concatenate(y)
        return float(1.0 - (e @ e) / np.sum((y - y.mean()) ** 2))
    return {"mechanics": r2(em, ym_ho), "hydraulics": r2(eh, yh_ho)}


def _scale(X: np.ndarray) -> np.ndarray:
    s = np.std(X, axis=0)
    s[s == 0] = 1.0
    return s


def refusal_reasons(est: dict[str, float], ci: dict[str, list[float]], held_out: dict[str, float]) -> list[str]:
    """Why an identification cannot be trusted; empty when it can.

    Rules: a non-physical parameter (``g_a``, ``h_a`` not positive; ``g_b``, ``h_b`` negative);
    a held-out R² below :data:`MIN_HELD_OUT_R2` for either equation; a 95 % interval wider than
    :data:`MAX_REL_CI` of its estimate on either side.

    Parameters
    ----------
    est : dict
        Estimates.
    ci : dict
        Their 95 % intervals.
    held_out : dict
        Held-out R² per equation.

    Returns
    -------
    list of str
    """
    out = []
    for k, positive in (("g_a", True), ("h_a", True), ("g_b", False), ("h_b", False)):
        v = est[k]
        if (v <= 0) if positive else (v < 0):
            out.append(f"{k} = {v:.3g} is non-physical ({'must be > 0' if positive else 'must be >= 0'})")
    for eq, r2 in held_out.items():
        if not r2 >= MIN_HELD_OUT_R2:
            out.append(f"{eq} R² on held-out data is {r2:.3f} (< {MIN_HELD_OUT_R2:g}): the model does not "
                       "predict data it was not fitted on")
    for k in ("g_a", "g_b", "h_a", "h_b"):
        lo, hi = ci[k]
        v = est[k]
        if v != 0 and max(abs(hi - v), abs(v - lo)) > MAX_REL_CI * abs(v):
            out.append(f"{k}'s 95 % interval [{lo:.3g}, {hi:.3g}] is wider than ±{MAX_REL_CI:.0%} of it")
    return out


def write_preset(result: Identification, base: Preset, path: str | Path, source: str) -> Preset:
    """Write the identified preset (TOML, atomically); other parameters from ``base``.

    Parameters
    ----------
    result : Identification
        What :func:`identify` found.
    base : Preset
        The preset it was identified against.
    path : str or Path
        The ``.toml`` file to write.
    source : str
        The log's name, recorded in the file.

    Returns
    -------
    Preset
    """
    est = result.estimates
    plant = replace(base.plant, **est)
    lines = [f"# Identified by `fdtde identify` from {source}", f"# base preset: {base.name}",
             "# 95 % intervals (OLS with a block-bootstrap floor):"]
    lines += [f"#   {k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in result.ci95.items()]
    lines += ["# damping b = g_b + k_f + f_c identified; g_b = b - k_f - f_c with k_f, f_c from the base"]
    if result.held_out_r2:
        lines += [f"# held-out R^2: mechanics {result.held_out_r2['mechanics']:.4f}, "
                  f"hydraulics {result.held_out_r2['hydraulics']:.4f}"]
    if result.refused:
        lines += ["# WRITTEN WITH --force: the identification was refused because"]
        lines += [f"#   {r}" for r in result.refused]
    lines += [f"# fit R^2: mechanics {result.r2['mechanics']:.4f}, hydraulics {result.r2['hydraulics']:.4f}",
              'name = "identified"',
              f'description = "identified from {Path(source).name}'
              + (" (REFUSED, written with --force)" if result.refused else "") + '"', "", "[plant]"]
    lines += [f"{k} = {getattr(plant, k)!r}" for k in plant.to_dict()]
    lines += ["", "[sensors]"] + [f"{k} = {v!r}" for k, v in base.sensors.to_dict().items()]
    write_text_atomic(path, "\n".join(lines) + "\n")
    return replace(base, name="identified", plant=plant)


def fit_figure(result: Identification, path: str | Path) -> None:
    """Measured against fitted acceleration and load-pressure rate (fit quality).

    Parameters
    ----------
    result : Identification
        What :func:`identify` found.
    path : str or Path
        The PNG file to write.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fdtde._util.atomic import atomic_output
    f = result.fit
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(f["time"], f["acc"] * 1e3, ".", ms=1, label="measured y − y0")
    axes[0].plot(f["time"], f["acc_fit"] * 1e3, ".", ms=1, label=f"fit, R² = {result.r2['mechanics']:.4f}")
    axes[0].set_ylabel("y − y0 in each window [mm]")
    axes[1].plot(f["time"], f["dpl"] / 1e6, ".", ms=1, label="measured P_L − P_L0")
    axes[1].plot(f["time"], f["dpl_fit"] / 1e6, ".", ms=1, label=f"fit, R² = {result.r2['hydraulics']:.4f}")
    axes[1].set_ylabel("P_L − P_L0 in each window [MPa]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("Identification fit: mechanics (top) and hydraulics (bottom) of eq. (6)")
    fig.tight_layout()
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=100)
    plt.close(fig)
