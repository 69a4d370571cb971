"""Identification of a pump-controlled EHA from several healthy runs, chosen on held-out runs.

A pump-controlled actuator (``kind = "pump"``, docs/model.md) has two equations to identify:

* **hydraulics**, in integral form over windows of ``window_s`` (no pressure is
  differentiated): ``P_L − P_L0 = h_a·I[u(t − d)] − h_c·(y − y0) − h_b·I[P_L] + q·(t − t0)``,
  with ``u`` the motor speed (commanded or measured, whichever predicts held-out runs better)
  delayed by ``d``; ``h_a/h_c`` is the pump's displacement over the piston area, ``h_b`` the
  cross-port (and case) leakage, ``q`` a constant flow (charge circuit);
* **mechanics**, as a force balance on smoothed signals (the accelerations of a rig driven by
  a proportional position loop are below the pressure noise):
  ``P_L = m_A·ÿ + b_A·ẏ + c_A·tanh(ẏ/v_s) + F_l + k_l·max(y − y_e, 0)`` per unit of the
  cap-side area, with a load ``F_l, k_l`` per load level ``l`` (the run's group), engaging
  beyond the travel ``y_e``, and the area ratio ``A_B/A_A`` in ``P_L = P_A − (A_B/A_A)·P_B``.

Every choice (input signal, delay, area ratio, engagement travel, the mass term) is made on
leave-one-run-out R² (the held-out run's load-level terms are fitted on the other runs of its
level), and the 95 % intervals are jackknife intervals over the runs left out. What the runs
cannot determine is listed in :attr:`PumpIdentification.not_identified` and not guessed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde._util.savgol import savgol_filter
from fdtde.identification.terms import scaled_lstsq
from fdtde.io.run import Run
from fdtde.estimation.modelfit import FLOOR as FIT_FLOOR
from fdtde.estimation.modelfit import model_fit
from fdtde.model.params import EhaParams

#: candidate delays of the motor speed [s]
DELAYS_S = (0.0, 0.005, 0.01, 0.02, 0.04)
#: candidate area ratios A_B/A_A, the symmetric cylinder first: a ratio is chosen over it only
#: when held-out runs demand it (R² better by more than 1e-3; a wrong ratio can mimic friction)
AREA_RATIOS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)
#: candidate travels at which the load engages [m]
LOAD_TRAVELS = (0.0, 0.005, 0.01, 0.015, 0.02)
#: smoothing of the force balance [s] and the speed scale of the friction's sign [m/s]
SMOOTH_S = 0.2
FRICTION_V = 1e-3
#: identification is refused when the model fitted without a run explains less of it than
#: ``fdtde calibrate`` accepts (the median over runs of :mod:`fdtde.estimation.modelfit`'s figure
#: below its FLOOR), or when the force balance explains less than this of held-out runs
MIN_MECHANICS_R2 = 0.3


@dataclass(frozen=True)
class PumpIdentification:
    """The identified pump-controlled model, its intervals and how well it predicts held-out runs.

    Attributes
    ----------
    estimates : dict of str to float
        ``h_a, h_c, h_b, q, area_ratio, delay_s, load_y, b_A, c_A, m_A`` (SI; per-area terms in Pa).
    ci95 : dict of str to [float, float]
        Jackknife 95 % intervals over the runs left out.
    input : str
        The signal used as the control input (``u`` or ``aux_speed``).
    loads : dict of str to dict
        Per load level: ``F_A`` [Pa] and ``k_A`` [Pa/m], with intervals.
    held_out_r2 : dict of str to float
        Median leave-one-run-out R² per equation (plain equation error), and ``model_fit``: the
        median of ``fdtde calibrate``'s figure (:mod:`fdtde.estimation.modelfit`) of each run
        for the model fitted without it — what refuses or accepts the identification.
    per_run : list of dict
        Each run's name, group and held-out R² per equation.
    selection : list of dict
        Every candidate tried and its median held-out R².
    not_identified : list of str
        What these runs cannot tell, and why.
    refused : list of str
        Why the result cannot be trusted (empty when it can).
    runs : list of str
        The runs it rests on.
    """

    estimates: dict[str, float]
    ci95: dict[str, list[float]]
    input: str
    loads: dict[str, dict[str, Any]]
    held_out_r2: dict[str, float]
    per_run: list[dict[str, Any]]
    selection: list[dict[str, Any]]
    not_identified: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    runs: list[str] = field(default_factory=list)

    @property
    def trusted(self) -> bool:
        """True when no refusal rule fired."""
        return not self.refused

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "estimates": self.estimates,
            "ci95": self.ci95,
            "input": self.input,
            "loads": self.loads,
            "held_out_r2": self.held_out_r2,
            "per_run": self.per_run,
            "selection": self.selection,
            "not_identified": self.not_identified,
            "refused": self.refused,
            "trusted": self.trusted,
            "runs": self.runs,
        }


def _interval(thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jackknife mean and 95 % half-width of leave-one-out estimates, shape (n, k)."""
    n = thetas.shape[0]
    mean = thetas.mean(axis=0)
    se = np.sqrt((n - 1) / n * np.sum((thetas - mean) ** 2, axis=0))
    return mean, 1.96 * se


def _r2(e: np.ndarray, y: np.ndarray) -> float:
    ss = float(np.sum((y - y.mean()) ** 2))
    return float(1.0 - (e @ e) / ss) if ss > 0 else float("nan")


def _hydraulic_plant(theta: np.ndarray, ratio: float) -> EhaParams:
    """The pressure equation of a fit (``h_a, h_c, h_b, q``) as a pump-controlled model (``k_t`` 1: ``h_d = h_a``)."""
    h_a, h_c, h_b, q = (float(x) for x in theta[:4])
    return EhaParams(
        kind="pump",
        g_a=1.0,
        g_b=0.0,
        h_a=max(h_a, 1e-12),
        h_b=h_b,
        h_c=h_c,
        k_t=1.0,
        P_s=1e7,
        f_c=0.0,
        F_ext=0.0,
        k_f=0.0,
        Q_Li=q / max(h_a, 1e-12),
        area_ratio=ratio,
        u_max=1e9,
    )


@dataclass
class _RunData:
    name: str
    group: str
    tau: float
    y: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    inputs: dict[str, np.ndarray]
    run: Run


def _hyd_design(r: _RunData, u: np.ndarray, ratio: float, delay: int, window: int, settle: int):
    pl = r.pa - ratio * r.pb
    ud = np.concatenate([np.full(delay, u[0]), u[: u.size - delay]]) if delay else u
    X, T = [], []
    for s in range(settle, r.y.size - window, window // 2):
        sl = slice(s, s + window)
        tt = np.arange(window) * r.tau
        X.append(np.column_stack([np.cumsum(ud[sl]) * r.tau, -(r.y[sl] - r.y[s]), -np.cumsum(pl[sl]) * r.tau, tt]))
        T.append(pl[sl] - pl[s])
    return np.concatenate(X), np.concatenate(T)


def _smoothed(r: _RunData, smooth: int, settle: int, step: int) -> dict[str, np.ndarray]:
    """The force balance's signals, smoothed once per run (linear: ``P_L``'s follows from the chambers')."""
    sl = slice(settle, r.y.size - smooth // 2, step)
    return {
        "pa": savgol_filter(r.pa, smooth, 2)[sl],
        "pb": savgol_filter(r.pb, smooth, 2)[sl],
        "v": savgol_filter(r.y, smooth, 2, deriv=1, delta=r.tau)[sl],
        "a": savgol_filter(r.y, smooth, 2, deriv=2, delta=r.tau)[sl],
        "y": r.y[sl],
    }


def _mech_design(s: dict[str, np.ndarray], ratio: float, travel: float, mass: bool):
    v = s["v"]
    shared = [s["a"]] if mass else []
    shared += [v, np.tanh(v / FRICTION_V)]
    level = [np.ones_like(v), np.maximum(s["y"] - travel, 0.0)]
    return np.column_stack(shared), np.column_stack(level), s["pa"] - ratio * s["pb"]


def _loro(
    designs: list[tuple[np.ndarray, np.ndarray]], groups: list[str] | None = None, locals_: list | None = None
) -> tuple[list[float], np.ndarray]:
    """Held-out R² of each run and the leave-one-out estimates of the shared terms.

    Each run's design gets its load level's local columns (zero elsewhere); the fits left out one
    run at a time come from the runs' Gram matrices (one pass over the data, not one per run).
    """
    levels = sorted(set(groups)) if groups else []
    full = []
    for j, (X, T) in enumerate(designs):
        if groups and locals_ is not None:
            Z = np.zeros((X.shape[0], 2 * len(levels)))
            k = levels.index(groups[j])
            Z[:, 2 * k : 2 * k + 2] = locals_[j]
            X = np.column_stack([X, Z])
        full.append((X, T))
    scale = np.sqrt(np.mean(np.concatenate([X for X, _ in full]) ** 2, axis=0))
    scale[scale == 0] = 1.0
    grams = [((X / scale).T @ (X / scale), (X / scale).T @ T) for X, T in full]
    G = sum(g for g, _ in grams)
    c = sum(v for _, v in grams)
    r2, thetas = [], []
    for i, (X, T) in enumerate(full):
        b = np.linalg.lstsq(G - grams[i][0], c - grams[i][1], rcond=None)[0] / scale
        r2.append(_r2(T - X @ b, T))
        thetas.append(b)
    return r2, np.array(thetas)


def _fit_loads(des_m: list, data: list[_RunData], n_shared: int) -> dict[str, dict[str, Any]]:
    """Each load level's force terms (F_A, k_A) from one fit of the mechanics on every run."""
    levels = sorted({d.group for d in data})
    rows, targets = [], []
    for (X, L, T), d in zip(des_m, data):
        Z = np.zeros((X.shape[0], 2 * len(levels)))
        j = levels.index(d.group)
        Z[:, 2 * j : 2 * j + 2] = L
        rows.append(np.column_stack([X, Z]))
        targets.append(T)
    b_all = scaled_lstsq(np.concatenate(rows), np.concatenate(targets))
    loads = {}
    for j, lvl in enumerate(levels):
        idx = [i for i, d in enumerate(data) if d.group == lvl]
        loads[lvl] = {
            "F_A": float(b_all[n_shared + 2 * j]),
            "k_A": float(b_all[n_shared + 2 * j + 1]),
            "runs": len(idx),
        }
    return loads


def _caveats(
    mass: bool, est: dict[str, float], ci: dict[str, list[float]], med_fit: float, med_m: float
) -> tuple[list[str], list[str]]:
    """What the runs could not identify, and why the identification is refused (empty: it can be trusted)."""
    not_identified = []
    if not mass:
        not_identified.append(
            "the moving mass (g_a = A_A/m): held-out runs are predicted better without an inertia "
            "term; the accelerations of these runs are below the pressure noise"
        )
    elif ci["m_A"][0] <= 0:
        not_identified.append(
            f"the moving mass (g_a = A_A/m): m/A_A's 95 % interval [{ci['m_A'][0]:.3g}, {ci['m_A'][1]:.3g}] "
            "reaches zero"
        )
    not_identified.append(
        "A_A, D_p, V and the bulk modulus separately: only h_a = β·D_p/V, h_c = β·A_A/V and their "
        "ratio D_p/A_A (the speed per unit of input) enter the normalized form"
    )
    refused = []
    if not med_fit >= FIT_FLOOR:
        refused.append(
            f"the model fitted without each run explains a median R² = {med_fit:.3f} of it (the figure of "
            f"fdtde calibrate, which refuses below {FIT_FLOOR:g})"
        )
    if not med_m >= MIN_MECHANICS_R2:
        refused.append(f"the force balance's median held-out R² is {med_m:.3f} (< {MIN_MECHANICS_R2:g})")
    for k in ("h_a", "h_c"):
        if not ci[k][0] > 0:
            refused.append(f"{k}'s 95 % interval [{ci[k][0]:.3g}, {ci[k][1]:.3g}] is not positive (non-physical)")
    if est["h_b"] < 0 and ci["h_b"][1] < 0:
        refused.append(f"h_b = {est['h_b']:.3g} is negative (a leakage that creates flow)")
    return not_identified, refused


def identify_pump(
    runs: list[Run], *, groups: list[str], names: list[str], window_s: float = 0.5, settle_s: float = 1.0
) -> PumpIdentification:
    """Identify a pump-controlled EHA from healthy runs, every choice made on held-out runs.

    Parameters
    ----------
    runs : list of Run
        Healthy runs with ``y, p1 (P_A), p2 (P_B), u`` (and ``aux_speed``, the measured motor
        speed, when logged), all with one sample period.
    groups : list of str
        Each run's load level (runs of a level share their load terms).
    names : list of str
        Each run's name, for the report.
    window_s : float
        Integration window of the hydraulic equation [s].
    settle_s : float
        Samples before this time are not used [s].

    Returns
    -------
    PumpIdentification

    Raises
    ------
    InputError
        Fewer than 3 runs, a level with a single run, or runs of different sample periods.
    """
    if len(runs) < 3:
        raise InputError(f"pump identification needs at least 3 healthy runs, got {len(runs)}")
    if any(groups.count(g) < 2 for g in groups):
        raise InputError("every load level needs at least 2 runs (its load is fitted on the others)")
    data = []
    for run, g, name in zip(runs, groups, names):
        tau = float(np.median(np.diff(run.time)))
        inputs = {"u": np.asarray(run["u"], float)}
        if "aux_speed" in run.signals:
            inputs["aux_speed"] = np.asarray(run["aux_speed"], float)
        data.append(_RunData(name, g, tau, np.asarray(run["y"], float), run["p1"], run["p2"], inputs, run))
    tau = data[0].tau
    if any(abs(d.tau - tau) > 1e-3 * tau for d in data):
        raise InputError("the runs have different sample periods; resample them onto one")
    window = max(10, int(round(window_s / tau)))
    settle = int(round(settle_s / tau))
    selection: list[dict[str, Any]] = []

    # mechanics first: it is where the area ratio is defined (force = A_A·P_A − A_B·P_B)
    smooth = max(7, int(round(SMOOTH_S / tau)) | 1)
    step = max(1, int(round(0.01 / tau)))
    best_m: tuple[float, Any] = (-np.inf, None)
    smoothed = [_smoothed(d, smooth, settle, step) for d in data]
    for ratio in AREA_RATIOS:
        for travel in LOAD_TRAVELS:
            for mass in (False, True):
                des = [_mech_design(s, ratio, travel, mass) for s in smoothed]
                r2, th = _loro([(X, T) for X, _, T in des], [d.group for d in data], [L for _, L, _ in des])
                med = float(np.median(r2))
                selection.append(
                    {"equation": "mechanics", "area_ratio": ratio, "load_y": travel, "mass": mass, "held_out_r2": med}
                )
                if med > best_m[0] + 1e-3:
                    best_m = (med, (ratio, travel, mass, r2, th, des))
    _, (ratio, travel, mass, r2_m, th_m, des_m) = best_m

    best_h: tuple[float, Any] = (-np.inf, None)
    for inp in data[0].inputs:
        for delay_s in DELAYS_S:
            d_n = int(round(delay_s / tau))
            des = [_hyd_design(d, d.inputs[inp], ratio, d_n, window, settle) for d in data]
            r2, th = _loro(des)
            med = float(np.median(r2))
            selection.append({"equation": "hydraulics", "input": inp, "delay_s": delay_s, "held_out_r2": med})
            if med > best_h[0] + 1e-3:
                best_h = (med, (inp, delay_s, r2, th))
    _, (inp, delay_s, r2_h, th_h) = best_h

    model_fit_r2 = [model_fit([d_.run], _hydraulic_plant(th, ratio)).r2 for d_, th in zip(data, th_h)]
    mean_h, half_h = _interval(th_h)
    est = dict(zip(("h_a", "h_c", "h_b", "q"), mean_h.tolist()))
    ci = {k: [float(m - h), float(m + h)] for k, m, h in zip(("h_a", "h_c", "h_b", "q"), mean_h, half_h)}
    shared = (["m_A"] if mass else []) + ["b_A", "c_A"]
    mean_m, half_m = _interval(th_m[:, : len(shared)])
    for k, m, h in zip(shared, mean_m, half_m):
        est[k] = float(m)
        ci[k] = [float(m - h), float(m + h)]
    est.update(area_ratio=float(ratio), delay_s=float(delay_s), load_y=float(travel))
    loads = _fit_loads(des_m, data, len(shared))  # a fit on every run (each level's terms rest on its runs)
    med_fit, med_m = float(np.median(model_fit_r2)), float(np.median(r2_m))
    not_identified, refused = _caveats(mass, est, ci, med_fit, med_m)
    per_run = [
        {"run": d.name, "group": d.group, "hydraulics_r2": float(a), "mechanics_r2": float(b), "model_fit_r2": float(c)}
        for d, a, b, c in zip(data, r2_h, r2_m, model_fit_r2)
    ]
    return PumpIdentification(
        estimates=est,
        ci95=ci,
        input=inp,
        loads=loads,
        held_out_r2={
            "hydraulics": float(np.median(r2_h)),
            "mechanics": med_m,
            "model_fit": med_fit,
        },
        per_run=per_run,
        selection=selection,
        not_identified=not_identified,
        refused=refused,
        runs=[d.name for d in data],
    )
