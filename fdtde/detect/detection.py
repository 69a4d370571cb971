"""One detection path: residual → detector score → alarms → :class:`Detection`.

``fdtde detect``, the nightly pipeline and the sweep workers all call :func:`evaluate`
(through :meth:`fdtde.detect.calibration.Calibration.evaluate` where a log is read);
the sweep passes the score it already computed so that one filter run serves many
thresholds. Metric definitions (docs/detection.md): the detection delay is the first
alarm at or after the fault onset minus the onset, a run without one is a miss; alarm
events before the onset are false alarms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from fdtde.detect.base import Alarms, Detector, Score
from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual

#: Ĉ_t of a log is summarized as its mean over this final stretch [s]
SIZE_WINDOW_S = 5.0


@dataclass(frozen=True)
class Detection:
    """Alarms of one record against a threshold, with the statistic and fault size behind them.

    Attributes
    ----------
    detector : str
        Detector name.
    mu : float
        Threshold the statistic was compared with.
    settle_s : float
        No alarm before this time [s].
    time : ndarray, shape (T,)
        Sample times [s].
    statistic : ndarray, shape (T,)
        The detector's statistic.
    alarm_events : Alarms
        Alarm events and the alarm signal.
    size, size_std : ndarray, shape (T,), optional
        Estimated leak size Ĉ_t and its standard deviation [m³/(s·Pa½)], when estimated.
    onset_s : float, optional
        Ground-truth fault onset [s] of a simulated faulty log.
    fault : dict, optional
        Ground-truth fault of the log's metadata.
    healthy_in_metadata : bool, optional
        What the log's metadata says.
    input : str, optional
        The log's path.
    outside_envelope : ndarray of bool, shape (T,), optional
        Where the record left the calibration's operating envelope (:mod:`fdtde.detect.envelope`).
    """

    detector: str
    mu: float
    settle_s: float
    time: np.ndarray
    statistic: np.ndarray
    alarm_events: Alarms
    size: np.ndarray | None = None
    size_std: np.ndarray | None = None
    onset_s: float | None = None
    fault: dict[str, Any] | None = None
    healthy_in_metadata: bool | None = None
    input: str | None = None
    outside_envelope: np.ndarray | None = None

    @property
    def alarm(self) -> bool:
        """True when at least one alarm event was raised."""
        return bool(self.alarm_events.times.size)

    @property
    def alarms(self) -> int:
        """Number of alarm events."""
        return int(self.alarm_events.times.size)

    @property
    def first_alarm_s(self) -> float | None:
        """Time of the first alarm [s], or None."""
        return self.alarm_events.first

    @property
    def detection_delay_s(self) -> float | None:
        """First alarm at or after the known onset minus the onset [s]; None without onset or alarm."""
        return None if self.onset_s is None else self.alarm_events.delay(self.onset_s)

    @property
    def alarms_before_onset(self) -> int | None:
        """False alarms: events before the known onset; None without ground truth."""
        return None if self.onset_s is None else self.alarm_events.before(self.onset_s)

    @property
    def alarm_outside_calibration(self) -> np.ndarray:
        """Per alarm event: raised while the record was outside the calibration's envelope."""
        from fdtde.detect.envelope import alarms_outside
        if self.outside_envelope is None:
            return np.zeros(self.alarms, dtype=bool)
        return alarms_outside(self.time, self.alarm_events.times, self.outside_envelope)

    @property
    def peak_statistic(self) -> float:
        """Largest statistic after the onset (or after settling when there is none)."""
        after = self.time >= (self.onset_s if self.onset_s is not None else self.settle_s)
        return float(np.max(self.statistic[after])) if after.any() else 0.0

    @property
    def peak_over_mu(self) -> float:
        """:attr:`peak_statistic` in units of μ."""
        return self.peak_statistic / self.mu

    @property
    def ct_hat(self) -> float | None:
        """Final leak-size estimate Ĉ_t [m³/(s·Pa½)], or None when not estimated."""
        return None if self.size is None else float(self.size[-1])

    @property
    def ct_hat_std(self) -> float | None:
        """Standard deviation of :attr:`ct_hat`."""
        return None if self.size_std is None else float(self.size_std[-1])

    def size_summary(self, window_s: float = SIZE_WINDOW_S) -> tuple[float, float] | None:
        """Mean Ĉ_t and mean σ over the last ``window_s`` of the record, or None."""
        if self.size is None or self.size_std is None:
            return None
        late = self.time >= self.time[-1] - window_s
        return float(np.mean(self.size[late])), float(np.mean(self.size_std[late]))

    def level(self, q: float = 0.95) -> float:
        """The ``q``-quantile of the statistic after settling, in units of μ (a drift indicator)."""
        z = self.statistic[self.time >= self.settle_s]
        return float(np.quantile(z, q) / self.mu) if z.size else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``fdtde detect --json`` prints)."""
        return {"input": self.input, "detector": self.detector, "alarm": self.alarm,
                "first_alarm_s": self.first_alarm_s, "ct_hat": self.ct_hat, "ct_hat_std": self.ct_hat_std,
                "detection_delay_s": self.detection_delay_s,
                "alarm_times_s": [float(t) for t in self.alarm_events.times], "alarms": self.alarms,
                "alarms_before_onset": self.alarms_before_onset, "mu": self.mu,
                "peak_statistic": self.peak_statistic, "peak_over_mu": self.peak_over_mu,
                "fault": self.fault, "healthy_in_metadata": self.healthy_in_metadata,
                "samples": int(self.time.size),
                "outside_envelope_fraction": (None if self.outside_envelope is None
                                              else float(self.outside_envelope.mean())),
                "alarms_outside_calibration": int(np.count_nonzero(self.alarm_outside_calibration))}

    def to_dataframe(self) -> pd.DataFrame:
        """Columns ``t, statistic, alarm`` (and ``ct_hat, ct_hat_std`` when estimated)."""
        d = {"t": self.time, "statistic": self.statistic, "alarm": self.alarm_events.active}
        if self.size is not None:
            d.update(ct_hat=self.size, ct_hat_std=self.size_std)
        return pd.DataFrame(d)


def evaluate(res: "Residual", detector: Detector, mu: float, *, settle_s: float = SETTLE_S,
             onset_s: float | None = None, score: Score | None = None,
             envelope: dict[str, list[float]] | None = None, **context: Any) -> Detection:
    """Alarms of a residual record against threshold ``mu``: the one detection path.

    Parameters
    ----------
    res : Residual
        The record.
    detector : Detector
        A fitted detector.
    mu : float
        Threshold.
    settle_s : float
        No alarm before this time [s].
    onset_s : float, optional
        Known fault onset (simulated logs), for the delay and false alarms before it.
    score : Score, optional
        ``detector.score(res)`` when already computed (sweeps evaluate many thresholds).
    envelope : dict, optional
        The calibration's operating envelope; the result then says where the record left it.
    **context
        ``fault``, ``healthy_in_metadata``, ``input``: provenance copied into the result.

    Returns
    -------
    Detection
    """
    from fdtde.detect.envelope import outside
    score = score if score is not None else detector.score(res)
    alarms = detector.alarms(res.time, score.statistic, mu, settle_s=settle_s)
    mask = outside(res, envelope) if envelope else None
    return Detection(detector=detector.name, mu=float(mu), settle_s=float(settle_s), time=res.time,
                     statistic=score.statistic, alarm_events=alarms, size=score.size,
                     size_std=score.size_std, onset_s=onset_s, outside_envelope=mask, **context)
