"""The pump circuit's flow balance in motion: the rod speed the pump's speed explains, log by log.

In a pump-controlled circuit the rod moves because the pump delivers flow: over the windows where
the rod is in steady motion, the rod speed follows

    v ≈ a·ω + b·ΔP + c·Ṗ1 + d·Ṗ2

with ``ω`` the pump's speed (the measured motor speed where a map gives ``aux_speed``, else the
command), ``b·ΔP`` the pump's own leakage and ``c, d`` the oil's compressibility. Within a log the
fit leaves a large share unexplained window by window (the rig-filtered speed lags; the design notes
measured 23 % RMS on the real rig), but the *ratio* of the rod speed to the model's over a whole log
(``k = Σ v·v̂ / Σ v̂²``, a least-squares gain) is steady from healthy log to healthy log: on the
real rig's 20 runs, left out one at a time, ``k`` spread 1.5 %.

A pump that has lost part of its volumetric efficiency moves the rod less for the same speed:
``k ≈ 1 − loss``. The check is judged once a log has :data:`MIN_MOTION` steady-motion windows and
at its end (a wear fault is a change from log to log, and a log's early windows have seen only part
of its cycle); its threshold is the healthy logs' own spread of ``k``, each log judged against the
model fitted without it. A cross-port leak lowers ``k`` too; it is told apart at the holds
(:mod:`fdtde.sensors.pump`), so a flow deficit is named a volumetric loss only where the hold check
saw no leak.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fdtde.sensors.features import STATE_MOVE_DOWN, STATE_MOVE_UP, Windows
from fdtde.sensors.pump import MARGIN, bound_next

#: steady-motion windows a log needs before its flow balance is judged
MIN_MOTION = 30
#: healthy logs the check needs (each judged against the fit without it)
MIN_LOGS = 4
#: the regressors beside the speed
TERMS = ("speed", "dP", "dP1/dt", "dP2/dt")


def flow_terms(
    w: Windows, speed: str, prev: tuple[float, float, float] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flow balance's regressors, the rod speed and the steady-motion mask of each window.

    Parameters
    ----------
    w : Windows
    speed : str
        The speed signal.
    prev : (t_end, p1, p2), optional
        The window before ``w`` (a log pushed chunk by chunk); without it the first window has no
        pressure rate and is left out.

    Returns
    -------
    X : ndarray, shape (W, 4)
    v : ndarray, shape (W,)
    motion : ndarray of bool, shape (W,)
    """
    n = len(w)
    if not n or not {"p1", "p2", speed} <= set(w.mean):
        return np.full((n, len(TERMS)), np.nan), np.full(n, np.nan), np.zeros(n, bool)
    t, p1, p2 = w.t_end, w.mean["p1"], w.mean["p2"]
    t0, a0, b0 = prev if prev is not None else (np.nan, np.nan, np.nan)
    tt = np.concatenate([[t0], t])
    dt = np.diff(tt)
    r1 = np.diff(np.concatenate([[a0], p1])) / dt
    r2 = np.diff(np.concatenate([[b0], p2])) / dt
    X = np.column_stack([w.mean[speed], p1 - p2, r1, r2])
    motion = np.isin(w.state, (STATE_MOVE_UP, STATE_MOVE_DOWN)) & np.isfinite(w.velocity) & np.isfinite(X).all(axis=1)
    return X, w.velocity, motion


@dataclass(frozen=True)
class FlowModel:
    """The healthy flow balance and how far a log's gain ``k`` may fall below 1.

    Attributes
    ----------
    speed : str
        The speed signal (``aux_speed`` where the map gives it, else ``u``).
    coef : tuple of float
        The coefficients of :data:`TERMS`.
    threshold : float
        A log whose ``k`` is below ``1 − threshold`` has lost volumetric efficiency.
    spread : float
        The healthy logs' standard deviation of ``k`` (held out).
    logs, windows : int
        What the model rests on.
    """

    speed: str
    coef: tuple[float, ...]
    threshold: float
    spread: float
    logs: int
    windows: int

    def predict(self, X: np.ndarray) -> np.ndarray:
        """The rod speed the flow balance expects [m/s]."""
        return X @ np.asarray(self.coef)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "speed": self.speed,
            "coef": list(self.coef),
            "threshold": self.threshold,
            "spread": self.spread,
            "logs": self.logs,
            "windows": self.windows,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "FlowModel | None":
        """From :meth:`to_dict` (None stays None)."""
        if not d:
            return None
        return cls(
            str(d["speed"]),
            tuple(float(c) for c in d["coef"]),
            float(d["threshold"]),
            float(d["spread"]),
            int(d["logs"]),
            int(d["windows"]),
        )


def gain(v: np.ndarray, vhat: np.ndarray) -> float:
    """The least-squares gain ``Σ v·v̂ / Σ v̂²``.

    Parameters
    ----------
    v : ndarray
        Measured rod speeds [m/s].
    vhat : ndarray
        What the flow balance expects at the same windows [m/s].

    Returns
    -------
    float
        NaN without motion.
    """
    den = float(vhat @ vhat)
    return float(v @ vhat) / den if den > 0 else float("nan")


def fit_flow(logs: list[Windows]) -> FlowModel | None:
    """The flow balance of the healthy logs, its threshold from each log held out (module docstring).

    Parameters
    ----------
    logs : list of Windows
        One per healthy log (after settling).

    Returns
    -------
    FlowModel or None
        None: fewer than :data:`MIN_LOGS` logs with :data:`MIN_MOTION` steady-motion windows, speed
        and pressures.
    """
    speed = "aux_speed" if logs and all("aux_speed" in w.mean for w in logs) else "u"
    parts = []
    for w in logs:
        X, v, m = flow_terms(w, speed)
        if m.sum() >= MIN_MOTION:
            parts.append((X[m], v[m]))
    if len(parts) < MIN_LOGS:
        return None
    XA = np.concatenate([p[0] for p in parts])
    vA = np.concatenate([p[1] for p in parts])
    coef, *_ = np.linalg.lstsq(XA, vA, rcond=None)
    ks = []
    for i, (X, v) in enumerate(parts):
        keep = np.concatenate([np.full(len(p[1]), j != i) for j, p in enumerate(parts)])
        c, *_ = np.linalg.lstsq(XA[keep], vA[keep], rcond=None)
        ks.append(gain(v, X @ c))
    k = np.asarray(ks)
    if not np.isfinite(k).all():
        return None
    # the threshold: a bound on the next log's deficit 1 − k, as for the charge bands and the hold line
    bound = bound_next([float(d) for d in 1.0 - k])
    return FlowModel(
        speed, tuple(float(c) for c in coef), MARGIN * max(bound, 0.0), float(k.std(ddof=1)), len(parts), len(vA)
    )


class FlowBalance:
    """A log's flow-balance gain, accumulated window by window (carried across chunks).

    Parameters
    ----------
    model : FlowModel
    """

    def __init__(self, model: FlowModel) -> None:
        self.model = model
        self._prev: tuple[float, float, float] | None = None
        self._vv = 0.0
        self._hh = 0.0
        self.windows = 0
        self.t_last = float("nan")

    def push(self, w: Windows, live: np.ndarray) -> None:
        """Add the windows of ``w`` where ``live`` holds.

        Parameters
        ----------
        w : Windows
        live : ndarray of bool
        """
        if not len(w):
            return
        X, v, m = flow_terms(w, self.model.speed, self._prev)
        if {"p1", "p2"} <= set(w.mean):
            self._prev = (float(w.t_end[-1]), float(w.mean["p1"][-1]), float(w.mean["p2"][-1]))
        m = m & live
        if m.any():
            vh = self.model.predict(X[m])
            self._vv += float(v[m] @ vh)
            self._hh += float(vh @ vh)
            self.windows += int(m.sum())
            self.t_last = float(w.t_end[m][-1])

    @property
    def k(self) -> float:
        """The log's gain so far (NaN before :data:`MIN_MOTION` motion windows)."""
        if self.windows < MIN_MOTION or self._hh <= 0:
            return float("nan")
        return self._vv / self._hh

    def deficit(self) -> float | None:
        """The flow the pump fails to deliver, as a share (``1 − k``), when beyond the threshold; else None."""
        k = self.k
        if np.isfinite(k) and 1.0 - k > self.model.threshold:
            return 1.0 - k
        return None


__all__ = ["FlowBalance", "FlowModel", "MIN_MOTION", "fit_flow", "flow_terms", "gain"]
