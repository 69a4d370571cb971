"""Detector interface and alarm events shared by every detector."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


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


def events(time: np.ndarray, active: np.ndarray) -> Alarms:
    """Alarm events from a boolean alarm signal: the samples where it turns on."""
    active = np.asarray(active, dtype=bool)
    rising = active.copy()
    rising[1:] &= ~active[:-1]
    return Alarms(times=np.asarray(time)[rising], active=active)


class Detector(ABC):
    """A detector reads a residual and raises alarms; its settings come from calibration."""

    name: str = "detector"

    @abstractmethod
    def alarms(self, time: np.ndarray, residual: np.ndarray) -> Alarms:
        """Alarm events for one residual record."""
