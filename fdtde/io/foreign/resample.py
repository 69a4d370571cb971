"""Put mapped signals onto one uniform time base, with an explicit policy for bad timestamps.

For each signal: timestamps that repeat or go backwards, NaN or infinite values, and gaps
longer than ``GAP_FACTOR`` periods are *detected* and, by default, refused with a message
naming the signal and the first place. With ``repair``: repeated and backward samples are
dropped (the first occurrence kept), non-finite samples dropped, and gaps up to ``max_gap_s``
bridged by interpolation; every repair is counted in the report; longer gaps are still refused.

Then every signal is interpolated onto ``t_k = t0 + k·τ`` over the interval all signals cover:
linearly, except the valve command ``u``, which is held (zero-order hold, as the valve saw it).
``τ`` is the map's ``period`` or the median spacing of ``y``. Jitter (spacing deviating from the
median) is reported, not refused: resampling absorbs it.
"""

from __future__ import annotations

from collections.abc import Collection

from typing import Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.foreign.resample_kernel import hold_grid, interp_grid, steady_stretch

GAP_FACTOR = 1.5
MAX_GAP_S = 0.05


#: each signal's median step (and the grid period, when the map gives none) is taken over its first
#: PERIOD_S of samples: a fixed stretch, so that a log read in chunks gives the whole log's
PERIOD_S = 60.0
#: a command this fraction of a period after a grid instant still counts as at it (ZOH)
HOLD_TOL = 1e-3


class _Signal:
    """One signal's cleaning state: what is carried from chunk to chunk."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.t = np.empty(0)
        self.v = np.empty(0)
        self.raw = 0  # raw samples seen
        self.last_t = -np.inf  # last kept stamp (its running maximum with repair)
        self.med: float | None = None
        self.rep: dict[str, Any] = {"raw_samples": 0, "non_finite": 0, "backward": 0, "duplicates": 0}
        self.gaps = 0
        self.longest = 0.0
        self.jitter = 0.0
        self.kept = 0

    def clean(self, t: np.ndarray, v: np.ndarray, period: float, repair: bool, max_gap_s: float, path: str) -> None:
        """Check (and with ``repair`` mend) the next stretch of raw samples; append what is kept."""
        med = period if self.med is None else self.med
        steady, jitter = steady_stretch(t, v, self.last_t, self.kept, med, GAP_FACTOR * max(period, med))
        if steady:  # finite, increasing, no gap: one compiled pass says what the checks below would
            self.raw += t.size
            self.rep["raw_samples"] = self.raw
            if t.size:
                if jitter >= 0.0:
                    self.jitter = max(self.jitter, jitter)
                self._keep(t, v)
            return
        base = self.raw
        self.raw += t.size
        self.rep["raw_samples"] = self.raw
        idx = base + np.arange(t.size)
        bad = ~(np.isfinite(v) & np.isfinite(t))
        if bad.any():
            self.rep["non_finite"] += int(bad.sum())
            if not repair:
                k = int(np.argmax(bad))
                raise InputError(
                    f"signal {self.name}: a non-finite sample at index {idx[k]} "
                    f"(t = {t[k]:.6f} s); --repair (repair=True in Python) drops them and interpolates",
                    path=path,
                )
            t, v, idx = t[~bad], v[~bad], idx[~bad]
        d = np.diff(np.concatenate([[self.last_t], t]))
        back, dup = d < 0, d == 0
        self.rep["backward"] += int(back.sum())
        self.rep["duplicates"] += int(dup.sum())
        if back.any() or dup.any():
            if not repair:
                k = int(np.argmax(back | dup))
                what = "go backwards" if back[k] else "repeat"
                raise InputError(
                    f"signal {self.name}: timestamps {what} at sample {idx[k]} (t = {t[k]:.6f} s); "
                    "--repair (repair=True in Python) drops such samples",
                    path=path,
                )
            keep = t > np.maximum.accumulate(np.concatenate([[self.last_t], t]))[:-1]
            t, v = t[keep], v[keep]
        if t.size:
            prev = np.concatenate([[self.last_t], t[:-1]]) if self.kept else t[:-1]
            d = (t if self.kept else t[1:]) - prev
            if d.size:
                self.jitter = max(self.jitter, float(np.max(np.abs(d - med))))
                gaps = np.flatnonzero(d > GAP_FACTOR * max(period, med))
                if gaps.size:
                    self.gaps += int(gaps.size)
                    self.longest = max(self.longest, float(d[gaps].max()))
                    long = gaps[d[gaps] > max_gap_s]
                    if not repair or long.size:
                        k = int((long if long.size else gaps)[0])
                        raise InputError(
                            f"signal {self.name}: a gap of {d[k]:.4g} s at t = {prev[k]:.6f} s"
                            + (
                                ""
                                if repair
                                else f"; --repair (repair=True in Python) bridges gaps up to {max_gap_s:g} s"
                            ),
                            path=path,
                        )
            self._keep(t, v)

    def _keep(self, t: np.ndarray, v: np.ndarray) -> None:
        self.last_t = float(t[-1])
        self.kept += t.size
        self.t = np.concatenate([self.t, t])
        self.v = np.concatenate([self.v, v])

    def report(self) -> dict[str, Any]:
        out = dict(self.rep)
        out["median_dt_s"] = self.med
        out["max_jitter_s"] = self.jitter
        out["gaps"] = self.gaps
        out["longest_gap_s"] = self.longest
        if self.gaps:
            out["gaps_bridged"] = self.gaps
        return out


class Aligner:
    """Resample mapped signals onto one uniform grid as their samples arrive (the module docstring).

    :func:`align` is one :meth:`push` of the whole series and :meth:`finish`; a log read in
    chunks gives the same grid and values, bit for bit: the base time, period and each signal's
    median step come from the first :data:`PERIOD_S` of samples (pushes are held until every
    signal has that much, or the log ends), interpolation carries each signal's last samples,
    and a grid instant is given out once every signal has a sample after it.

    Parameters
    ----------
    period : float, optional
        Grid period [s]; default the median step of the position over its first ``PERIOD_S``.
    repair : bool
        Drop repeated, backward and non-finite samples and bridge short gaps.
    max_gap_s : float
        Longest gap bridged [s].
    path : str
        Named in errors.
    """

    def __init__(
        self, *, period: float | None, repair: bool = False, max_gap_s: float = MAX_GAP_S, path: str = ""
    ) -> None:
        self.period, self.repair, self.max_gap_s, self.path = period, repair, max_gap_s, path
        self.tau: float | None = None
        self.base: float | None = None
        self.t0: float | None = None
        self.k = 0  # next grid index
        self._held: dict[str, list] = {}
        self._sig: dict[str, _Signal] = {}

    def push(self, series: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Add the next stretch of every signal's raw samples.

        Parameters
        ----------
        series : dict of str to (ndarray, ndarray)
            Times (as recorded) and values of each signal since the last push (may be empty).

        Returns
        -------
        tuple
            ``(time, signals)`` of the grid samples now complete (possibly none).
        """
        for name, (t, v) in series.items():
            self._held.setdefault(name, []).append((np.asarray(t, float), np.asarray(v, float)))
        if self.tau is None and not self._start(final=False):
            return self._empty()
        self._feed()
        return self._emit(final=False)

    def finish(self) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, Any]]:
        """The grid samples left once the log has ended, and the report.

        Returns
        -------
        tuple
            ``(time, signals, report)``; ``report`` as :func:`align`'s.
        """
        if self.tau is None:
            self._start(final=True)
        self._feed()
        for s in self._sig.values():
            if s.kept < 2:
                raise InputError(f"signal {s.name}: fewer than 2 usable samples", path=self.path)
        time, out = self._emit(final=True)
        if self.k < 3 or self.tau is None or self.t0 is None:
            raise InputError("the signals overlap in time for fewer than 3 samples", path=self.path)
        report = {
            "period_s": self.tau,
            "samples": self.k,
            "start_s": float(self.t0),
            "end_s": float(self.t0 + (self.k - 1) * self.tau),
            "time_base_s": self.base,
            "repair": self.repair,
            "signals": {n: s.report() for n, s in self._sig.items()},
            "method": "linear interpolation; u held (zero-order hold)",
        }
        return time, out, report

    # -- internals ---------------------------------------------------------------------------

    def _joined(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        parts = self._held.get(name) or [(np.empty(0), np.empty(0))]
        t = np.concatenate([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
        v = np.concatenate([p[1] for p in parts]) if len(parts) > 1 else parts[0][1]
        self._held[name] = [(t, v)]
        return t, v

    def _start(self, final: bool) -> bool:
        """Base, period and median steps, once every signal has PERIOD_S of samples (or at the end)."""
        if "y" not in self._held:
            if final:
                raise InputError("no position signal y", path=self.path)
            return False
        joined = {n: self._joined(n) for n in self._held}
        firsts = [float(np.nanmin(t)) for t, _ in joined.values() if t.size and np.isfinite(t).any()]
        if not final:
            for t, _ in joined.values():
                ok = t[np.isfinite(t)]
                if ok.size == 0 or ok[-1] - ok[0] < PERIOD_S:
                    return False
        # work relative to the first timestamp: epoch seconds leave float64 only 0.2 µs resolution
        self.base = min(firsts) if firsts else 0.0
        ty = joined["y"][0] - self.base
        ty = ty[np.isfinite(ty)]
        head = ty[ty <= ty[0] + PERIOD_S] if ty.size else ty
        if self.period:
            self.tau = float(self.period)
        else:
            self.tau = float(np.median(np.diff(head))) if head.size > 1 else 0.0
        if not self.tau > 0:
            raise InputError("cannot infer a sample period from y (give [time] period in the map)", path=self.path)
        for name, (t, _v) in joined.items():
            s = self._sig[name] = _Signal(name)
            tt = t - self.base
            ok = tt[np.isfinite(tt)]
            h = ok[ok <= ok[0] + PERIOD_S] if ok.size else ok
            d = np.diff(h)
            d = d[d > 0]
            s.med = float(np.median(d)) if d.size else self.tau
        return True

    def _feed(self) -> None:
        for name in list(self._held):
            t, v = self._joined(name)
            self._held[name] = []
            if name not in self._sig:
                raise InputError(f"signal {name} first appears after the others' first {PERIOD_S:g} s", path=self.path)
            assert self.tau is not None  # set by _start before anything is fed
            self._sig[name].clean(t - self.base, v, self.tau, self.repair, self.max_gap_s, self.path)
        if self.t0 is None and all(s.t.size for s in self._sig.values()):
            self.t0 = max(float(s.t[0]) for s in self._sig.values())

    def _empty(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        return np.empty(0), {n: np.empty(0) for n in self._held}

    def _emit(self, final: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        if self.t0 is None or self.tau is None:
            return np.empty(0), {n: np.empty(0) for n in self._sig}
        tau, t0 = self.tau, self.t0
        if final:
            t1 = min(float(s.t[-1]) for s in self._sig.values())
            n = int(np.floor((t1 - t0) / tau + 1e-9)) + 1
        else:  # every signal has a sample after the instant
            lim = min(float(s.t[-1]) - (HOLD_TOL * tau if s.name == "u" else 0.0) for s in self._sig.values())
            n = int(np.ceil((lim - t0) / tau)) if lim > t0 else 0
            while n > self.k and not t0 + (n - 1) * tau < lim:
                n -= 1
        if n <= self.k:
            return np.empty(0), {name: np.empty(0) for name in self._sig}
        k = np.arange(self.k, n)
        out = {}
        for name, s in self._sig.items():
            # NumPy's interp and hold at t0 + k * tau, bit for bit, in one compiled pass each
            if name == "u":
                out[name] = hold_grid(t0, tau, self.k, n, HOLD_TOL * tau, s.t, s.v)
            elif s.t.size >= 2:
                out[name] = interp_grid(t0, tau, self.k, n, s.t, s.v)
            else:
                out[name] = np.interp(t0 + k * tau, s.t, s.v)
            # keep what the next instants can still need: the sample before the next instant on
            nxt = t0 + n * tau
            j = max(0, int(np.searchsorted(s.t, nxt, side="right")) - 2)
            s.t, s.v = s.t[j:], s.v[j:]
        self.k = n
        return k * tau, out


def align(
    series: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    period: float | None,
    repair: bool = False,
    max_gap_s: float = MAX_GAP_S,
    path: str = "",
) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """Resample every signal onto one uniform grid (an :class:`Aligner` given the whole series at once).

    Parameters
    ----------
    series : dict of str to (ndarray, ndarray)
        Time and values of each signal.
    period : float, optional
        Grid period [s]; default the median step of the position over its first ``PERIOD_S``.
    repair : bool
        Drop repeated, backward and non-finite samples and bridge short gaps.
    max_gap_s : float
        Longest gap bridged [s].
    path : str
        Named in errors.

    Returns
    -------
    tuple
        ``(time, signals, report)``.
    """
    al = Aligner(period=period, repair=repair, max_gap_s=max_gap_s, path=path)
    t_a, s_a = al.push(series)
    t_b, s_b, report = al.finish()
    return (np.concatenate([t_a, t_b]), {n: np.concatenate([s_a[n], s_b[n]]) for n in s_b}, report)


SCALES = {
    1e-3: "millimetres -> metres",
    1e-2: "centimetres -> metres",
    1e5: "bar -> Pa",
    1e6: "MPa -> Pa",
    6894.757: "psi -> Pa",
    1e3: "kPa -> Pa",
}


def plausibility(
    signals: dict[str, np.ndarray],
    *,
    stroke: float,
    supply: float,
    u_max: float,
    path: str = "",
    small: bool = True,
    scaled: Collection[str] = (),
    preset: str | None = None,
) -> None:
    """Refuse values no EHA of this model can have, naming the scale that would fit.

    The limits are the preset's (its stroke, supply and command range), not constants: a real
    cylinder of a longer stroke is read with its own preset. A signal the map already scales is
    never told to take another unit scale (its scale may well be right): the refusal says that the
    preset, not the unit, may be what does not fit.

    Parameters
    ----------
    signals : dict of str to ndarray
        The aligned signals in SI.
    stroke : float
        Half stroke [m].
    supply : float
        Supply pressure [Pa].
    u_max : float
        Command limit [V].
    path : str
        Named in errors.
    small : bool
        Also refuse pressures too small for the supply (a log in bar or MPa); off for a chunk of
        a log, whose quiet stretch says nothing about the units.
    scaled : collection of str
        Signals (``y, y_d, p1, p2, u``) whose map gives a scale other than 1.
    preset : str, optional
        The preset's name, for the message.
    """
    model = f"preset {preset!r}" if preset else "the preset"

    def advice(name: str, fits: list[float]) -> str:
        if name in scaled:  # the map converts this signal already: another unit would be a guess
            return (
                f"; the map already scales {name}: if that scale is right, {model} does not describe this "
                "actuator — pass its preset (--preset; preset= in Python) with its stroke and supply, or "
                "`fdtde identify` one"
            )
        if name != "u" and counts(name):
            return (
                f"; its values are whole numbers, like an ADC's raw counts: give the map this signal's scale and "
                f"offset from the sensor's range, or {model} is not this actuator's"
            )
        if fits:
            return f"; scale = {fits[0]:g} ({SCALES[fits[0]]}) would fit, or {model} is not this actuator's"
        return f"; {model} may not be this actuator's (pass its preset: --preset; preset= in Python)"

    def counts(name: str) -> bool:  # raw ADC counts: whole numbers (to resampling's rounding), not a unit
        v = np.asarray(signals[name], float)
        v = v[np.isfinite(v)]
        return v.size > 0 and float(np.max(np.abs(v))) >= 10.0 and bool(np.all(np.abs(v - np.round(v)) < 1e-6))

    checks = [
        ("y", 2.0 * stroke, "position", (1e-3, 1e-2)),
        ("y_d", 2.0 * stroke, "reference", (1e-3, 1e-2)),
        ("p1", 2.0 * supply, "pressure", (1e5, 1e6, 6894.757, 1e3)),
        ("p2", 2.0 * supply, "pressure", (1e5, 1e6, 6894.757, 1e3)),
        ("u", 1.5 * u_max, "command", ()),
    ]
    for name, limit, kind, scales in checks:
        v = signals.get(name)
        if v is None:
            continue
        peak = float(np.max(np.abs(v)))
        if kind == "pressure":
            # a pressure recorded in bar or MPa is tiny, not huge: check both ways
            fits = [s for s in scales if 0.01 * supply <= peak * s <= 2.0 * supply]
            if peak > limit or (small and peak < 1e-3 * supply and fits):
                raise InputError(
                    f"signal {name}: peak {peak:.4g} Pa is implausible for the {supply / 1e6:g} MPa supply of "
                    f"{model}{advice(name, fits)}",
                    path=path,
                )
            continue
        if peak > limit:
            fits = [s for s in scales if peak * s <= limit]
            raise InputError(
                f"signal {name}: peak {peak:.4g} is beyond the plausible {kind} range of {model} "
                f"(|{name}| <= {limit:.4g} in SI){advice(name, fits)}",
                path=path,
            )
