"""Window features of a log's raw signals, chunk by chunk: what the signal checks look at.

A log is cut into windows of :data:`WINDOW_S` (at least :data:`MIN_WINDOW_SAMPLES` samples). For
each checked signal a window gives its mean, its sample-to-sample noise ``sqrt(mean(Δx²)/2)`` (the
white-noise σ of a slowly varying reading; 0 for a reading that holds one value) and its largest
spike ``max |x − med3(x)|`` (the distance of a sample from the median of it and its neighbours).
The rod's motion gives each window a *state*: at rest (settled for :data:`SETTLE_WINDOWS` windows,
and after which direction of motion), in steady motion (and which way), or in between.

:class:`WindowStream` takes the chunks of a log and returns the features of its complete windows;
the samples of a window a chunk cut are carried to the next, so the features do not depend on how
the log is cut.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.io.run import Run

#: the length of a feature window [s]
WINDOW_S = 0.1
#: a window holds at least this many samples
MIN_WINDOW_SAMPLES = 20
#: windows at rest (or moving one way) before a window is "settled" in that state
SETTLE_WINDOWS = 3
#: below this rod speed a window is at rest [m/s]
V_REST = 0.5e-3
#: above this rod speed a window is moving [m/s]
V_MOVE = 2e-3
#: the signals that are not sensors (a reference is what the loop was asked to do)
NOT_SENSORS = ("y_d",)

#: window states
STATE_OTHER, STATE_REST_START, STATE_REST_UP, STATE_REST_DOWN, STATE_MOVE_UP, STATE_MOVE_DOWN = range(6)
STATE_NAMES = ("transient", "rest-start", "rest-after-extend", "rest-after-retract", "extending", "retracting")
#: the states whose chamber pressures the pump checks compare with their healthy band (not the rest
#: before the first move: its level is what the circuit was left at before the log began)
BAND_STATES = (STATE_REST_UP, STATE_REST_DOWN, STATE_MOVE_UP, STATE_MOVE_DOWN)
REST_STATES = (STATE_REST_START, STATE_REST_UP, STATE_REST_DOWN)


def window_samples(sample_period: float) -> int:
    """Samples per feature window at ``sample_period`` [s].

    Parameters
    ----------
    sample_period : float

    Returns
    -------
    int
    """
    if not (np.isfinite(sample_period) and sample_period > 0):
        return MIN_WINDOW_SAMPLES
    return max(MIN_WINDOW_SAMPLES, int(round(WINDOW_S / sample_period)))


def checked_signals(names: "list[str] | tuple[str, ...]") -> list[str]:
    """The signals of a log that are sensor readings (every signal but the reference and ground truth).

    Parameters
    ----------
    names : sequence of str
        A log's signal names.

    Returns
    -------
    list of str
    """
    core = ("y", "p1", "p2", "u")
    return [s for s in core if s in names] + sorted(s for s in names if s.startswith("aux_"))


def _spikes(flat: np.ndarray, before: float, after: float) -> np.ndarray:
    """``|x − med3(x)|`` of every sample, its neighbours across window and chunk edges included
    (``before``/``after``: the samples beside ``flat``, NaN where there is none)."""
    x = np.concatenate([[before], flat, [after]])
    a, b, c = x[:-2], x[1:-1], x[2:]
    med = np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))
    out = np.abs(b - med)
    return np.where(np.isfinite(out), out, 0.0)


def _block_stats(x: np.ndarray, spikes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, noise, spike and non-finite count of each row of ``x`` (windows × samples)."""
    bad = ~np.isfinite(x)
    nonfinite = bad.sum(axis=1)
    if nonfinite.any():
        x = np.where(bad, np.nanmean(np.where(bad, np.nan, x), axis=1, keepdims=True), x)
        x = np.nan_to_num(x)
    mean = x.mean(axis=1)
    d = np.diff(x, axis=1)
    noise = np.sqrt(np.mean(d * d, axis=1) / 2.0)
    return mean, noise, spikes.reshape(x.shape).max(axis=1), nonfinite


@dataclass
class Windows:
    """Features of consecutive windows of one log.

    Attributes
    ----------
    t_end : ndarray, shape (W,)
        Time of each window's last sample [s].
    mean, noise, spike, nonfinite : dict of str to ndarray, shape (W,)
        Per checked signal.
    velocity : ndarray, shape (W,)
        Rod speed over the window [m/s] (NaN without ``y``).
    state : ndarray of int, shape (W,)
        The window's state (``STATE_*``).
    """

    t_end: np.ndarray
    mean: dict[str, np.ndarray] = field(default_factory=dict)
    noise: dict[str, np.ndarray] = field(default_factory=dict)
    spike: dict[str, np.ndarray] = field(default_factory=dict)
    nonfinite: dict[str, np.ndarray] = field(default_factory=dict)
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    state: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))

    def __len__(self) -> int:
        return int(self.t_end.size)

    @classmethod
    def concat(cls, parts: "list[Windows]", *, consume: bool = False) -> "Windows":
        """One :class:`Windows` of several in order (their signals must agree).

        Parameters
        ----------
        parts : list of Windows
        consume : bool
            Empty the parts as they are joined, one feature at a time (the parts of a day's log are not
            held beside their join): the parts are not to be used afterwards.

        Returns
        -------
        Windows
        """
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls(np.zeros(0))
        keys = list(parts[0].mean.keys())

        def cat(attr: str) -> dict[str, np.ndarray]:
            out = {}
            for k in keys:
                out[k] = np.concatenate([getattr(p, attr)[k] for p in parts])
                if consume:
                    for p in parts:
                        del getattr(p, attr)[k]
            return out

        def cat1(attr: str) -> np.ndarray:
            out = np.concatenate([getattr(p, attr) for p in parts])
            if consume:
                for p in parts:
                    setattr(p, attr, out[:0])
            return out

        t_end = cat1("t_end")
        return cls(t_end, cat("mean"), cat("noise"), cat("spike"), cat("nonfinite"), cat1("velocity"), cat1("state"))

    def since(self, t: float) -> "Windows":
        """The windows ending at or after ``t`` [s]: ``select(t_end >= t)``, as views where the windows are in
        time order (one log's always are), so that a day's windows are not copied to leave out its first seconds.

        Parameters
        ----------
        t : float

        Returns
        -------
        Windows
        """
        te = self.t_end
        if te.size > 1 and not np.all(te[1:] >= te[:-1]):
            return self.select(te >= t)
        return self.select(slice(int(np.searchsorted(te, t, side="left")), None))

    def select(self, keep: "np.ndarray | slice") -> "Windows":
        """The windows where ``keep`` is True (copies), or those of a slice (views).

        Parameters
        ----------
        keep : ndarray of bool, shape (W,), or slice

        Returns
        -------
        Windows
        """
        return Windows(
            self.t_end[keep],
            {k: v[keep] for k, v in self.mean.items()},
            {k: v[keep] for k, v in self.noise.items()},
            {k: v[keep] for k, v in self.spike.items()},
            {k: v[keep] for k, v in self.nonfinite.items()},
            self.velocity[keep],
            self.state[keep],
        )


class WindowStream:
    """Window features of a log pushed chunk by chunk (the module docstring).

    Parameters
    ----------
    samples : int
        Samples per window (:func:`window_samples`).
    signals : list of str, optional
        The signals to check; default every sensor signal of the first chunk (:func:`checked_signals`).
    """

    def __init__(self, samples: int, signals: list[str] | None = None) -> None:
        self.n = int(samples)
        self.signals = signals
        self._time = np.zeros(0)
        self._buf: dict[str, np.ndarray] = {}
        self._prev: dict[str, float] = {}  # the sample before the buffer (a spike's left neighbour)
        # the motion state machine's carry: last direction, windows at rest / moving one way
        self._carry = np.zeros(3, np.int64)

    def push(self, chunk: "Run") -> Windows:
        """The features of the windows ``chunk`` completes.

        Parameters
        ----------
        chunk : Run
            The next samples of the log.

        Returns
        -------
        Windows
        """
        if self.signals is None:
            self.signals = checked_signals(list(chunk.signals))
        self._names = [s for s in self.signals if s in chunk.signals]
        need = set(self._names) | ({"y"} if "y" in chunk.signals else set())
        time = np.concatenate([self._time, np.asarray(chunk.time, float)])
        data = {k: np.concatenate([self._buf.get(k, np.zeros(0)), np.asarray(chunk.signals[k], float)]) for k in need}
        return self._emit(time, data, final=False)

    def flush(self) -> Windows:
        """The features of the whole windows still held back (call once, after the last chunk).

        Returns
        -------
        Windows
        """
        return self._emit(self._time, self._buf, final=True)

    def _emit(self, time: np.ndarray, data: dict[str, np.ndarray], *, final: bool) -> Windows:
        names = getattr(self, "_names", [])
        w = time.size // self.n
        cut = w * self.n
        # a window's last sample needs its right neighbour: the samples after the cut, else wait for them
        if w and cut == time.size and not final:
            w -= 1
            cut -= self.n
        prev = dict(self._prev)
        self._time = time[cut:]
        self._buf = {k: v[cut:] for k, v in data.items()}
        self._prev = {k: float(v[cut - 1]) if cut else self._prev.get(k, np.nan) for k, v in data.items()}
        if w == 0:
            empty = {k: np.zeros(0) for k in names}
            return Windows(np.zeros(0), dict(empty), dict(empty), dict(empty), dict(empty))
        # a copy: a view would keep the chunk's every sample time alive as long as its windows (a day's log's
        # windows held 8 bytes a sample, 0.7 GB at 1 kHz, instead of 8 a window)
        out = Windows(time[self.n - 1 : cut : self.n].copy())
        for k in names:
            flat = data[k][:cut]
            sp_all = _spikes(flat, prev.get(k, np.nan), float(data[k][cut]) if cut < data[k].size else np.nan)
            m, s, sp, nf = _block_stats(flat.reshape(w, self.n), sp_all)
            out.mean[k], out.noise[k], out.spike[k], out.nonfinite[k] = m, s, sp, nf
        if "y" in data:
            y = data["y"][:cut].reshape(w, self.n)
            q = max(1, self.n // 4)
            span = time[:cut].reshape(w, self.n)
            dt = span[:, -q:].mean(axis=1) - span[:, :q].mean(axis=1)
            v = (y[:, -q:].mean(axis=1) - y[:, :q].mean(axis=1)) / np.where(dt > 0, dt, np.nan)
            out.velocity = v
            out.state = self._states(v)
        else:
            out.velocity = np.full(w, np.nan)
            out.state = np.zeros(w, np.int8)
        return out

    def _states(self, v: np.ndarray) -> np.ndarray:
        """The state of each window from its rod speed (sequential: the carry crosses chunks)."""
        return _window_states(np.ascontiguousarray(v, dtype=np.float64), self._carry)


@nb.njit(cache=True, nogil=True)
def _window_states(v: np.ndarray, carry: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    # compiled: a Python loop over a day's 864 000 windows at 200 Hz was 3.7 s of a detection
    state = np.zeros(v.size, np.int8)
    last, rest, move = carry[0], carry[1], carry[2]
    for i in range(v.size):
        vi = v[i]
        if not np.isfinite(vi):
            rest = 0
            move = 0
            continue
        if abs(vi) < V_REST:
            rest += 1
            move = 0
            if rest >= SETTLE_WINDOWS:
                state[i] = STATE_REST_START if last == 0 else (STATE_REST_UP if last > 0 else STATE_REST_DOWN)
        elif abs(vi) > V_MOVE:
            d = 1 if vi > 0 else -1
            move = move + 1 if d == last else 1
            last = d
            rest = 0
            if move >= SETTLE_WINDOWS:
                state[i] = STATE_MOVE_UP if d > 0 else STATE_MOVE_DOWN
        else:
            rest = 0
            move = 0
    carry[0], carry[1], carry[2] = last, rest, move
    return state


def log_windows(chunks: "object", samples: int | None = None, signals: list[str] | None = None) -> Windows:
    """The features of every window of a log (an iterable of :class:`~fdtde.io.run.Run` chunks).

    Parameters
    ----------
    chunks : iterable of Run
        The log's chunks (a :class:`~fdtde.io.chunks.LogChunks`, or ``[run]``).
    samples : int, optional
        Samples per window; default from the first chunk's sample period.
    signals : list of str, optional
        The signals to check (default every sensor signal).

    Returns
    -------
    Windows
    """
    stream: WindowStream | None = None
    parts = []
    for chunk in chunks:  # type: ignore[attr-defined]
        if stream is None:
            stream = WindowStream(samples or window_samples(chunk.sample_period), signals)
        parts.append(stream.push(chunk))
    if stream is not None:
        parts.append(stream.flush())
    return Windows.concat(parts)
