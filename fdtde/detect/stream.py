"""A record in chunks: residual and detection that carry their state from one chunk to the next.

Every log is processed this way — a short log is one chunk — so a day-long log runs in bounded
memory and gives exactly (bit for bit, tests/test_stream.py) what processing it whole gives:

* :class:`~fdtde.estimation.residual.ResidualStream` turns chunks of a
  :class:`~fdtde.io.run.Run` into chunks of a :class:`~fdtde.estimation.residual.Residual` (SOED,
  TDE and damping state carried; the sample period and the continuity of the time stamps checked
  across chunk boundaries);
* :class:`DetectionStream` adds the rest/breakaway conditions
  (:class:`~fdtde.detect.conditions.ConditionState` carried), scores them
  (:meth:`~fdtde.detect.base.Detector.score_chunk`), finds
  the alarm events with their re-arm rule across boundaries, marks alarms raised outside the
  calibration's envelope (looking :data:`~fdtde.detect.conditions.NEAR_S` back and ahead), and
  keeps only summaries — the peak, the final and recent leak size, a histogram of the statistic
  for its quantiles — unless asked to keep the series.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.detect.base import REARM_S, Alarms, Detector, EventTracker, Score
from fdtde.detect.detection import SIZE_WINDOW_S, Detection, DetectionSeries, LevelHistogram
from fdtde.detect.conditions import NEAR_S, ConditionedResidual, ConditionState, Envelope, outside
from fdtde.estimation.residual import SETTLE_S, Residual


class DetectionStream:
    """Alarms of a record that arrives in residual chunks (:func:`~fdtde.detect.stream.evaluate` per chunk).

    Parameters
    ----------
    detector : Detector
        A fitted detector.
    mu : float
        Threshold.
    settle_s : float
        No alarm before this time [s].
    onset_s : float, optional
        Known fault onset (simulated logs).
    envelope : Envelope, optional
        The calibration's operating envelope.
    sizer : Detector, optional
        A leakage detector whose Ĉ_t ± σ is reported beside another detector's statistic.
    keep_series : bool
        Keep the per-sample series (time, statistic, alarm signal, size, envelope mask) for
        ``to_dataframe`` and figures; off, memory does not grow with the record.
    rearm_s : float
        Events closer than this are one event [s].
    level : bool
        Count the statistic in a :class:`~fdtde.detect.detection.LevelHistogram` for
        :meth:`~fdtde.detect.detection.Detection.level` (a sweep, which evaluates thousands of
        thresholds, does without).
    """

    def __init__(
        self,
        detector: Detector,
        mu: float,
        *,
        settle_s: float = SETTLE_S,
        onset_s: float | None = None,
        envelope: Envelope | None = None,
        sizer: Detector | None = None,
        keep_series: bool = True,
        rearm_s: float = REARM_S,
        level: bool = True,
    ) -> None:
        self.detector, self.mu, self.settle_s, self.onset_s = detector, float(mu), float(settle_s), onset_s
        self.envelope, self.sizer, self.keep, self.rearm_s = envelope, sizer, keep_series, rearm_s
        self._state = detector.start()
        self._cond = ConditionState()
        self._conditioned: bool | None = None
        self._size_state = sizer.start() if sizer is not None else None
        self._n = 0
        self._events = EventTracker(rearm_s)
        self._starts = self._events.starts
        self._flags: list[bool] = []  # per start: outside the envelope near it
        self._pending: list[int] = []  # starts whose NEAR_S look-ahead is not complete
        self._last_out_t = -np.inf
        self._n_out = 0
        self._peak = -np.inf
        self._hist = LevelHistogram() if level else None
        self._size: float | None = None
        self._size_std: float | None = None
        self._tail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._series: dict[str, list[np.ndarray]] = {}
        self._reset_t: float | None = None  # last time at the reset level, until the first alarm
        self._change_t: float | None = None  # frozen at the first alarm

    def push(self, res: Residual, score: Score | None = None) -> dict[str, np.ndarray]:
        """Process the record's next chunk.

        Parameters
        ----------
        res : Residual
            The chunk.
        score : Score, optional
            ``detector.score_chunk`` of it when already computed (a sweep scores once, thresholds many).

        Returns
        -------
        dict of str to ndarray
            The chunk's series, as :meth:`~fdtde.detect.detection.Detection.to_dataframe` names them
            (``t, statistic, alarm``, and ``ct_hat, ct_hat_std`` when estimated): what a caller
            writing them chunk by chunk needs.
        """
        # the operating conditions, continued from the previous chunk, where anything reads them: the
        # detector (no score given) or the envelope. A sweep hands every stream the score and no
        # envelope, and pays for none; a stream decides on its first chunk and keeps to it.
        if self._conditioned is None:
            self._conditioned = score is None or self.envelope is not None
        if self._conditioned:
            res = ConditionedResidual.of(res, self._cond)
        elif score is None:
            raise UsageError("a stream given the score of its first chunk is given the score of every chunk")
        t = res.time
        if score is None:
            score = self.detector.score_chunk(res, self._state)
        if self.sizer is not None and score.size is None:
            assert self._size_state is not None  # started with the sizer
            leak = self.sizer.score_chunk(res, self._size_state)
            score = Score(statistic=score.statistic, size=leak.size, size_std=leak.size_std)
        z = score.statistic
        active = (z > self.mu) & (t >= self.settle_s)
        for _ in range(self._events.push(t, active)):
            self._flags.append(False)
            self._pending.append(len(self._flags) - 1)
        if self.detector.resets_at is not None and self._change_t is None and t.size:
            self._change_time(t, z, active)
        mask = outside(res, self.envelope) if self.envelope is not None else None
        self._outside(t, mask)
        after = t >= (self.onset_s if self.onset_s is not None else self.settle_s)
        if after.any():
            self._peak = max(self._peak, float(np.max(z[after])))
        if self._hist is not None:
            self._hist.add(z[t >= self.settle_s] / self.mu)
        if score.size is not None and score.size_std is not None and t.size:
            self._size, self._size_std = float(score.size[-1]), float(score.size_std[-1])
            self._keep_tail(t, score.size, score.size_std)
        self._n += t.size
        if self.keep:
            for k, v in (
                ("time", t),
                ("statistic", z),
                ("active", active),
                ("size", score.size),
                ("size_std", score.size_std),
                ("outside", mask),
            ):
                if v is not None:
                    self._series.setdefault(k, []).append(v)
        cols = {"t": t, "statistic": z, "alarm": active}
        if score.size is not None and score.size_std is not None:
            cols.update(ct_hat=score.size, ct_hat_std=score.size_std)
        return cols

    def _change_time(self, t: np.ndarray, z: np.ndarray, active: np.ndarray) -> None:
        # Page's estimate: the fault began when the statistic last sat at its reset level
        first = int(np.argmax(active)) if active.any() else t.size
        reset = np.flatnonzero(z[:first] <= self.detector.resets_at)
        if reset.size:
            self._reset_t = float(t[reset[-1]])
        if first < t.size:
            self._change_t = self._reset_t if self._reset_t is not None else float(t[0])

    def _outside(self, t: np.ndarray, mask: np.ndarray | None) -> None:
        if mask is None:  # no envelope: no alarm is outside it
            self._pending = []
            return
        if not t.size:
            return
        out_t = t[mask]
        self._n_out += int(out_t.size)
        keep = []
        for i in self._pending:
            s = self._starts[i]
            hit = s - NEAR_S <= self._last_out_t <= s + NEAR_S
            if not hit and out_t.size:
                k = int(np.searchsorted(out_t, s - NEAR_S))
                hit = k < out_t.size and out_t[k] <= s + NEAR_S
            if hit:
                self._flags[i] = True
            elif t[-1] <= s + NEAR_S:
                keep.append(i)  # later samples may still fall within NEAR_S
        self._pending = keep
        if out_t.size:
            self._last_out_t = float(out_t[-1])

    def _keep_tail(self, t: np.ndarray, size: np.ndarray, sd: np.ndarray) -> None:
        if self._tail is not None:
            t = np.concatenate([self._tail[0], t])
            size = np.concatenate([self._tail[1], size])
            sd = np.concatenate([self._tail[2], sd])
        late = t >= t[-1] - SIZE_WINDOW_S
        self._tail = (t[late], size[late], sd[late])

    def result(self, **context: Any) -> Detection:
        """The detection of the record so far.

        Parameters
        ----------
        **context
            ``fault``, ``healthy_in_metadata``, ``input``: provenance copied into the result.

        Returns
        -------
        Detection
        """
        series = None
        if self.keep:
            cat = {k: np.concatenate(v) for k, v in self._series.items()}
            n = self._n
            series = DetectionSeries(
                time=cat.get("time", np.empty(0)),
                statistic=cat.get("statistic", np.empty(0)),
                active=cat.get("active", np.zeros(n, bool)),
                size=cat.get("size"),
                size_std=cat.get("size_std"),
                outside_envelope=cat.get("outside"),
            )
        alarms = Alarms(times=np.asarray(self._starts, dtype=float), active=None if series is None else series.active)
        return Detection(
            detector=self.detector.name,
            mu=self.mu,
            settle_s=self.settle_s,
            alarm_events=alarms,
            samples=self._n,
            peak_statistic=float(self._peak) if np.isfinite(self._peak) else 0.0,
            ct_hat=self._size,
            ct_hat_std=self._size_std,
            outside_envelope_fraction=(self._n_out / self._n if self._n else 0.0)
            if self.envelope is not None
            else None,
            alarm_outside_calibration=np.asarray(self._flags, dtype=bool),
            level_histogram=self._hist,
            size_tail=self._tail,
            series=series,
            onset_s=self.onset_s,
            change_time_s=self._change_t,
            **context,
        )


class SeriesPreview:
    """A detection's series for a figure, in at most ``2·points`` buckets whatever the log's length.

    Fed chunk by chunk (:meth:`add`, e.g. as ``on_chunk`` of
    :meth:`~fdtde.calibration.result.Calibration.evaluate`). Each bucket keeps the largest
    statistic in it (an alarm's peak is never decimated away) and the mean Ĉ_t and σ; when the
    buckets fill up, neighbours merge in pairs (their width doubles).

    Parameters
    ----------
    points : int
        Buckets kept at least (until the first merge, one sample each).
    """

    def __init__(self, points: int = 4000) -> None:
        self.points = int(points)
        self.width = 1  # samples per bucket
        self._t: list[float] = []
        self._z: list[float] = []
        self._c: list[float] = []
        self._s: list[float] = []
        self._n: list[int] = []
        self._sized = False

    def add(self, cols: dict[str, np.ndarray]) -> None:
        """Take the next chunk's series (``t, statistic``, optionally ``ct_hat, ct_hat_std``).

        Parameters
        ----------
        cols : dict of str to ndarray
            As :meth:`DetectionStream.push` returns them.
        """
        t, z = cols["t"], cols["statistic"]
        c, s = cols.get("ct_hat"), cols.get("ct_hat_std")
        self._sized = c is not None
        i = 0
        while i < t.size:
            if self._n and self._n[-1] < self.width:  # fill the open bucket
                room = min(self.width - self._n[-1], t.size - i)
                sl = slice(i, i + room)
                k = self._n[-1]
                self._z[-1] = max(self._z[-1], float(np.max(z[sl])))
                if c is not None and s is not None:
                    self._c[-1] = (self._c[-1] * k + float(np.sum(c[sl]))) / (k + room)
                    self._s[-1] = (self._s[-1] * k + float(np.sum(s[sl]))) / (k + room)
                self._n[-1] = k + room
                i += room
                continue
            m = (t.size - i) // self.width  # whole buckets at once
            if m:
                sl = slice(i, i + m * self.width)
                self._t.extend(t[sl][:: self.width].tolist())
                self._z.extend(z[sl].reshape(m, self.width).max(axis=1).tolist())
                if c is not None and s is not None:
                    self._c.extend(c[sl].reshape(m, self.width).mean(axis=1).tolist())
                    self._s.extend(s[sl].reshape(m, self.width).mean(axis=1).tolist())
                self._n.extend([self.width] * m)
                i += m * self.width
            else:  # open a bucket with the rest
                self._t.append(float(t[i]))
                self._z.append(-np.inf)
                self._c.append(0.0)
                self._s.append(0.0)
                self._n.append(0)
            while len(self._n) > 2 * self.points:
                self._merge()

    def _merge(self) -> None:
        n = len(self._n) // 2 * 2
        t = self._t[:n:2]
        z = [max(a, b) for a, b in zip(self._z[:n:2], self._z[1:n:2])]
        w = [a + b for a, b in zip(self._n[:n:2], self._n[1:n:2])]
        c = [
            (a * na + b * nb) / (na + nb)
            for a, b, na, nb in zip(self._c[:n:2], self._c[1:n:2], self._n[:n:2], self._n[1:n:2])
        ]
        s = [
            (a * na + b * nb) / (na + nb)
            for a, b, na, nb in zip(self._s[:n:2], self._s[1:n:2], self._n[:n:2], self._n[1:n:2])
        ]
        rest = slice(n, None)
        self._t, self._z, self._n = t + self._t[rest], z + self._z[rest], w + self._n[rest]
        self._c, self._s = c + self._c[rest], s + self._s[rest]
        self.width *= 2

    def arrays(self) -> dict[str, np.ndarray | None]:
        """``time, statistic, size, size_std`` per bucket (``size`` None when not estimated)."""
        t = np.asarray(self._t)
        return {
            "time": t,
            "statistic": np.asarray(self._z),
            "size": np.asarray(self._c) if self._sized else None,
            "size_std": np.asarray(self._s) if self._sized else None,
        }


def evaluate(
    res: "Residual",
    detector: Detector,
    mu: float,
    *,
    settle_s: float = SETTLE_S,
    onset_s: float | None = None,
    score: Score | None = None,
    envelope: Envelope | None = None,
    sizer: Detector | None = None,
    keep_series: bool = True,
    level: bool = True,
    **context: Any,
) -> Detection:
    """Alarms of a residual record against threshold ``mu``: a record of one chunk.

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
    envelope : Envelope, optional
        The calibration's operating envelope; the result then says where the record left it.
    sizer : Detector, optional
        A leakage detector for Ĉ_t ± σ beside another detector's statistic.
    keep_series : bool
        Keep the per-sample series.
    level : bool
        Count the statistic's histogram for :meth:`Detection.level`.
    **context
        ``fault``, ``healthy_in_metadata``, ``input``: provenance copied into the result.

    Returns
    -------
    Detection
    """
    stream = DetectionStream(
        detector,
        mu,
        settle_s=settle_s,
        onset_s=onset_s,
        envelope=envelope,
        sizer=sizer,
        keep_series=keep_series,
        level=level,
    )
    stream.push(res, score)
    return stream.result(**context)
