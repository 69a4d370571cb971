"""The operating envelope a calibration saw, and where a later log leaves it.

A threshold learned on healthy data holds where that data went: a log that moves faster,
accelerates harder or loads the cylinder more than any calibration run did can raise alarms the
healthy residual alone explains. The calibration therefore records, over its healthy samples
after settling, the range of speed ψ2, acceleration ψ3 and load pressure P_L (the
``ENVELOPE_QUANTILE`` and ``1 − ENVELOPE_QUANTILE`` quantiles, widened by ``MARGIN`` of the span, so
that a single spike does not define it), of the command ``u``, and how much of it was spent in two
*conditions* the ranges cannot see: the piston **at rest** (``|ψ2| < V_HOLD`` for ``HOLD_S`` or
longer) and **breaking away** (the ``BREAKAWAY_S`` after leaving rest: stiction, the valve's
overlap and the loop's reaction make the healthy residual largest there). A condition that
covered less than ``MIN_CONDITION`` of the calibration's samples was not seen; a later log's
samples in it are outside. ``detect`` reports the fraction of a log outside and marks each alarm
raised while the log is outside (within ``NEAR_S`` of the alarm's start) as *outside
calibration* — a separate count, never silently a leak. Only the motion (speed, acceleration,
the conditions) decides *outside*: the load pressure and command ranges are recorded for the
report, but a leak itself pushes them out (``MOTION``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from fdtde.estimation.residual import Residual

ENVELOPE_QUANTILE = 0.001
MARGIN = 0.05
#: an alarm counts as outside calibration when the log left the envelope this close to its start [s]
NEAR_S = 0.5
QUANTITIES = {"speed_m_s": "ψ2", "acceleration_m_s2": "ψ3", "load_pressure_pa": "P_L", "command_v": "u"}
#: the piston is at rest below this speed [m/s] held this long [s]; breaking away for this long after [s]
V_HOLD = 5e-4
HOLD_S = 0.3
BREAKAWAY_S = 0.5
#: a condition covering less than this share of the calibration's samples was not seen
MIN_CONDITION = 0.002
CONDITIONS = ("at_rest", "breakaway")
#: the quantities a log is judged outside on: the motion the reference asks for. The load pressure
#: and the command are recorded but not judged: a leak itself moves them (more flow for the same
#: motion), so an alarm where they leave the calibrated range is what a fault looks like.
MOTION = ("speed_m_s", "acceleration_m_s2")


Bounds = tuple[float, float]


@dataclass(frozen=True)
class Envelope:
    """The operating envelope a calibration saw (see the module docstring).

    Attributes
    ----------
    speed_m_s, acceleration_m_s2, load_pressure_pa, command_v : tuple of float, optional
        Low and high bound of each quantity (None: the records did not have it).
    conditions : dict of str to float
        Share of the calibration's samples at rest and breaking away.
    profiles : tuple of str
        The reference profiles the healthy logs followed, where their metadata said.
    """

    speed_m_s: Bounds | None = None
    acceleration_m_s2: Bounds | None = None
    load_pressure_pa: Bounds | None = None
    command_v: Bounds | None = None
    conditions: dict[str, float] = field(default_factory=dict)
    profiles: tuple[str, ...] = ()

    def bounds(self) -> dict[str, Bounds]:
        """The quantities that have bounds, in :data:`QUANTITIES` order.

        Returns
        -------
        dict of str to tuple of float
        """
        return {k: b for k in QUANTITIES if (b := getattr(self, k)) is not None}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the bounds present as ``[low, high]``, ``conditions``, ``profiles``."""
        out: dict[str, Any] = {k: [float(b[0]), float(b[1])] for k, b in self.bounds().items()}
        out["conditions"] = dict(self.conditions)
        if self.profiles:
            out["profiles"] = list(self.profiles)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> Envelope | None:
        """The envelope of a calibration file (None: the file has none).

        Parameters
        ----------
        d : dict or None

        Returns
        -------
        Envelope or None
        """
        if not d:
            return None
        kw: dict[str, Any] = {k: (float(d[k][0]), float(d[k][1])) for k in QUANTITIES if d.get(k) is not None}
        return cls(**kw, conditions=dict(d.get("conditions") or {}), profiles=tuple(d.get("profiles") or ()))


def envelope_columns(res: "Residual") -> dict[str, np.ndarray]:
    """The quantities the envelope bounds, per sample (:data:`QUANTITIES`; NaN where the record lacks one).

    Parameters
    ----------
    res : Residual
        A record.

    Returns
    -------
    dict of str to ndarray
    """
    nan = np.full(res.time.shape, np.nan)
    return {
        "speed_m_s": res.psi[:, 1],
        "acceleration_m_s2": res.psi[:, 2],
        "load_pressure_pa": res.p_l if res.p_l is not None else nan,
        "command_v": res.u if res.u is not None else nan,
    }


@dataclass
class ConditionedResidual(Residual):
    """A chunk of a record with its operating conditions, computed with the record's earlier chunks.

    What a detection stream (:class:`fdtde.detect.stream.DetectionStream`) and the calibration's
    healthy records (:class:`fdtde.calibration.healthy.HealthyLog`) hand to the detectors: the
    estimation layer's :class:`~fdtde.estimation.residual.Residual` and, beside it, ``cond``
    (:func:`conditions_chunk` continued from the chunks before).

    Attributes
    ----------
    cond : dict of str to ndarray of bool
        ``at_rest`` and ``breakaway`` per sample.
    """

    cond: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def of(cls, res: Residual, state: ConditionState) -> ConditionedResidual:
        """``res`` with its conditions, continuing the record's ``state`` (updated).

        Parameters
        ----------
        res : Residual
            The record's next chunk.
        state : ConditionState
            ``ConditionState()`` for a record's first chunk, then the same object.

        Returns
        -------
        ConditionedResidual
            Sharing ``res``'s arrays (no copy).
        """
        if isinstance(res, ConditionedResidual):
            return res
        base = {f.name: getattr(res, f.name) for f in fields(Residual)}
        return cls(**base, cond=conditions_chunk(res.time, res.psi[:, 1], state))


def conditions(res: Residual) -> dict[str, np.ndarray]:
    """Per sample: the piston at rest, and breaking away from rest (see the module docstring).

    A chunk of a longer record (a :class:`ConditionedResidual`) carries its conditions, computed
    with the record's earlier chunks; a record in one piece has them computed here.

    Parameters
    ----------
    res : Residual
        A record.

    Returns
    -------
    dict of str to ndarray of bool
        ``at_rest`` and ``breakaway``.
    """
    if isinstance(res, ConditionedResidual):
        return res.cond
    return conditions_chunk(res.time, res.psi[:, 1], ConditionState())


@dataclass
class ConditionState:
    """What :func:`conditions_chunk` carries between chunks of a record.

    Attributes
    ----------
    slow_since : float
        Start time of the slow stretch the last sample is in [s] (NaN: the last sample was not slow).
    rest_at : float
        Time of the last sample at rest [s] (−inf: none yet).
    """

    slow_since: float = float("nan")
    rest_at: float = -float("inf")


def conditions_chunk(t: np.ndarray, v: np.ndarray, state: ConditionState) -> dict[str, np.ndarray]:
    """:func:`conditions` of the next chunk of a record, continuing from ``state`` (updated).

    Parameters
    ----------
    t, v : ndarray, shape (T,)
        Times [s] and speed ψ2 [m/s] of the chunk.
    state : ConditionState
        ``ConditionState()`` for a record's first chunk, then the same object.

    Returns
    -------
    dict of str to ndarray of bool
        ``at_rest`` and ``breakaway``.
    """
    T = t.size
    slow = np.abs(v) < V_HOLD
    idx = np.arange(T)
    # start of the current slow stretch, per sample (before the chunk's first fast sample: the
    # stretch the previous chunk ended in, if it ended slow)
    start = np.maximum.accumulate(np.where(~slow, idx + 1, 0))
    t_start = t[np.minimum(start, T - 1)] if T else t
    if T and not np.isnan(state.slow_since):
        t_start = np.where(start == 0, state.slow_since, t_start)
    at_rest = slow & (t - t_start >= HOLD_S - 1e-9)
    last = np.maximum.accumulate(np.where(at_rest, idx, -1))
    t_last = np.where(last >= 0, t[np.maximum(last, 0)] if T else t, state.rest_at)
    since = t - t_last
    breakaway = ~at_rest & (since <= BREAKAWAY_S + 1e-9)
    if T:
        state.slow_since = float(t_start[-1]) if slow[-1] else float("nan")
        state.rest_at = float(t_last[-1])
    return {"at_rest": at_rest, "breakaway": breakaway}


def unseen_conditions(envelope: Envelope) -> list[str]:
    """Conditions the calibration covered less than :data:`MIN_CONDITION` of.

    Parameters
    ----------
    envelope : Envelope
        From :func:`fdtde.calibration.envelope.learn_envelope`.

    Returns
    -------
    list of str
    """
    return [c for c, f in envelope.conditions.items() if f < MIN_CONDITION]


def outside(res: "Residual", envelope: Envelope) -> np.ndarray:
    """Per sample: True where the record is outside the envelope in any quantity it has.

    Parameters
    ----------
    res : Residual
        A record.
    envelope : Envelope
        From :func:`fdtde.calibration.envelope.learn_envelope`.

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    cols = envelope_columns(res)
    mask = np.zeros(res.time.shape, dtype=bool)
    for key, (lo, hi) in envelope.bounds().items():
        v = cols.get(key) if key in MOTION else None
        if v is not None:
            mask |= np.isfinite(v) & ((v < lo) | (v > hi))
    unseen = unseen_conditions(envelope)
    if unseen:
        cond = conditions(res)
        for c in unseen:
            mask |= cond[c]
    return mask
