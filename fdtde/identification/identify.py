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

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from fdtde._util.errors import InputError, UsageError
from fdtde.identification.terms import (
    HELD_OUT,
    Terms,
    hydraulics_design,
    held_out_r2,
    mechanics_design,
    ols,
    select_terms,
    sign_velocity,
    valve_command,
    windows,
)
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import SETTLE_S, uniform_period
from fdtde.io.run import Run
from fdtde.model.params import EhaParams, Preset

PARAMS = ("g_a", "g_b", "h_a", "h_b", "h_c")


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
    terms : dict
        Model terms beyond eq. (6) the held-out data chose (:mod:`fdtde.identification.terms`).
    selection : list of dict
        Each step of that choice: term, value, held-out R² before and after.
    free_run : dict
        Open-loop prediction error of the identified model (:func:`free_run_error`).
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
    terms: dict[str, Any] = field(default_factory=dict)
    selection: list[dict[str, Any]] = field(default_factory=list)
    free_run: dict[str, Any] = field(default_factory=dict)

    @property
    def trusted(self) -> bool:
        """True when no refusal rule (:func:`refusal_reasons`) fired."""
        return not self.refused

    @property
    def physical(self) -> bool:
        """False when an estimate is non-physical: such a result cannot be written even with ``--force``."""
        return not any("non-physical" in r or "no model can be built" in r for r in self.refused)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: everything but the fit data."""
        return {
            "estimates": self.estimates,
            "ci95": self.ci95,
            "r2": self.r2,
            "held_out_r2": self.held_out_r2,
            "trusted": self.trusted,
            "refused": self.refused,
            "terms": self.terms,
            "selection": self.selection,
            "free_run": self.free_run,
            "extras": self.extras,
            "fixed": self.fixed,
            "settings": self.settings,
            "base": self.base,
        }

    def to_dataframe(self) -> pd.DataFrame:
        """The fit data: window time, measured and fitted ``y − y0`` and ``P_L − P_L0``."""
        return pd.DataFrame(self.fit)


def identify(
    run: Run,
    base: Preset,
    *,
    window_s: float = 0.5,
    settle_s: float = SETTLE_S,
    terms: Terms | None = None,
    pressure_lag_s: float | None = None,
) -> Identification:
    """Identify the plant parameters of ``run``, and the model terms beyond eq. (6) it needs.

    Integral form, so no measured signal is differentiated (the position is quantized):
    over windows of ``window_s`` starting at ``t0``, with ``I[x](t) = ∫_{t0}^{t} x``,

    * ``y − y0 = v0·(t − t0) + g_a·I[I[P_L]] − b·I[y − y0] + c·(t − t0)²/2`` (one unknown
      initial speed ``v0`` per window);
    * ``P_L − P_L0 + h_c·(y − y0) = −h_b·I[P_L] + h_a·I[√(P_s − P_L·sign u)·u] + d·(t − t0)``,

    with the terms of :mod:`fdtde.identification.terms` (command delay, spool overlap and lag,
    Coulomb friction, drifting viscous friction, pressure-sensor lag) added where held-out windows demand them.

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
    terms : Terms, optional
        Use these terms instead of choosing them.
    pressure_lag_s : float, optional
        The pressure sensors' time constant [s] (their datasheet's); default the base preset's
        ``[bench] p_lag_s``, else 0. Given, never fitted (see :mod:`fdtde.identification.terms`).

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        Too short a log, or one that does not excite the actuator enough.
    """
    tau = uniform_period(run) if len(run) >= 3 else float("nan")
    if not (tau > 0) or len(run) < 200:
        raise InputError("identification needs at least 200 uniformly sampled points")
    p = base.plant
    pl_all = p.load_pressure(run["p1"], run["p2"])
    psi2 = ResidualEstimator().run(run["y"], pl_all, run["u"], params=p.pack(), dt=tau)[:, 1]
    v = sign_velocity(run["y"], tau)
    w = windows(run.time, run["y"], pl_all, run["u"], v, tau=tau, window_s=window_s, settle_s=settle_s)
    steps: list[dict[str, Any]] = []
    if pressure_lag_s is None:
        pressure_lag_s = float(base.bench.p_lag_s) if base.bench is not None else 0.0
    if not (np.isfinite(pressure_lag_s) and pressure_lag_s >= 0):
        raise UsageError(f"the pressure sensors' time constant must be >= 0 s, got {pressure_lag_s!r}")
    if terms is None:
        terms, steps = select_terms(w, p, pressure_lag_s=pressure_lag_s)
    Xm, ym, names_m = mechanics_design(w, terms)
    Xh, yh, names_h = hydraulics_design(w, terms, p)
    mech = ols(Xm.reshape(-1, Xm.shape[2]), ym.ravel())
    hyd = ols(Xh.reshape(-1, Xh.shape[2]), yh.ravel())
    bm = dict(zip(names_m, mech["beta"]))
    sm = dict(zip(names_m, mech["se"]))
    h_b, h_a, d = hyd["beta"]
    friction = p.k_f + p.f_c
    est = {"g_a": bm["g_a"], "g_b": bm["b"] - friction, "h_a": h_a, "h_b": h_b, "h_c": p.h_c}
    se = {"g_a": sm["g_a"], "g_b": sm["b"], "h_a": hyd["se"][1], "h_b": hyd["se"][0], "h_c": 0.0}
    held_out = {"mechanics": held_out_r2(Xm, ym), "hydraulics": held_out_r2(Xh, yh)}
    ci = {k: [float(est[k] - 1.96 * se[k]), float(est[k] + 1.96 * se[k])] for k in est}
    extras = {"damping_b": float(bm["b"]), "F_ext": float(-bm["c"]), "d2": float(d), "friction_from_preset": friction}
    if "coulomb" in bm:
        extras["coulomb_per_kg"] = float(bm["coulomb"])
    if "b_drift" in bm:
        extras["damping_drift"] = float(bm["b_drift"])
    refused = refusal_reasons(est, ci, held_out)
    try:
        identified = p.replace(**{k: float(v) for k, v in est.items()}, overlap_v=float(terms.overlap_v))
    except UsageError as exc:  # a non-physical estimate: no model to run, a refusal (never a usage error)
        refused.append(f"no model can be built from these estimates ({exc}); free run not computed")
        fr: dict[str, Any] = {}
    else:
        fr = free_run_error(run, identified, terms, psi2)
    n = w.y.shape[1]
    time = (w.start_s[:, None] + w.t[None, :]).ravel()
    return Identification(
        refused=refused,
        held_out_r2=held_out,
        estimates={k: float(v_) for k, v_ in est.items()},
        ci95=ci,
        r2={"mechanics": mech["r2"], "hydraulics": hyd["r2"]},
        extras=extras,
        fixed={
            "h_c": "held at the base preset's value: h_c·ẏ is below 0.1 % of the valve "
            "flow, so the data cannot tell it (free, it came out 100-4000x off)",
            "pressure_lag_s": f"{terms.pressure_lag_s:g} s, given (the base preset's sensors or "
            "--pressure-lag): with a mechanical time constant of a few ms the data trade a sensor "
            "lag against the mass, so it is never fitted",
        },
        fit={
            "time": time,
            "acc": ym.ravel(),
            "acc_fit": ym.ravel() - mech["residual"],
            "dpl": yh.ravel(),
            "dpl_fit": yh.ravel() - hyd["residual"],
        },
        settings={
            "window_s": window_s,
            "settle_s": settle_s,
            "windows": int(w.y.shape[0]),
            "samples_per_window": int(n),
            "held_out_fraction": HELD_OUT,
        },
        base=base.name,
        terms=terms.active(),
        selection=steps,
        free_run=fr,
    )


#: length of each free-run segment [s]
FREE_RUN_S = 2.0


def free_run_error(run: Run, model: EhaParams, terms: Terms, psi2: np.ndarray) -> dict[str, Any]:
    """Open-loop prediction error of the identified model against the log.

    From the logged state at the start of each ``FREE_RUN_S`` segment (``y``, the SOED's
    ``ψ2``, ``P_L``), eq. (6) with the identified parameters and terms is simulated under the
    logged command (delayed and lagged as identified) and compared with the log.

    Parameters
    ----------
    run : Run
        The log.
    model : EhaParams
        Identified parameters (with the identified overlap).
    terms : Terms
        Identified terms (delay, spool lag).
    psi2 : ndarray
        SOED velocity of the log.

    Returns
    -------
    dict
        ``segment_s``, ``segments``, and the median over segments of the RMS errors of ``y``
        [m] and ``P_L`` [Pa], each also relative to the segment's own RMS variation.
    """
    tau = uniform_period(run)
    n = int(round(FREE_RUN_S / tau))
    first = int(np.searchsorted(run.time, SETTLE_S))
    S = (len(run) - first) // n
    if S < 1:
        return {}
    pl = model.load_pressure(run["p1"], run["p2"])
    valve_terms = dataclasses.replace(terms, overlap_v=0.0)  # the model applies its own overlap
    ue = valve_command(run["u"], valve_terms, tau)
    cut = slice(first, first + S * n)
    y, p_l, u = (a[cut].reshape(S, n) for a in (run["y"], pl, ue))
    ey, ep, vy, vp = segment_errors(y, psi2[cut].reshape(S, n)[:, 0], p_l, u, model, tau)
    return {
        "segment_s": FREE_RUN_S,
        "segments": int(S),
        "y_rms_m": float(np.median(ey)),
        "p_l_rms_pa": float(np.median(ep)),
        "y_relative": float(np.median(ey / np.maximum(vy, 1e-12))),
        "p_l_relative": float(np.median(ep / np.maximum(vp, 1e-9))),
    }


def segment_errors(
    y: np.ndarray, v0: np.ndarray, p_l: np.ndarray, u: np.ndarray, model: EhaParams, tau: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Free runs of ``model`` from each segment's logged state, and their errors against the log.

    Parameters
    ----------
    y, p_l, u : ndarray, shape (S, n)
        Logged position, load pressure and command per segment.
    v0 : ndarray, shape (S,)
        Each segment's initial speed.
    model : EhaParams
        The model.
    tau : float
        Sample period [s].

    Returns
    -------
    ey, ep, vy, vp : ndarray, shape (S,)
        RMS errors of ``y`` and ``P_L``, and their segments' own RMS variations.
    """
    from fdtde.model.plant import free_run

    sim = free_run(np.column_stack([y[:, 0], v0, p_l[:, 0]]), u, model, tau)
    ey = np.sqrt(np.mean((sim[:, :, 0] - y) ** 2, axis=1))
    ep = np.sqrt(np.mean((sim[:, :, 2] - p_l) ** 2, axis=1))
    vy = np.sqrt(np.mean((y - y[:, :1]) ** 2, axis=1))
    vp = np.sqrt(np.mean((p_l - p_l.mean(axis=1, keepdims=True)) ** 2, axis=1))
    return ey, ep, vy, vp


#: refusal rules: the least held-out R² of each equation, the widest 95 % interval (relative)
#: the pressures are measured to 5 kPa, so a valve model that is right explains > 99 % of the held-out
#: pressure (0.999 on the bench's excitation log); one that leaves a spool lag out explains 95 % and its
#: h_a is 20 % off (the paper's sine on the bench). The position's 5 µm quantization limits the mechanics.
MIN_HELD_OUT_R2 = {"mechanics": 0.95, "hydraulics": 0.98}
MAX_REL_CI = 0.25


def refusal_reasons(est: dict[str, float], ci: dict[str, list[float]], held_out: dict[str, float]) -> list[str]:
    """Why an identification cannot be trusted; empty when it can.

    Rules: a non-physical parameter (``g_a``, ``h_a`` not positive; ``g_b``, ``h_b`` negative);
    a held-out R² below :data:`MIN_HELD_OUT_R2` (per equation); a 95 % interval wider than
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
        least = MIN_HELD_OUT_R2.get(eq, 0.95)
        if not r2 >= least:
            out.append(
                f"{eq} R² on held-out data is {r2:.3f} (< {least:g}): the model does not "
                "predict data it was not fitted on"
            )
    for k in ("g_a", "g_b", "h_a", "h_b"):
        lo, hi = ci[k]
        v = est[k]
        if v != 0 and max(abs(hi - v), abs(v - lo)) > MAX_REL_CI * abs(v):
            out.append(f"{k}'s 95 % interval [{lo:.3g}, {hi:.3g}] is wider than ±{MAX_REL_CI:.0%} of it")
    return out


def bench_day_truth(preset: Preset, day: int, duration_s: float = 60.0) -> dict[str, float]:
    """What identification should find on a bench-grade plant's day: its viscous friction at that day's oil.

    The ground truth of :func:`identify` on a simulated bench log: ``g_a, h_a, h_b`` of the preset's
    Table 1, and ``g_b`` the viscous damping at the day's mean oil temperature (day offset plus the
    mean warm-up over the run) less ``k_f + f_c`` — the Coulomb part is a term of its own.

    Parameters
    ----------
    preset : Preset
        A preset with a ``[bench]`` table.
    day : int
        The day seed.
    duration_s : float
        The log's length [s] (the warm-up's mean over it).

    Returns
    -------
    dict of str to float
    """
    from fdtde.sim.simulate import day_conditions

    if preset.bench is None:
        raise UsageError(f"preset {preset.name} has no [bench] table: its truth is its own [plant]")
    e = preset.bench
    temp, _ = day_conditions(day, e)
    warm = e.warmup_k * (1 - e.warmup_s / duration_s * (1 - math.exp(-duration_s / e.warmup_s)))
    p = preset.plant
    b = (p.g_b + p.k_f + p.f_c) * math.exp(-e.temp_coeff * (temp + warm))
    return {"g_a": p.g_a, "g_b": b - p.k_f - p.f_c, "h_a": p.h_a, "h_b": p.h_b}
