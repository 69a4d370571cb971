"""The signal checks run over a log, chunk by chunk: named sensor and circuit faults with their signal.

:class:`SensorMonitor` takes a log's chunks (or its window features) and a fitted
:class:`~fdtde.sensors.model.SensorModel`, and raises :class:`SensorFinding` s. Each check is a flag
per window that must hold for a number of windows in a row (its persistence), carried across
chunks; a finding is raised once per (fault, signal), at the window that completes the
persistence, and its size is the mean over every flagged window after that.

=============================  =================================================  ==============
finding                        when                                               persistence
=============================  =================================================  ==============
``<kind>-dead``                noise below the floor, reading at zero or below    2 windows
                               the healthy range
``<kind>-stuck``               noise below the floor, reading in range            2 windows
``<kind>-noisy``               noise above the ceiling                            3 windows
``<kind>-spike``               samples beyond the spike limit (or not finite)     3 windows in
                                                                                  10 s
``pressure-sensor-bias``       window mean outside the healthy range (size: a     2 windows
                               lower bound), or outside its charge band (pump)    3 windows
``cross-port-leak``            hold speed above the healthy line (pump), or its   5 windows /
                               mean over the log's holds above the healthy logs'  a log's holds
                               (or above the largest healthy log's where the flow
                               balance finds a deficit in motion)
``pump-volumetric-loss``       the log's flow-balance gain below its healthy      a log's whole
                               spread, no leak seen at the holds (pump)           motion
=============================  =================================================  ==============

``<kind>`` is ``pressure-sensor``, ``position-sensor``, ``command-signal``, ``speed-sensor`` or
``sensor``. A command or a speed outside its healthy range is the loop's answer to a process fault,
not a sensor fault: the range is checked on the pressures only. A signal already found dead, stuck
or noisy is not checked further; the hold leak is
not checked once a pressure sensor is at fault (its ΔP would be wrong).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.sensors.features import STATE_NAMES, Windows, WindowStream
from fdtde.sensors.flow import FlowBalance
from fdtde.sensors.limits import display_name, fault_prefix
from fdtde.sensors.pump import HOLD_MEAN_MIN, HOLD_PERSIST, PERSIST, hold_mask

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.io.run import Run
    from fdtde.sensors.model import SensorModel

FLAT_PERSIST = 2
#: spike windows within :data:`SPIKE_SPAN_S` that make a finding (a healthy sensor glitches once)
SPIKES = 3
SPIKE_SPAN_S = 10.0
NOISY_PERSIST = 3
RANGE_PERSIST = 2


@dataclass
class SensorFinding:
    """One named fault a signal check raised.

    Attributes
    ----------
    fault : str
        ``pressure-sensor-dead``, ``pressure-sensor-bias``, ``cross-port-leak``, ...
    signal : str
        The signal as users see it (``P1``, ``P2``, ``y``, ``aux_speed``...).
    time_s : float
        When the check's persistence was complete [s].
    size : float or None
        Its size in ``unit`` (a bias, a leak as a share of the pump's full flow).
    unit : str
        The size's unit.
    size_is : str
        ``estimate`` or ``lower bound`` (a reading beyond the healthy range is at least that far off).
    evidence : str
        What the check saw, in one phrase.
    """

    fault: str
    signal: str
    time_s: float
    size: float | None = None
    unit: str = ""
    size_is: str = "estimate"
    evidence: str = ""
    _sum: float = field(default=0.0, repr=False)
    _n: float = field(default=0.0, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (what ``--json`` prints under ``sensor_faults``)."""
        return {
            "fault": self.fault,
            "signal": self.signal,
            "time_s": self.time_s,
            "size": self.size,
            "unit": self.unit,
            "size_is": self.size_is,
            "evidence": self.evidence,
        }

    def line(self) -> str:
        """One line for the terminal."""
        size = ""
        if self.size is not None:
            v = self.size / 1e5 if self.unit == "Pa" else self.size
            unit = "bar" if self.unit == "Pa" else self.unit
            size = f", size {'>= ' if self.size_is == 'lower bound' else ''}{v:.3g} {unit}"
        return f"{self.fault} on {self.signal} at {self.time_s:.3f} s{size} ({self.evidence})"


def _runs(flag: np.ndarray, carry: int) -> np.ndarray:
    """Windows in a row that ``flag`` has held, up to and including each (``carry`` before the first)."""
    idx = np.arange(flag.size)
    last_false = np.maximum.accumulate(np.where(~flag, idx, -1))
    return np.where(last_false < 0, idx + 1 + carry, idx - last_false)


class SensorMonitor:
    """Run the signal checks of ``model`` over a log pushed chunk by chunk (the module docstring).

    Parameters
    ----------
    model : SensorModel
        The fitted checks.
    settle_s : float, optional
        No finding before this time [s] (default the model's).
    """

    def __init__(self, model: "SensorModel", *, settle_s: float | None = None) -> None:
        self.model = model
        self.settle_s = model.settle_s if settle_s is None else float(settle_s)
        self.stream: WindowStream | None = None
        self.findings: dict[tuple[str, str], SensorFinding] = {}
        self._carry: dict[str, int] = {}
        self._out: set[str] = set()  # signals found dead, stuck or noisy
        self._spikes: dict[str, list[float]] = {}
        self.windows = 0
        self.flow = FlowBalance(model.flow) if model.flow is not None else None
        # hold windows; the sums over them of the excess, the leak size, the healthy line's speed
        self._hold_sum: tuple[int, float, float, float] = (0, 0.0, 0.0, 0.0)
        self._hold_t = float("nan")

    def push(self, chunk: "Run") -> None:
        """Check the next chunk of the log.

        Parameters
        ----------
        chunk : Run
        """
        if self.stream is None:
            self.stream = WindowStream(self.model.window_samples, list(self.model.limits))
        self.push_windows(self.stream.push(chunk))

    def push_windows(self, w: Windows) -> None:
        """Check the next windows of the log (features already computed).

        Parameters
        ----------
        w : Windows
        """
        if not len(w):
            return
        self.windows += len(w)
        live = w.t_end >= self.settle_s
        for sig, lim in self.model.limits.items():
            if sig not in w.mean or sig in self._out:
                continue
            name, kind = display_name(sig), fault_prefix(sig)
            mean, noise = w.mean[sig], w.noise[sig]
            if lim.noise_floor is not None:
                flat = live & (noise < lim.noise_floor)
                low = (np.abs(mean) <= lim.dead_band) | (mean < lim.low - lim.margin)
                i = self._persist(f"flat:{sig}", flat, FLAT_PERSIST)
                if i is not None:
                    dead = bool(low[i])
                    f = self._raise(
                        f"{kind}-{'dead' if dead else 'stuck'}",
                        name,
                        float(w.t_end[i]),
                        f"its noise fell to {noise[i]:.3g} (healthy floor {lim.noise_floor:.3g}), "
                        f"reading {mean[i]:.4g}" + (" (zero or below its healthy range)" if dead else ""),
                    )
                    f.size, f.unit = float(mean[i]), "Pa" if sig in ("p1", "p2") else ""
                    f.size_is = "reading"
                    self._out.add(sig)
                    continue
            if lim.noise_ceiling is not None:
                i = self._persist(f"noisy:{sig}", live & (noise > lim.noise_ceiling), NOISY_PERSIST)
                if i is not None:
                    f = self._raise(
                        f"{kind}-noisy",
                        name,
                        float(w.t_end[i]),
                        f"its noise rose to {noise[i]:.3g} (healthy at most {lim.noise_ceiling / 2:.3g})",
                    )
                    self._out.add(sig)
                    continue
            bad = w.nonfinite.get(sig)
            spikes = live & (bad > 0) if bad is not None else np.zeros(len(w), bool)
            if lim.spike_limit is not None:
                spikes = spikes | (live & (w.spike[sig] > lim.spike_limit))
            i = self._spike_burst(sig, w.t_end, spikes)
            if i is not None:
                self._raise(
                    f"{kind}-spike",
                    name,
                    float(w.t_end[i]),
                    f"a sample {w.spike[sig][i]:.3g} from its neighbours' median (healthy at most "
                    f"{(lim.spike_limit or 0) / 1.5:.3g})"
                    if not (bad is not None and bad[i])
                    else "a sample not finite",
                )
            if sig not in ("p1", "p2"):
                # a command or a speed follows the plant: outside its healthy range it is the loop's
                # answer to a process fault, not a sensor fault
                continue
            over = mean - (lim.high + lim.margin_high)
            under = (lim.low - lim.margin) - mean
            beyond = np.maximum(over, under)
            i = self._persist(f"range:{sig}", live & (beyond > 0), RANGE_PERSIST)
            if i is not None:
                side = "above" if over[i] > 0 else "below"
                f = self._raise(
                    "pressure-sensor-bias",
                    name,
                    float(w.t_end[i]),
                    f"reading {mean[i] / 1e5:.2f} bar, {side} the healthy range [{lim.low / 1e5:.2f}, "
                    f"{lim.high / 1e5:.2f}] bar by more than "
                    f"{(lim.margin if side == 'below' else lim.margin_high) / 1e5:.2f} bar",
                )
                f.size_is, f.unit = "lower bound", "Pa"
            found = self.findings.get(("pressure-sensor-bias", name))
            if found is not None and found.size_is == "lower bound":
                f = found
                m = live & (beyond > 0) & (w.t_end >= f.time_s)
                sgn = np.where(over > 0, 1.0, -1.0)
                self._accumulate(f, (sgn * (beyond + np.where(over > 0, lim.margin_high, lim.margin)))[m])
        self._bands(w, live)
        self._hold(w, live)
        if self.flow is not None:
            self.flow.push(w, live)

    def _bands(self, w: Windows, live: np.ndarray) -> None:
        hits: dict[str, list[tuple[float, str]]] = {}  # per signal: (time, evidence) of each band's first hit
        seen = []
        for band in self.model.bands:
            sig = band.signal
            if sig in self._out or sig not in w.mean:
                continue
            d = band.deviation(w)
            m = live & band.mask(w) & np.isfinite(d)
            seen.append((band, d, m))
            for sign, thr, side in ((1.0, band.threshold_high, "high"), (-1.0, band.threshold_low, "low")):
                i = self._persist(f"band:{band.state}:{sig}:{side}", m & (sign * d > thr), PERSIST)
                if i is not None:
                    hits.setdefault(sig, []).append(
                        (
                            float(w.t_end[i]),
                            f"{STATE_NAMES[band.state]}: {d[i] / 1e5:+.2f} bar from its healthy level "
                            f"(healthy within +{band.threshold_high / 1e5:.2f}/-{band.threshold_low / 1e5:.2f} bar)",
                        )
                    )
        for sig, found in hits.items():  # the earliest band that saw it, whichever band came first in the list
            if ("pressure-sensor-bias", display_name(sig)) not in self.findings:
                t, evidence = min(found)
                self._raise("pressure-sensor-bias", display_name(sig), t, evidence).unit = "Pa"
        for band, d, m in seen:
            f = self.findings.get(("pressure-sensor-bias", display_name(band.signal)))
            if f is not None and f.size_is == "estimate":
                # sized on every window of the band's state from the finding on (not only those beyond
                # the threshold, which would bias the size upwards), weighted by the band's narrowness
                thr = max(band.threshold_high, band.threshold_low, 1.0)
                self._accumulate(f, d[m & (w.t_end >= f.time_s)], weight=1.0 / thr**2)

    def _hold(self, w: Windows, live: np.ndarray) -> None:
        hold = self.model.hold
        if hold is None or self._out & {"p1", "p2"}:
            return
        if any(k[0].startswith("pressure-sensor") for k in self.findings):
            return
        e = hold.excess(w)
        held, self._carry["holdlen"] = hold_mask(w, self._carry.get("holdlen", 0))
        m = live & held & np.isfinite(e)
        hit = m & (e > hold.threshold)
        unit = "rpm " if hold.full_speed > 100 else ""
        i = self._persist("hold", hit, HOLD_PERSIST)
        if i is not None:
            self._raise(
                "cross-port-leak",
                "ΔP",
                float(w.t_end[i]),
                f"at a hold the pump runs {e[i]:.3g} {unit}faster than the "
                f"healthy line at this ΔP (threshold {hold.threshold:.3g})",
            ).unit = "% of full flow at the highest healthy load"
        n0, s0, z0, l0 = self._hold_sum
        size = hold.size(e, w)
        line = hold.line(w)
        self._hold_sum = (
            n0 + int(m.sum()),
            s0 + float(np.where(m, e, 0.0).sum()),
            z0 + float(np.where(m, size, 0.0).sum()),
            l0 + float(np.where(m, line, 0.0).sum()),
        )
        if m.any():
            self._hold_t = float(w.t_end[m][-1])
        f = self.findings.get(("cross-port-leak", "ΔP"))
        if f is not None and f.size_is == "estimate":
            self._accumulate(f, size[hit & (w.t_end >= f.time_s)])

    def _hold_mean(self) -> float | None:
        """The log's mean hold excess (None: no hold model, too few hold windows, or a pressure at fault)."""
        hold, (n, total, _, _) = self.model.hold, self._hold_sum
        if hold is None or n < HOLD_MEAN_MIN or self._out & {"p1", "p2"}:
            return None
        if any(k[0].startswith("pressure-sensor") for k in self.findings):
            return None
        return total / n

    def _leak_at_end(self, evidence: str) -> None:
        n, _, sizes, _ = self._hold_sum
        f = self._raise("cross-port-leak", "ΔP", self._hold_t, evidence)
        f.unit, f.size, f.size_is = "% of full flow at the highest healthy load", sizes / n, "mean over the holds"

    def _end_of_log(self) -> None:
        """The judgements over a whole log: the mean hold excess, then the flow balance in motion."""
        if ("cross-port-leak", "ΔP") in self.findings or ("pump-volumetric-loss", "pump") in self.findings:
            return
        hold, mean = self.model.hold, self._hold_mean()
        unit = "rpm " if hold is not None and hold.full_speed > 100 else ""
        if hold is not None and mean is not None and hold.mean_threshold is not None and mean > hold.mean_threshold:
            self._leak_at_end(
                f"over the log's {self._hold_sum[0]} hold windows the pump ran {mean:.3g} {unit}faster on average "
                f"than the healthy line (healthy logs at most {hold.mean_threshold:.3g} with margin)"
            )
            return
        fb = self.flow
        if fb is None or self._out & {"p1", "p2", fb.model.speed}:
            return
        if any(k[0].startswith("pressure-sensor") for k in self.findings):
            return
        loss = fb.deficit()
        if loss is None:
            return
        moved = (
            f"over {fb.windows} windows of steady motion the rod moved {100 * fb.k:.1f} % of what the pump's "
            f"{display_name(fb.model.speed)} delivers on the healthy logs (healthy down to "
            f"{100 * (1 - fb.model.threshold):.1f} %)"
        )
        # a worn pump needs more speed at a hold too, in proportion: 1/(1 − loss) of the healthy line's
        worn = self._hold_sum[3] / self._hold_sum[0] * loss / (1.0 - loss) if self._hold_sum[0] else 0.0
        if (
            hold is not None
            and mean is not None
            and hold.mean_healthy_max is not None
            and mean - worn > hold.mean_healthy_max
        ):
            # the flow is lost in motion and at the holds beyond what a worn pump would need: a leak
            self._leak_at_end(
                f"{moved}, and at the holds the pump ran {mean:.3g} {unit}faster on average than the healthy line "
                f"(no healthy log more than {hold.mean_healthy_max:.3g})"
            )
            return
        f = self._raise(
            "pump-volumetric-loss",
            "pump",
            fb.t_last,
            moved
            + (
                f"; its holds need no more speed than healthy ones ({mean:.3g} {unit}on average)"
                if mean is not None
                else ""
            ),
        )
        f.size, f.unit, f.size_is = 100.0 * loss, "% of the pump's flow", "estimate"

    def _spike_burst(self, sig: str, t: np.ndarray, spikes: np.ndarray) -> int | None:
        """The window of the :data:`SPIKES`-th spike within :data:`SPIKE_SPAN_S` (recent spikes carried)."""
        recent = self._spikes.setdefault(sig, [])
        for i in np.flatnonzero(spikes):
            recent.append(float(t[i]))
            while recent and recent[0] < t[i] - SPIKE_SPAN_S:
                recent.pop(0)
            if len(recent) >= SPIKES:
                return int(i)
        return None

    def _persist(self, key: str, flag: np.ndarray, k: int) -> int | None:
        """The first window where ``flag`` has held ``k`` windows in a row (the run carried across chunks)."""
        runs = _runs(flag, self._carry.get(key, 0))
        self._carry[key] = int(runs[-1]) if flag.size and flag[-1] else 0
        hits = np.flatnonzero(runs >= k)
        return int(hits[0]) if hits.size else None

    def _raise(self, fault: str, signal: str, t: float, evidence: str) -> SensorFinding:
        key = (fault, signal)
        if key not in self.findings:
            self.findings[key] = SensorFinding(fault, signal, t, evidence=evidence)
        return self.findings[key]

    @staticmethod
    def _accumulate(f: SensorFinding, values: np.ndarray, weight: float = 1.0) -> None:
        values = values[np.isfinite(values)]
        if values.size:
            f._sum += weight * float(values.sum())
            f._n += weight * values.size
            f.size = f._sum / f._n

    def result(self) -> list[SensorFinding]:
        """The findings, earliest first (the windows a pushed log still held back are checked first)."""
        if self.stream is not None:
            self.push_windows(self.stream.flush())
        self._end_of_log()
        return sorted(self.findings.values(), key=lambda f: f.time_s)


def check_windows(model: "SensorModel", windows: Windows, *, settle_s: float | None = None) -> list[SensorFinding]:
    """The findings of one log's window features (the coverage study and tests).

    Parameters
    ----------
    model : SensorModel
    windows : Windows
    settle_s : float, optional

    Returns
    -------
    list of SensorFinding
    """
    mon = SensorMonitor(model, settle_s=settle_s)
    mon.push_windows(windows)
    return mon.result()
