"""One detection path: residual → detector score → alarms → :class:`Detection`.

``fdtde detect``, the nightly pipeline and the sweep workers all call :func:`evaluate`
(through :meth:`fdtde.calibration.result.Calibration.evaluate` where a log is read);
the sweep passes the score it already computed so that one filter run serves many
thresholds. A record of any length is processed in chunks by
:class:`fdtde.detect.stream.DetectionStream`; :func:`fdtde.detect.stream.evaluate` is a record of one chunk.
Metric definitions (docs/detection.md): the detection delay is the first
alarm at or after the fault onset minus the onset, a run without one is a miss; alarm
events before the onset are false alarms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.detect.base import Alarms

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: Ĉ_t of a log is summarized as its mean over this final stretch [s]
SIZE_WINDOW_S = 5.0


class LevelHistogram:
    """Counts of a statistic in units of μ, for its quantiles without keeping every sample.

    Bins are uniform in ``asinh(x / 1e-3)`` over ``|x| <= 1e6``: 0.15 % of the value wide above
    10⁻² μ, finer below; quantiles are interpolated inside a bin. Counts add across chunks, so a
    record cut into chunks gives the same histogram as the whole record.
    """

    SCALE = 1e-3
    SPAN = float(np.arcsinh(1e6 / 1e-3))
    BINS = 40_000

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS, dtype=np.int64)

    def add(self, x: np.ndarray) -> None:
        """Count the values ``x`` (NaN are ignored)."""
        x = x[np.isfinite(x)]
        if x.size:
            y = np.arcsinh(x / self.SCALE)
            k = np.clip(((y + self.SPAN) * (self.BINS / (2 * self.SPAN))).astype(np.int64), 0, self.BINS - 1)
            self.counts += np.bincount(k, minlength=self.BINS)

    def quantile(self, q: float) -> float:
        """The ``q``-quantile of the counted values (NaN when there are none)."""
        n = int(self.counts.sum())
        if n == 0:
            return float("nan")
        c = np.cumsum(self.counts)
        target = q * (n - 1) + 1  # rank of the quantile among 1..n
        k = int(np.searchsorted(c, target))
        below = c[k - 1] if k else 0
        frac = (target - below) / self.counts[k]
        y = (k + min(max(frac, 0.0), 1.0)) * (2 * self.SPAN / self.BINS) - self.SPAN
        return float(np.sinh(y) * self.SCALE)


@dataclass(frozen=True)
class DetectionSeries:
    """The per-sample series behind a :class:`Detection` (kept when asked; a day-long log is not).

    Attributes
    ----------
    time : ndarray, shape (T,)
        Sample times [s].
    statistic : ndarray, shape (T,)
        The detector's statistic.
    active : ndarray of bool, shape (T,)
        The alarm signal.
    size, size_std : ndarray, shape (T,), optional
        Ĉ_t and its standard deviation [m³/(s·Pa½)], when estimated.
    outside_envelope : ndarray of bool, shape (T,), optional
        Where the record left the calibration's operating envelope.
    """

    time: np.ndarray
    statistic: np.ndarray
    active: np.ndarray
    size: np.ndarray | None = None
    size_std: np.ndarray | None = None
    outside_envelope: np.ndarray | None = None


@dataclass(frozen=True)
class Detection:
    """Alarms of one record against a threshold, with the statistic and fault size behind them.

    Made by :class:`fdtde.detect.stream.DetectionStream`, chunk by chunk: the summaries are always
    there; the per-sample series (:attr:`series`) only when kept (``keep_series``).

    Attributes
    ----------
    detector : str
        Detector name.
    mu : float
        Threshold the statistic was compared with.
    settle_s : float
        No alarm before this time [s].
    alarm_events : Alarms
        Alarm events (``active``, the alarm signal, only with the series).
    samples : int
        Samples of the record.
    peak_statistic : float
        Largest statistic after the onset (or after settling when there is none).
    ct_hat, ct_hat_std : float, optional
        Final leak-size estimate Ĉ_t and its standard deviation [m³/(s·Pa½)], when estimated.
    outside_envelope_fraction : float, optional
        Share of the samples outside the calibration's envelope (None without an envelope).
    alarm_outside_calibration : ndarray of bool
        Per alarm event: raised while the record was outside the envelope (within ``NEAR_S``).
    level_histogram : LevelHistogram, optional
        The statistic after settling in units of μ, for :meth:`level`.
    size_tail : tuple of ndarray, optional
        ``(time, Ĉ_t, σ)`` of the record's last :data:`SIZE_WINDOW_S`, for :meth:`size_summary`.
    series : DetectionSeries, optional
        The per-sample series.
    onset_s : float, optional
        Ground-truth fault onset [s] of a simulated faulty log.
    change_time_s : float, optional
        The fault's estimated onset [s], before the first alarm: the last time a CUSUM detector's
        statistic sat at zero (Page's change-time estimate; its allowance ν is learned from the
        calibration's healthy data). None without an alarm or for a detector without a reset.
    fault : dict, optional
        Ground-truth fault of the log's metadata.
    healthy_in_metadata : bool, optional
        What the log's metadata says.
    input : str, optional
        The log's path.
    model_fit : dict, optional
        How much of this log the calibration's model explains (:mod:`fdtde.estimation.modelfit`):
        ``r2``, ``windows``, ``calibration_r2`` and ``worse_than_calibration``.
    sensor_faults : tuple of SensorFinding
        What the calibration's signal checks found (:mod:`fdtde.sensors.monitor`), earliest first.
    coverage : dict, optional
        What those checks see and cannot see (:meth:`Calibration.coverage_summary`).
    leak : dict, optional
        The leak estimate read against the calibration's healthy spread of it
        (:meth:`Calibration.read_leak`: ``above_healthy``, ``excess``, ``interval``, ``l_per_min``,
        ``reading``); None when the calibration did not measure that spread.
    """

    detector: str
    mu: float
    settle_s: float
    alarm_events: Alarms
    samples: int
    peak_statistic: float
    ct_hat: float | None = None
    ct_hat_std: float | None = None
    outside_envelope_fraction: float | None = None
    alarm_outside_calibration: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    level_histogram: LevelHistogram | None = None
    size_tail: tuple | None = None
    series: DetectionSeries | None = None
    onset_s: float | None = None
    change_time_s: float | None = None
    fault: dict[str, Any] | None = None
    healthy_in_metadata: bool | None = None
    input: str | None = None
    model_fit: dict[str, Any] | None = None
    sensor_faults: tuple = ()
    coverage: dict[str, Any] | None = None
    leak: dict[str, Any] | None = None

    @property
    def sensor_alarm(self) -> bool:
        """True when a signal check found a sensor or circuit fault."""
        return bool(self.sensor_faults)

    @property
    def healthy(self) -> bool:
        """No alarm of the detector and no finding of the signal checks."""
        return not self.alarm and not self.sensor_faults

    def _series(self) -> DetectionSeries:
        if self.series is None:
            raise UsageError(
                "this detection kept no per-sample series (a long log is processed without "
                "them); evaluate with keep_series=True, or write them with -o"
            )
        return self.series

    @property
    def time(self) -> np.ndarray:
        """Sample times [s] (needs the series)."""
        return self._series().time

    @property
    def statistic(self) -> np.ndarray:
        """The detector's statistic (needs the series)."""
        return self._series().statistic

    @property
    def size(self) -> np.ndarray | None:
        """Ĉ_t per sample, when estimated (needs the series)."""
        return self._series().size

    @property
    def size_std(self) -> np.ndarray | None:
        """σ of Ĉ_t per sample (needs the series)."""
        return self._series().size_std

    @property
    def outside_envelope(self) -> np.ndarray | None:
        """Per sample: outside the calibration's envelope (needs the series)."""
        return self._series().outside_envelope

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
    def peak_over_mu(self) -> float:
        """:attr:`peak_statistic` in units of μ."""
        return self.peak_statistic / self.mu

    def size_summary(self, window_s: float = SIZE_WINDOW_S) -> tuple[float, float] | None:
        """Mean Ĉ_t and mean σ over the last ``window_s`` of the record, or None."""
        if self.ct_hat is None:
            return None
        if window_s <= SIZE_WINDOW_S and self.size_tail is not None:
            t, c, sd = self.size_tail
        else:
            t, c, sd = self.time, self.size, self.size_std
        late = t >= t[-1] - window_s
        return float(np.mean(c[late])), float(np.mean(sd[late]))

    def level(self, q: float = 0.95) -> float:
        """The ``q``-quantile of the statistic after settling, in units of μ (a drift indicator).

        From :attr:`level_histogram` (to 0.15 % of the value).
        """
        if self.level_histogram is None:
            raise UsageError("this detection was evaluated without its level histogram (level=False)")
        return self.level_histogram.quantile(q)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``fdtde detect --json`` prints)."""
        return {
            "input": self.input,
            "detector": self.detector,
            "alarm": self.alarm,
            "first_alarm_s": self.first_alarm_s,
            "change_time_s": self.change_time_s,
            "ct_hat": self.ct_hat,
            "ct_hat_std": self.ct_hat_std,
            "detection_delay_s": self.detection_delay_s,
            "alarm_times_s": [float(t) for t in self.alarm_events.times],
            "alarms": self.alarms,
            "alarms_before_onset": self.alarms_before_onset,
            "mu": self.mu,
            "peak_statistic": self.peak_statistic,
            "peak_over_mu": self.peak_over_mu,
            "fault": self.fault,
            "healthy_in_metadata": self.healthy_in_metadata,
            "samples": int(self.samples),
            "outside_envelope_fraction": self.outside_envelope_fraction,
            "alarms_outside_calibration": int(np.count_nonzero(self.alarm_outside_calibration)),
            "model_fit": self.model_fit,
            "sensor_faults": [f.to_dict() for f in self.sensor_faults],
            "coverage": self.coverage,
            "leak": self.leak,
        }

    def to_dataframe(self) -> pd.DataFrame:
        """Columns ``t, statistic, alarm`` (and ``ct_hat, ct_hat_std`` when estimated); needs the series."""
        ser = self._series()
        d = {"t": ser.time, "statistic": ser.statistic, "alarm": ser.active}
        if ser.size is not None and ser.size_std is not None:
            d.update(ct_hat=ser.size, ct_hat_std=ser.size_std)
        import pandas as pd  # imported on use: a detection does not need it

        return pd.DataFrame(d)
