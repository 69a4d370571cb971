"""Detector interface and alarm events shared by every detector.

A detector turns a residual record into a :class:`Score`: a scalar statistic ``z(t)``
and, where the detector estimates one, the fault size with its standard deviation
(the leakage detector's Ĉ_t ± σ). Its alarm rule is ``z > h`` held off during the
estimator's start-up (:data:`~fdtde.estimation.residual.SETTLE_S`), with alarm events
merged when they re-arm within :data:`REARM_S`. ``fit`` learns what the detector
needs from healthy records only (a reference level, a bias); the threshold ``h`` is
set separately by calibration (:mod:`fdtde.calibration.result`), so every detector
is calibrated the same way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

import numba as nb
import numpy as np

from fdtde.detect.records import HealthyRecords
from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual

#: an alarm that turns on again within this time of turning off continues the same event [s]
REARM_S = 1.0


@dataclass(frozen=True)
class Alarms:
    """Alarm events of one run.

    Attributes
    ----------
    times : ndarray
        Start time of each alarm event [s] (a rising edge of the alarm signal).
    active : ndarray of bool, optional
        The alarm signal, one value per sample (None when the series were not kept).
    """

    times: np.ndarray
    active: np.ndarray | None

    @property
    def first(self) -> float | None:
        """Time of the first alarm, or None."""
        return float(self.times[0]) if self.times.size else None

    def delay(self, onset: float) -> float | None:
        """First alarm at or after ``onset`` minus ``onset`` (docs/detection.md), or None (a miss)."""
        after = self.times[self.times >= onset]
        return float(after[0] - onset) if after.size else None

    def before(self, onset: float) -> int:
        """Number of alarm events that start before ``onset`` (false alarms)."""
        return int(np.count_nonzero(self.times < onset))


class EventTracker:
    """Alarm events of a record whose alarm signal arrives in chunks.

    An event starts where the alarm turns on, unless it was off for less than ``rearm_s``
    since the last active sample before (then it is the same event: a statistic hovering at its
    threshold raises one alarm, not dozens); the last active sample is carried across chunks.

    Parameters
    ----------
    rearm_s : float
        Minimum quiet time between two events [s].
    """

    def __init__(self, rearm_s: float = 0.0) -> None:
        self.rearm_s = float(rearm_s)
        self.starts: list[float] = []
        # carried across chunks: the last sample's alarm, whether any sample was active, the last active time
        self._carry = np.zeros(3)

    def push(self, time: np.ndarray, active: np.ndarray) -> int:
        """Take the next chunk of the alarm signal.

        Parameters
        ----------
        time : ndarray, shape (T,)
            The chunk's sample times [s].
        active : ndarray of bool, shape (T,)
            The chunk's alarm signal.

        Returns
        -------
        int
            Events that started in the chunk (appended to :attr:`starts`).
        """
        time = np.ascontiguousarray(time, dtype=np.float64)
        active = np.ascontiguousarray(active, dtype=np.bool_)
        if time.shape != active.shape or time.ndim != 1:  # the compiled pass reads both sample by sample
            raise ValueError(f"an alarm signal of shape {active.shape} for times of shape {time.shape}")
        if not time.size:
            return 0
        found = _event_starts(time, active, self.rearm_s, self._carry)
        self.starts.extend(found.tolist())
        return int(found.size)


@nb.njit(cache=True, nogil=True)
def _event_starts(
    time: np.ndarray, active: np.ndarray, rearm_s: float, carry: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    # one pass in compiled code: a sweep asks for every run's events at several thresholds, and the
    # array operations around a Python loop over the starts were ~1 ms of a run's 18
    out = np.empty(time.size)
    k = 0
    prev, seen, last = carry[0] != 0.0, carry[1] != 0.0, carry[2]
    for i in range(time.size):
        a = active[i]
        if a and not prev and (not seen or rearm_s <= 0.0 or time[i] - last >= rearm_s):
            out[k] = time[i]
            k += 1
        if a:
            seen = True
            last = time[i]
        prev = a
    carry[0] = 1.0 if prev else 0.0
    carry[1] = 1.0 if seen else 0.0
    carry[2] = last
    return out[:k]


def events(time: np.ndarray, active: np.ndarray, rearm_s: float = 0.0) -> Alarms:
    """Alarm events from a boolean alarm signal (a record of one chunk of :class:`EventTracker`).

    Parameters
    ----------
    time : ndarray, shape (T,)
        Sample times [s].
    active : ndarray of bool, shape (T,)
        The alarm signal.
    rearm_s : float
        Minimum quiet time between two events [s].

    Returns
    -------
    Alarms
    """
    active = np.asarray(active, dtype=bool)
    tracker = EventTracker(rearm_s)
    tracker.push(time, active)
    return Alarms(times=np.asarray(tracker.starts, dtype=float), active=active)


@dataclass(frozen=True)
class Score:
    """What a detector makes of one residual record.

    Attributes
    ----------
    statistic : ndarray, shape (T,)
        The detection statistic ``z``, one value per sample.
    size : ndarray, shape (T,), optional
        Estimated fault size (Ĉ_t [m³/(s·Pa½)] for the leakage detector), when the detector has one.
    size_std : ndarray, shape (T,), optional
        Standard deviation of ``size``.
    """

    statistic: np.ndarray
    size: np.ndarray | None = None
    size_std: np.ndarray | None = None


class Detector(ABC):
    """A residual-to-statistic transform with an alarm rule ``z > threshold``.

    Subclasses implement :meth:`statistic` (or :meth:`score` when they estimate a
    fault size too), and :meth:`fit` and :meth:`params` when they learn from
    healthy data. Every parameter is an explicit keyword argument of ``__init__``,
    and ``type(d)(**d.params())`` rebuilds a fitted detector.
    """

    name: str = "detector"
    #: a CUSUM's reset level: the last time before an alarm its statistic sat there estimates the
    #: fault's onset (Page's change-time estimate); None for a statistic without one
    resets_at: float | None = None

    def fit(self, healthy: "Sequence[Residual] | HealthyRecords", *, settle_s: float = SETTLE_S) -> "Detector":
        """Learn reference levels from healthy records (default: nothing to learn).

        Parameters
        ----------
        healthy : sequence of Residual or HealthyRecords
            EquationResiduals of healthy runs, or records read chunk by chunk
            (:class:`~fdtde.detect.records.HealthyRecords`: a fit may read them more than once).
        settle_s : float
            Samples before this time [s] are ignored.

        Returns
        -------
        Detector
            ``self``, fitted.
        """
        return self

    @abstractmethod
    def statistic(self, res: "Residual") -> np.ndarray:
        """The detection statistic ``z`` of one record, one value per sample."""

    def score(self, res: "Residual") -> Score:
        """Statistic and, where the detector estimates one, the fault size of one record.

        The record is one chunk: ``score_chunk(res, start())``.

        Parameters
        ----------
        res : Residual
            One residual record.

        Returns
        -------
        Score
        """
        return self.score_chunk(res, self.start())

    def start(self) -> dict[str, Any]:
        """The state of a record's first chunk (see :meth:`score_chunk`): empty by default."""
        return {}

    def score_chunk(self, res: "Residual", state: dict[str, Any]) -> Score:
        """:meth:`score` of the next chunk of a record, continuing from ``state`` (updated in place).

        A record cut into chunks anywhere scores, chunk after chunk, exactly as the whole record
        does (bit for bit; tests/test_stream.py). The default is a memoryless statistic;
        detectors with memory (a CUSUM, a filter, a moving average) carry it in ``state``.

        Parameters
        ----------
        res : Residual
            The chunk.
        state : dict
            :meth:`start` for a record's first chunk, then the same object.

        Returns
        -------
        Score
        """
        return Score(statistic=self.statistic(res))

    def params(self) -> dict[str, Any]:
        """Settings and fitted values, for calibration files (keyword arguments of ``__init__``)."""
        return {}

    def alarms(
        self, time: np.ndarray, z: np.ndarray, threshold: float, *, settle_s: float = SETTLE_S, rearm_s: float = REARM_S
    ) -> Alarms:
        """The alarm rule: events while ``z > threshold``, none before ``settle_s``.

        Parameters
        ----------
        time : ndarray, shape (T,)
            Sample times [s].
        z : ndarray, shape (T,)
            The statistic (:meth:`statistic`).
        threshold : float
            The calibrated threshold μ.
        settle_s : float
            No alarm before this time [s].
        rearm_s : float
            Events closer than this are one event [s].

        Returns
        -------
        Alarms
        """
        time = np.asarray(time)
        return events(time, (np.asarray(z) > threshold) & (time >= settle_s), rearm_s)
