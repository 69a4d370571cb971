"""Which fault, how big, how sure: a bank of one regression per fault hypothesis, after the alarm.

:func:`diagnose` takes a log and a calibration:

1. the calibration's detector says whether and when there is an alarm (inside the calibration
   envelope; an alarm outside it is not a fault diagnosis: ``"unknown"``);
2. the three residual equations of the log (:mod:`fdtde.detect.signatures`) are learned where it is
   still healthy — the first ``BASELINE_S`` after settling, ending 0.5 s before the alarm at the latest
   (a detector that alarms late must not put the fault into it), regressed per equation on what a healthy bench
   adds to the model (an offset, viscous and Coulomb friction: ``[1, ẏ, tanh(ẏ/1 mm/s)]``) — and
   whitened by that segment's spread;
3. in a window of ``window_s`` after the alarm the change of the residuals is fitted by each
   fault's signature (its size, plus any free nuisance parameter of its own), by least squares on
   the three equations stacked; the generalized likelihood ratio of each hypothesis against "no
   change" is ``GLR = ΔSSR`` in whitened units, corrected for the residuals' autocorrelation (an
   AR(1) effective sample size), and scored with a BIC penalty ``k·ln n_eff``;
4. the decision: the best-scoring hypothesis whose size is physical (a leak ≥ 0, a loss in
   (0, 1), more friction) — unless its score is below :data:`MIN_SCORE`, it explains less than
   :data:`MIN_EXPLAINED` of the change (then ``"unknown"``: no hypothesis explains the residual), or
   the runner-up scores within :data:`MARGIN` or :data:`REL_MARGIN` of it (then ``"unknown"``,
   naming both as indistinguishable on this log).

Sizes come with 95 % intervals from the whitened least squares (autocorrelation-corrected).
``isolated_at_s`` is the first time after which growing windows keep the final answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fdtde.detect.signatures import EQUATIONS, residual_equations, signatures
from fdtde.estimation.residual import SETTLE_S
from fdtde.model.faults import UNITS
from fdtde.model.params import preset_from_dict

MIN_SCORE = 30.0
MIN_EXPLAINED = 0.2
MARGIN = 10.0
#: the runner-up must trail by this share of the best score too: the signatures are first-order
#: models of a plant that is not exactly eq. (6), so a tiny relative lead is not evidence
REL_MARGIN = 0.01
#: least healthy spread of a residual, as a share of its robust scale over the log
SD_FLOOR = 0.1
SUM_FLOOR = 0.005
#: longest healthy segment learned on, from the start of the log [s]
BASELINE_S = 4.0
#: least healthy time before the alarm to learn the residuals on [s]
MIN_BASELINE_S = 2.0

PHYSICAL = {"internal-leakage": (0.0, np.inf), "external-leakage": (0.0, np.inf), "valve-gain-loss": (0.0, 1.0),
            "supply-pressure-drop": (0.0, 1.0), "friction-increase": (0.0, np.inf),
            "pressure-sensor-bias": (-np.inf, np.inf), "position-sensor-drift": (-np.inf, np.inf)}


@dataclass
class Diagnosis:
    """The answer of :func:`diagnose` (``to_dict()`` is what ``fdtde diagnose --json`` prints).

    Attributes
    ----------
    diagnosis : str
        A fault name, ``"healthy"`` or ``"unknown"``.
    candidates : list of dict
        Every hypothesis: ``fault, size, size_ci95, unit, score`` (best first).
    first_alarm_s, isolated_at_s : float or None
        The first alarm, and when the diagnosis settled.
    reason : str
        Why, in one line.
    indistinguishable : list of str
        Hypotheses this log could not tell apart.
    window_s : float
        The window after the alarm that was fitted.
    onset_s : float or None
        Start of the fitted window (the first alarm): a fault the detector saw late was already in
        the healthy segment, and its change is underestimated (docs/detection.md).
    """

    diagnosis: str
    candidates: list[dict[str, Any]] = field(default_factory=list)
    first_alarm_s: float | None = None
    isolated_at_s: float | None = None
    reason: str = ""
    indistinguishable: list[str] = field(default_factory=list)
    window_s: float = 0.0
    onset_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"diagnosis": self.diagnosis, "candidates": self.candidates, "first_alarm_s": self.first_alarm_s,
                "isolated_at_s": self.isolated_at_s, "reason": self.reason,
                "indistinguishable": self.indistinguishable, "window_s": self.window_s,
                "onset_s": self.onset_s}


def _nuisance(res, sl) -> np.ndarray:
    v = res.v[sl]
    return np.column_stack([np.ones_like(v), v, np.tanh(v / 1e-3)])


def _ar1_factor(e: np.ndarray) -> float:
    if e.size < 3:
        return 1.0
    rho = float(np.corrcoef(e[:-1], e[1:])[0, 1])
    rho = min(max(rho, 0.0), 0.999)
    return (1.0 - rho) / (1.0 + rho)


def fit_bank(res, plant, base: slice, win: slice, sigs: dict | None = None) -> list[dict[str, Any]]:
    """Fit every hypothesis on the window ``win`` against the healthy segment ``base``.

    Parameters
    ----------
    res : Residuals
        :func:`~fdtde.detect.signatures.residual_equations` of the log.
    plant : EhaParams
        The model.
    base, win : slice
        Sample ranges: healthy, and after the alarm.
    sigs : dict, optional
        :func:`~fdtde.detect.signatures.signatures` of ``res``, when already computed.

    Returns
    -------
    list of dict
        Per hypothesis ``fault, size, size_ci95, unit, score, explained, physical``, best first.
    """
    Xb, Xw = _nuisance(res, base), _nuisance(res, win)
    ys, sig_cols = [], {}
    sigs = sigs if sigs is not None else signatures(res, plant)
    n_eff = 0.0
    for j in range(len(EQUATIONS)):
        rb = res.r[base, j]
        coef, *_ = np.linalg.lstsq(Xb, rb, rcond=None)
        eb = rb - Xb @ coef
        # a piston at rest makes a residual all but constant (the position is quantized): floor the
        # spread at SD_FLOOR of the equation's robust scale over the whole log
        full = res.r[:, j]
        floor = SD_FLOOR * 1.4826 * float(np.median(np.abs(full - np.median(full))))
        if EQUATIONS[j] == "chamber_sum":
            # the level of P1 + P2 moves by MPa where a fault moves it, against a healthy spread of kPa:
            # unweighted it decides alone and every hypothesis that moves it ties; weigh it as if its
            # spread were SUM_FLOOR of the supply, so the hydraulics and mechanics still count
            floor = max(floor, SUM_FLOOR * plant.P_s)
        sd = max(float(np.std(eb)), floor) or 1.0
        c = _ar1_factor(eb / sd)
        w = np.sqrt(c) / sd
        ys.append((res.r[win, j] - Xw @ coef) * w)
        n_eff += c * (win.stop - win.start)
        for name, s in sigs.items():
            sig_cols.setdefault(name, []).append(s[win, j, :] * w)
    y = np.concatenate(ys)
    ssr0 = float(y @ y)
    out = []
    for name, cols in sig_cols.items():
        S = np.concatenate(cols, axis=0)
        keep = np.any(S != 0.0, axis=0)
        if not keep[0]:
            continue
        S = S[:, keep]
        theta, *_ = np.linalg.lstsq(S, y, rcond=None)
        e = y - S @ theta
        glr = ssr0 - float(e @ e)
        cov = np.linalg.pinv(S.T @ S)
        se = float(np.sqrt(max(cov[0, 0], 0.0)))
        size = float(theta[0])
        lo, hi = PHYSICAL[name]
        physical = lo < size < hi
        if name == "friction-increase":             # reported as the factor k
            size, lo_ci, hi_ci = 1.0 + size, 1.0 + size - 1.96 * se, 1.0 + size + 1.96 * se
        else:
            lo_ci, hi_ci = size - 1.96 * se, size + 1.96 * se
        out.append({"fault": name, "size": size, "size_ci95": [lo_ci, hi_ci], "unit": UNITS[name],
                    "score": glr - S.shape[1] * np.log(max(n_eff, 2.0)), "explained": glr / ssr0 if ssr0 else 0.0,
                    "physical": bool(physical)})
    out.sort(key=lambda c: (c["physical"], c["score"]), reverse=True)
    return out


def decide(cands: list[dict[str, Any]]) -> tuple[str, str, list[str]]:
    """The decision rule of the module docstring: ``(diagnosis, reason, indistinguishable)``.

    Parameters
    ----------
    cands : list of dict
        :func:`fit_bank`'s output.

    Returns
    -------
    tuple
    """
    phys = [c for c in cands if c["physical"]]
    if not phys:
        return "unknown", "no hypothesis has a physical size", []
    best = phys[0]
    if best["score"] < MIN_SCORE or best["explained"] < MIN_EXPLAINED:
        return "unknown", (f"no hypothesis explains the change (best {best['fault']}: score {best['score']:.1f}, "
                           f"{best['explained']:.0%} explained)"), []
    if len(phys) > 1 and phys[1]["score"] > best["score"] - max(MARGIN, REL_MARGIN * best["score"]):
        return "unknown", (f"{best['fault']} and {phys[1]['fault']} explain it alike on this log "
                           f"(scores {best['score']:.1f}, {phys[1]['score']:.1f})"), [best["fault"], phys[1]["fault"]]
    return best["fault"], f"{best['fault']} explains {best['explained']:.0%} of the change (score {best['score']:.1f})", []


def diagnose(run, calibration, *, window_s: float = 3.0, path: str | None = None, detection=None) -> Diagnosis:
    """Diagnose a log: detect with ``calibration``, then isolate and size (module docstring).

    Parameters
    ----------
    run : Run
        The log.
    calibration : Calibration
        Its detector, threshold, model and estimator.
    window_s : float
        Window after the first alarm that is fitted [s].
    path : str, optional
        Named in errors.
    detection : Detection, optional
        ``calibration.evaluate(run)`` when the caller already has it (not computed again).

    Returns
    -------
    Diagnosis
    """
    det = detection if detection is not None else calibration.evaluate(run, path=path)
    times = det.alarm_events.times[~det.alarm_outside_calibration]
    if times.size == 0:
        why = ("no alarm" if det.alarms == 0 else
               f"{det.alarms} alarm(s), all outside the calibration envelope: not a fault diagnosis")
        return Diagnosis("healthy" if det.alarms == 0 else "unknown", reason=why, window_s=window_s)
    t_alarm = float(times[0])
    model = preset_from_dict(calibration.model, source="calibration")
    res = residual_equations(run.time, run["y"], run["p1"], run["p2"], run["u"], model.plant,
                             command_delay=int(calibration.estimator.get("command_delay", 0)))
    t = res.time
    b0 = int(np.searchsorted(t, t[0] + max(SETTLE_S, calibration.settle_s) + 0.5))
    # the healthy segment: from settling for at most BASELINE_S, and ending 0.5 s before the alarm (a
    # detector that alarms late would otherwise put the fault itself into the "healthy" segment)
    b1 = int(np.searchsorted(t, min(t_alarm - 0.5, t[b0] + BASELINE_S)))
    if t[min(b1, t.size - 1)] - t[b0] < MIN_BASELINE_S:
        return Diagnosis("unknown", first_alarm_s=t_alarm, window_s=window_s,
                         reason=f"less than {MIN_BASELINE_S:g} s of healthy log before the alarm to learn its residuals on")
    w1 = int(np.searchsorted(t, t_alarm + window_s))
    if w1 - int(np.searchsorted(t, t_alarm)) < 20:
        return Diagnosis("unknown", first_alarm_s=t_alarm, window_s=window_s,
                         reason="the log ends too soon after the alarm to isolate")
    sigs = signatures(res, model.plant)
    onset = t_alarm
    base, w0 = slice(b0, b1), int(np.searchsorted(t, t_alarm))
    cands = fit_bank(res, model.plant, base, slice(w0, w1), sigs)
    name, why, same = decide(cands)
    settled = None
    for end in np.arange(t_alarm + 0.5, t[w1 - 1] + 1e-9, 0.25):
        e = int(np.searchsorted(t, end))
        if e - w0 < 20:
            continue
        n2, _, _ = decide(fit_bank(res, model.plant, base, slice(w0, e), sigs))
        if n2 == name:
            settled = settled if settled is not None else float(end)
        else:
            settled = None
    return Diagnosis(name, candidates=[{k: c[k] for k in ("fault", "size", "size_ci95", "unit", "score")}
                                       for c in cands],
                     first_alarm_s=t_alarm, isolated_at_s=settled, reason=why, indistinguishable=same,
                     window_s=window_s, onset_s=onset)
