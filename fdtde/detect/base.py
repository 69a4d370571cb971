"""Detector interface and alarm events shared by every detector.

A detector turns a residual record into a scalar statistic ``z(t)`` (``statistic``)
and alarms while ``z > h``. ``fit`` learns what it needs from healthy records only
(a reference level, a bias); the threshold ``h`` is set separately by calibration
(:mod:`fdtde.detect.calibration`), so every detector is calibrated the same way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.residual import Residual


@dataclass(frozen=True)
class Alarms:
    """Alarm events of one run.

    Attributes
    ----------
    times : ndarray
        Start time of each alarm event [s] (a rising edge of the alarm signal).
    active : ndarray of bool
        The alarm signal, one value per sample.
    """

    times: np.ndarray
    active: np.ndarray

    @property
    def first(self) -> float | None:
        """Time of the first alarm, or None."""
        return float(self.times[0]) if self.times.size else None

    def delay(self, onset: float) -> float | None:
        """First alarm at or after ``onset`` minus ``onset`` (design.md §9), or None (a miss)."""
        after = self.times[self.times >= onset]
        return float(after[0] - onset) if after.size else None

    def before(self, onset: float) -> int:
        """Number of alarm events that start before ``onset`` (false alarms)."""
        return int(np.count_nonzero(self.times < onset))


#: an alarm that turns on again within this time of turning off continues the same event [s]
REARM_S = 1.0


def events(time: np.ndarray, active: np.ndarray, rearm_s: float = 0.0) -> Alarms:
    """Alarm events from a boolean alarm signal.

    An event starts where the alarm turns on, unless it was off for less than
    ``rearm_s`` since the previous event's last active sample (then it is the same
    event: a statistic hovering at its threshold raises one alarm, not dozens).
    """
    active = np.asarray(active, dtype=bool)
    time = np.asarray(time)
    rising = active.copy()
    rising[1:] &= ~active[:-1]
    starts = np.flatnonzero(rising)
    if rearm_s > 0 and starts.size > 1:
        falling = np.flatnonzero(active & ~np.append(active[1:], False))  # last active sample
        keep = [starts[0]]
        for s in starts[1:]:
            prev_end = falling[falling < s][-1]
            if time[s] - time[prev_end] >= rearm_s:
                keep.append(s)
        starts = np.asarray(keep)
    return Alarms(times=time[starts], active=active)


def threshold_alarms(time: np.ndarray, z: np.ndarray, threshold: float, *, settle_s: float = 1.0,
                     rearm_s: float = REARM_S) -> Alarms:
    """Alarm events of a statistic ``z`` against ``threshold``, none before ``settle_s``."""
    time = np.asarray(time)
    return events(time, (np.asarray(z) > threshold) & (time >= settle_s), rearm_s)


class Detector(ABC):
    """A residual-to-statistic transform; alarms while the statistic exceeds a threshold."""

    name: str = "detector"

    def fit(self, healthy: Sequence["Residual"], *, settle_s: float = 1.0) -> None:
        """Learn reference levels from healthy records (default: nothing to learn)."""

    @abstractmethod
    def statistic(self, res: "Residual") -> np.ndarray:
        """The detection statistic ``z`` of one record, one value per sample."""

    def params(self) -> dict[str, Any]:
        """Settings and fitted values, for calibration files."""
        return {}

    def alarms(self, res: "Residual", threshold: float, *, settle_s: float = 1.0,
               rearm_s: float = REARM_S) -> Alarms:
        """Alarm events of one record against ``threshold``, none before ``settle_s``."""
        return threshold_alarms(res.time, self.statistic(res), threshold, settle_s=settle_s, rearm_s=rearm_s)
