"""The pump circuit's own redundancies (``kind = "pump"``): the charge level and the hold leak.

**Charge level.** In a pump-controlled circuit the low-pressure chamber sits near the circuit's
charge level, whatever the load. For each state of the rod (at rest after an extension, after a
retraction, before the first move; extending; retracting) and each chamber, the healthy windows
give a band: the chamber's window mean against a small linear model of what is not a pressure
sensor fault (a constant, the command, the rod speed; never the other chamber, whose bias would
then be named on this one). Only bands narrow enough to see a sensor fault are kept (the low side; the
high side carries the unknown load). A reading that leaves its band for :data:`PERSIST` windows
in a row (the least deviation over them beyond the healthy logs' own largest, with a margin) is a
pressure-sensor bias, sized by its mean deviation.

**Hold leak.** With the rod at rest the pump's flow *is* the leakage: the speed the loop needs at a
given ``ΔP = P1 − P2`` (the measured motor speed where a map gives ``aux_speed``, else the command)
follows a line in the healthy logs (the pump's own leakage ∝ ΔP). A speed above it, pushing
towards the high side, for :data:`HOLD_PERSIST` hold windows is a cross-port leak. Window by window a
hold's speed scatters; its mean over all of a log's holds (at least :data:`HOLD_MEAN_MIN` windows)
much less: at the end of a log, a mean excess above the healthy logs' bound (:attr:`HoldModel.mean_threshold`)
is a leak too, and where the flow balance in motion (:mod:`fdtde.sensors.flow`) finds a deficit, a
mean excess above the largest healthy log's (:attr:`HoldModel.mean_healthy_max`) tells a leak from a
volumetric loss (on the real rig's twins a 5 % leak gave 18-42 rpm, a 5 % volumetric loss −7-21, the
healthy logs −4-16). A leak's size is the excess speed as a share of the pump's full flow (``u_max``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fdtde.sensors.features import BAND_STATES, REST_STATES, STATE_REST_DOWN, STATE_REST_UP, Windows

#: windows a deviation must persist (the least of them is compared)
PERSIST = 3
#: hold windows a speed excess must persist
HOLD_PERSIST = 5
#: hold windows the mean excess needs before it is judged
HOLD_MEAN_MIN = 20
#: the thresholds are the healthy logs' largest persistent deviation times this
MARGIN = 1.4
#: the bound on a log's persistent deviation: at least the held-out mean plus this many standard deviations
SPREAD = 4.0
#: a band is kept only when its threshold is below this [Pa] (a wide band still sees a large bias)
MAX_BAND_PA = 1.5e6
#: a band wider than this [Pa] (the side that carries part of the load) gets WIDE_MARGIN more
NARROW_PA = 3.0e5
WIDE_MARGIN = 1.25
#: at rest, a window is "quiet" when the command is at most this share of the full speed
QUIET_SHARE = 0.0125
#: a band needs this many healthy windows, from at least two logs
MIN_WINDOWS = 20
#: regressor sets tried for a band (never the other chamber: a bias there would be named on this one)
REGRESSORS = ((), ("u",), ("v",), ("u", "v"))


def running_min(d: np.ndarray, mask: np.ndarray, k: int) -> np.ndarray:
    """The least of ``d`` over each run of ``k`` consecutive windows where ``mask`` holds (NaN elsewhere).

    Parameters
    ----------
    d : ndarray, shape (W,)
    mask : ndarray of bool, shape (W,)
    k : int

    Returns
    -------
    ndarray, shape (W,)
    """
    out = np.full(d.size, np.nan)
    if d.size < k:
        return out
    # the length of the run of True ending at each window: its index less that of the last False
    idx = np.arange(d.size)
    run = idx - np.maximum.accumulate(np.where(mask, -1, idx))
    win = d[: d.size - k + 1].copy()  # the least of each k consecutive values (k is a few windows)
    for j in range(1, k):
        np.minimum(win, d[j : d.size - k + 1 + j], out=win)
    ok = run[k - 1 :] >= k
    out[k - 1 :][ok] = win[ok]
    return out


def state_mask(w: Windows, state: int, quiet_command: float | None) -> np.ndarray:
    """The windows of ``state``; at rest, only those where the loop is quiet (``|u| <= quiet_command``:
    a rod that creeps under a position error is pressurized by the pump, not resting at charge).

    Parameters
    ----------
    w : Windows
    state : int
    quiet_command : float or None
        None: every window of the state.

    Returns
    -------
    ndarray of bool
    """
    m = w.state == state
    if quiet_command is not None and state in REST_STATES and "u" in w.mean:
        m = m & (np.abs(w.mean["u"]) <= quiet_command)
    return m


def _design(w: Windows, chamber: str, regs: tuple[str, ...]) -> np.ndarray:
    cols: list[np.ndarray] = [np.ones(len(w))]
    for r in regs:
        col = w.velocity if r == "v" else w.mean.get("u")
        cols.append(np.full(len(w), np.nan) if col is None else col)
    return np.column_stack(cols)


@dataclass(frozen=True)
class ChargeBand:
    """The healthy band of one chamber's pressure in one rod state.

    Attributes
    ----------
    state : int
        The rod state (:data:`fdtde.sensors.features.BAND_STATES`).
    signal : str
        ``p1`` or ``p2``.
    regressors : tuple of str
        What the level is modelled on beside a constant (``u``, ``v``).
    coef : tuple of float
        The model's coefficients (constant first).
    threshold_high, threshold_low : float
        A persistent deviation above ``+threshold_high`` or below ``−threshold_low`` [Pa] is a fault.
    windows, logs : int
        What the band rests on.
    quiet_command : float or None
        At rest, only windows with ``|u|`` at most this are in the band (:func:`state_mask`).
    """

    state: int
    signal: str
    regressors: tuple[str, ...]
    coef: tuple[float, ...]
    threshold_high: float
    threshold_low: float
    windows: int
    logs: int
    quiet_command: float | None = None

    def mask(self, w: Windows) -> np.ndarray:
        """The windows of ``w`` this band looks at."""
        return state_mask(w, self.state, self.quiet_command)

    def deviation(self, w: Windows) -> np.ndarray:
        """The chamber's window mean minus the band's model [Pa] (NaN where an input is missing)."""
        if self.signal not in w.mean:
            return np.full(len(w), np.nan)
        if "u" in self.regressors and "u" not in w.mean:
            return np.full(len(w), np.nan)
        return w.mean[self.signal] - _design(w, self.signal, self.regressors) @ np.asarray(self.coef)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "state": int(self.state),
            "signal": self.signal,
            "regressors": list(self.regressors),
            "coef": list(self.coef),
            "threshold_high": self.threshold_high,
            "threshold_low": self.threshold_low,
            "windows": self.windows,
            "logs": self.logs,
            "quiet_command": self.quiet_command,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ChargeBand":
        """From :meth:`to_dict`."""
        q = d.get("quiet_command")
        return cls(
            int(d["state"]),
            str(d["signal"]),
            tuple(d["regressors"]),
            tuple(float(c) for c in d["coef"]),
            float(d["threshold_high"]),
            float(d["threshold_low"]),
            int(d["windows"]),
            int(d["logs"]),
            None if q is None else float(q),
        )


def _extremes_by_log(d: list[np.ndarray], masks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The largest persistent deviation of each log above and below its band [Pa] (0 where it has no run of
    :data:`PERSIST` windows): the logs end to end, one window apart that no run crosses."""
    gap = np.full(1, np.nan)
    dd = np.concatenate([x for di in d for x in (di, gap)])
    mm = np.concatenate([x for mi in masks for x in (mi, np.zeros(1, bool))]) & np.isfinite(dd)
    starts = np.cumsum([0] + [di.size + 1 for di in d[:-1]])
    out = []
    for sign in (1.0, -1.0):
        r = running_min(sign * dd, mm, PERSIST)
        top = np.fmax.reduceat(r, starts) if r.size else np.empty(0)  # NaN only where a log has no run
        out.append(np.where(np.isfinite(top), top, 0.0))
    return out[0], out[1]


def bound_next(extremes: list[float]) -> float:
    """A bound on the next log's persistent deviation from the held-out logs' own: their largest, or
    their mean plus :data:`SPREAD` standard deviations where that is higher (few logs, a level that
    moves from log to log)."""
    if not extremes:
        return 0.0
    e = np.asarray(extremes, float)
    return float(max(e.max(), (e.mean() + SPREAD * e.std(ddof=1) if e.size > 2 else e.max()) / MARGIN))


def _held_out_extremes(
    logs: list[Windows], state: int, chamber: str, regs: tuple[str, ...], quiet: float | None
) -> tuple[float, float, tuple]:
    """Each log against the band fitted without it: the largest persistent deviations, and the coefficients
    fitted on every log (the band's thresholds are then checked on data their model did not see).

    The fits are least squares through the normal equations of each log's windows, summed (the fit
    without a log is the sum without its share), on columns scaled to unit RMS so that the sums stay
    well conditioned: one batch of small solves (one per left-out log) instead of a fit of every other
    log's windows.
    """
    masks = [state_mask(w, state, quiet) for w in logs]
    full = [_design(w, chamber, regs) for w in logs]
    X = [f[m] for f, m in zip(full, masks)]
    Y = [w.mean[chamber][m] for w, m in zip(logs, masks)]
    XA = np.concatenate(X)
    scale = np.sqrt(np.mean(XA * XA, axis=0))
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    G = [(x / scale).T @ (x / scale) for x in X]
    B = [(x / scale).T @ y for x, y in zip(X, Y)]
    g_all, b_all = np.sum(G, axis=0), np.sum(B, axis=0)
    coef_all = np.linalg.lstsq(g_all, b_all, rcond=None)[0] / scale
    total = sum(len(y) for y in Y)
    # every log left out at once: one batch of small solves (lstsq's cut-off of small singular values)
    keep = [i for i in range(len(logs)) if len(Y[i]) and total - len(Y[i]) >= MIN_WINDOWS // 2]
    if keep:
        gs = g_all - np.stack([G[i] for i in keep])
        bs = b_all - np.stack([B[i] for i in keep])
        coefs = np.einsum("lij,lj->li", np.linalg.pinv(gs, rcond=np.finfo(float).eps * gs.shape[-1]), bs) / scale
        d = [logs[i].mean[chamber] - full[i] @ c for i, c in zip(keep, coefs)]
        up, down = _extremes_by_log(d, [masks[i] for i in keep])
    else:
        up = down = np.empty(0)
    his, los = [float(v) for v in up], [float(v) for v in down]
    hi, lo = bound_next(his), bound_next(los)
    return hi, lo, tuple(float(c) for c in coef_all)


def fit_charge_bands(
    logs: list[Windows], *, max_band_pa: float = MAX_BAND_PA, quiet_command: float | None = None
) -> list[ChargeBand]:
    """The narrow bands of the healthy logs (module docstring).

    Each band's model is chosen, and its thresholds set, on held-out logs: every log is compared with
    the band fitted without it, and the thresholds are the largest persistent deviation so found
    times :data:`MARGIN`.

    Parameters
    ----------
    logs : list of Windows
        One per healthy log (after settling).
    max_band_pa : float
        Bands whose threshold would exceed this are dropped (the high side).
    quiet_command : float, optional
        At rest, only windows whose ``|u|`` is at most this (:func:`state_mask`).

    Returns
    -------
    list of ChargeBand
    """
    out = []
    logs = [w for w in logs if {"p1", "p2"} <= set(w.mean)]
    for state, chamber in itertools.product(BAND_STATES, ("p1", "p2")):
        counts = [int(np.count_nonzero(state_mask(w, state, quiet_command))) for w in logs]
        if sum(c > 0 for c in counts) < 3 or sum(counts) < MIN_WINDOWS:
            continue
        best: tuple[float, ChargeBand] | None = None
        for regs in REGRESSORS:
            if "u" in regs and not all("u" in w.mean for w in logs):
                continue
            hi, lo, coef = _held_out_extremes(logs, state, chamber, regs, quiet_command)
            band = ChargeBand(
                state,
                chamber,
                regs,
                coef,
                MARGIN * hi,
                MARGIN * lo,
                sum(counts),
                sum(c > 0 for c in counts),
                quiet_command,
            )
            worst = max(hi, lo)
            if best is None or worst < best[0]:
                best = (worst, band)
        if best is None:
            continue
        band = best[1]
        if max(band.threshold_high, band.threshold_low) > NARROW_PA:  # a wide band: for gross biases only
            band = replace(
                band, threshold_high=WIDE_MARGIN * band.threshold_high, threshold_low=WIDE_MARGIN * band.threshold_low
            )
        if max(band.threshold_high, band.threshold_low) <= max_band_pa:
            out.append(band)
    return out


@dataclass(frozen=True)
class HoldModel:
    """The speed a healthy hold needs at a given ΔP, and how far above it a leak shows.

    Attributes
    ----------
    speed : str
        The speed signal (``aux_speed`` where the map gives it, else ``u``).
    coef : tuple of float
        ``(c0, c1)``: speed = c0 + c1·ΔP [speed unit, per Pa].
    threshold : float
        A persistent excess above this [speed unit] is a cross-port leak.
    full_speed : float
        The pump's full speed (``u_max``): sizes are shares of it.
    windows, logs : int
        What the model rests on.
    p_ref : float
        The healthy logs' highest load pressure (99th percentile of ``|ΔP|`` over their windows) [Pa]: a
        leak is sized as its flow there (an orifice leak grows with ``√|ΔP|``), as a share of full flow.
    mean_threshold : float or None
        A mean excess over all of a log's hold windows (at least :data:`HOLD_MEAN_MIN`) above this
        [speed unit] is a cross-port leak (None: not fitted, too few logs with holds).
    mean_healthy_max : float or None
        The largest healthy log's mean excess: above it, a flow deficit in motion is a leak.
    """

    speed: str
    coef: tuple[float, float]
    threshold: float
    full_speed: float
    windows: int
    logs: int
    p_ref: float = 0.0
    mean_threshold: float | None = None
    mean_healthy_max: float | None = None

    def size(self, excess: np.ndarray, w: Windows) -> np.ndarray:
        """A speed excess as the leak's flow at :attr:`p_ref`, in % of the pump's full flow.

        Parameters
        ----------
        excess : ndarray
            :meth:`excess` of ``w``.
        w : Windows

        Returns
        -------
        ndarray
        """
        dp = np.abs(w.mean["p1"] - w.mean["p2"])
        scale = np.sqrt(self.p_ref / np.maximum(dp, 1e4)) if self.p_ref > 0 else 1.0
        return 100.0 * excess * scale / self.full_speed

    def line(self, w: Windows) -> np.ndarray:
        """The healthy line's speed at each window's ΔP, signed towards the high side (NaN where inputs are missing)."""
        if not {"p1", "p2"} <= set(w.mean):
            return np.full(len(w), np.nan)
        dp = w.mean["p1"] - w.mean["p2"]
        return (self.coef[0] + self.coef[1] * dp) * np.sign(dp)

    def excess(self, w: Windows) -> np.ndarray:
        """Speed above the healthy line, signed towards the high side (NaN where inputs are missing)."""
        if not {"p1", "p2", self.speed} <= set(w.mean):
            return np.full(len(w), np.nan)
        dp = w.mean["p1"] - w.mean["p2"]
        return (w.mean[self.speed] - (self.coef[0] + self.coef[1] * dp)) * np.sign(dp)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "speed": self.speed,
            "coef": list(self.coef),
            "threshold": self.threshold,
            "full_speed": self.full_speed,
            "windows": self.windows,
            "logs": self.logs,
            "p_ref": self.p_ref,
            "mean_threshold": self.mean_threshold,
            "mean_healthy_max": self.mean_healthy_max,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "HoldModel | None":
        """From :meth:`to_dict` (None stays None)."""
        if not d:
            return None
        c = d["coef"]
        return cls(
            str(d["speed"]),
            (float(c[0]), float(c[1])),
            float(d["threshold"]),
            float(d["full_speed"]),
            int(d["windows"]),
            int(d["logs"]),
            float(d.get("p_ref", 0.0)),
            None if d.get("mean_threshold") is None else float(d["mean_threshold"]),
            None if d.get("mean_healthy_max") is None else float(d["mean_healthy_max"]),
        )


HOLD_STATES = (STATE_REST_UP, STATE_REST_DOWN)
#: hold windows the loop is given to settle before the hold speed is judged (after the rest's own settling)
HOLD_SETTLE = 7


def hold_mask(w: Windows, carry: int = 0) -> tuple[np.ndarray, int]:
    """The hold windows the hold check judges: at rest after a move, :data:`HOLD_SETTLE` windows in.

    Parameters
    ----------
    w : Windows
    carry : int
        Hold windows in a row before ``w`` (a log pushed chunk by chunk).

    Returns
    -------
    ndarray of bool
        Per window.
    int
        The carry for the next windows.
    """
    hold = np.isin(w.state, HOLD_STATES)
    idx = np.arange(hold.size)
    last_false = np.maximum.accumulate(np.where(~hold, idx, -1))
    runs = np.where(last_false < 0, idx + 1 + carry, idx - last_false)
    out = hold & (runs > HOLD_SETTLE)
    return out, (int(runs[-1]) if hold.size and hold[-1] else (carry if not hold.size else 0))


def fit_hold(logs: list[Windows], *, full_speed: float) -> HoldModel | None:
    """The hold-speed line of the healthy logs (None: too few holds, or no speed and pressures).

    Parameters
    ----------
    logs : list of Windows
        One per healthy log.
    full_speed : float
        The pump's full speed (the plant's ``u_max``).

    Returns
    -------
    HoldModel or None
    """
    speed = "aux_speed" if all("aux_speed" in w.mean for w in logs) else "u"
    parts = [w.select(hold_mask(w)[0]) for w in logs if {"p1", "p2", speed} <= set(w.mean)]
    used = [p for p in parts if len(p)]
    if len(used) < 2 or sum(len(p) for p in used) < MIN_WINDOWS:
        return None
    every = Windows.concat(used)
    dp = every.mean["p1"] - every.mean["p2"]
    X = np.column_stack([np.ones(dp.size), dp])
    coef, *_ = np.linalg.lstsq(X, every.mean[speed], rcond=None)
    model = HoldModel(speed, (float(coef[0]), float(coef[1])), 0.0, float(full_speed), len(every), len(used))
    peaks, means = [], []
    for w in logs:
        e = model.excess(w)
        m = hold_mask(w)[0] & np.isfinite(e)
        r = running_min(e, m, HOLD_PERSIST)
        if np.isfinite(r).any():
            peaks.append(float(np.nanmax(r)))
        if m.sum() >= HOLD_MEAN_MIN:
            means.append(float(np.mean(e[m])))
    # a bound on the next log's, not only the largest seen (a log's own offset moves its holds)
    hi = bound_next(peaks)
    if hi <= 0:
        return None
    p_ref = float(np.quantile(np.abs(np.concatenate([w.mean["p1"] - w.mean["p2"] for w in logs])), 0.99))
    mean_thr = MARGIN * bound_next(means) if len(means) >= 3 else None
    mean_max = max(means) if len(means) >= 3 else None
    return HoldModel(
        speed, model.coef, MARGIN * hi, float(full_speed), len(every), len(used), p_ref, mean_thr, mean_max
    )


__all__ = ["ChargeBand", "HoldModel", "REST_STATES", "bound_next", "fit_charge_bands", "fit_hold", "running_min"]
