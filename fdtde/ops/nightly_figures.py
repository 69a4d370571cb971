"""Figures of the nightly pipeline: a log's statistic against μ with Ĉ_t ± σ, and the trend page."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING
from collections.abc import Sequence

from fdtde._util.figure import save_png, subplots
import numpy as np  # noqa: E402


if TYPE_CHECKING:  # pragma: no cover
    from typing import Any
    from fdtde.detect.detection import Detection
    from fdtde.ops.trend import Forecast


def detection_figure(
    det: "Detection", name: str, path: str | Path, *, onset_s: float | None = None, preview: Any = None
) -> None:
    """The detector statistic against μ (alarms and onset marked) above Ĉ_t ± σ.

    Parameters
    ----------
    det : Detection
        One log's detection, with the leak-size estimate.
    name : str
        The log's name, in the title.
    path : str or Path
        PNG file to write.
    onset_s : float, optional
        Fault onset [s] when known (simulated logs); else the first alarm is marked.
    preview : SeriesPreview, optional
        The series in buckets (:class:`fdtde.detect.stream.SeriesPreview`: the statistic's
        maximum, Ĉ_t's mean per bucket), for a detection that kept no series (a long log).
    """
    if preview is not None:
        a = preview.arrays()
        t, stat, size, size_std = a["time"], a["statistic"], a["size"], a["size_std"]
    else:
        t, stat, size, size_std = det.time, det.statistic, det.size, det.size_std
    fig, axes = subplots(2, 1, figsize=(9, 5), sharex=True)
    ax = axes[0]
    ax.plot(t, stat, lw=0.6, label=f"{det.detector} statistic")
    ax.axhline(det.mu, color="tab:red", ls="--", lw=1, label=f"μ = {det.mu:.3g}")
    for k, ta in enumerate(det.alarm_events.times):
        ax.axvline(ta, color="tab:orange", lw=1, label="alarm" if k == 0 else None)
    if onset_s is not None:
        ax.axvline(onset_s, color="k", ls=":", lw=1.2, label=f"fault onset {onset_s:g} s")
    ax.set_ylabel("statistic")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[1]
    if size is not None:
        ax.fill_between(t, size - size_std, size + size_std, alpha=0.3, label="± σ")
        ax.plot(t, size, lw=0.8, label="Ĉ_t")
        late = t >= det.settle_s  # the filter's start-up variance is not of interest
        if late.any():
            lo = float(np.min(size[late] - size_std[late]))
            hi = float(np.max(size[late] + size_std[late]))
            pad = 0.1 * (hi - lo) or abs(hi) or 1e-9
            ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel("Ĉ_t [m³/(s·Pa½)]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=7, loc="upper left")
    for a in axes:
        a.grid(alpha=0.3)
    fig.suptitle(name, fontsize=10)
    save_png(fig, Path(path), dpi=90)


def trend_figure(
    x: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    nights: Sequence[str],
    counts: Sequence[int],
    level: Sequence[float],
    *,
    limit: float,
    fc: "Forecast",
    fit_from: float | None,
    day0: str,
    ref_level: float | None,
    detector: str,
    path: str | Path,
    xlabel: str | None = None,
) -> None:
    """Ĉ_t per log with ±2σ and the forecast line, alarms per night, the healthy level against μ.

    Parameters
    ----------
    x, c, s : ndarray
        Day since ``day0``, Ĉ_t and σ of each log.
    nights : sequence of str
        The nights, sorted.
    counts : sequence of int
        Logs with an alarm per night.
    level : sequence of float
        Per night, the median 0.95 quantile of the statistic / μ of logs without alarm.
    limit : float
        Maintenance limit.
    fc : Forecast
        The forecast (its line is drawn over the stretch it was fitted on).
    fit_from : float, optional
        Day of the first log of that stretch.
    day0 : str
        The first night.
    xlabel : str, optional
        The top panel's time axis when ``x`` is not days since ``day0`` (the logs of one night: their own
        times, or their order).
    ref_level : float, optional
        The calibration's median window maximum / μ.
    detector : str
        Detector name.
    path : str or Path
        PNG file to write.
    """
    alarms = any(counts)  # a panel of zero bars says nothing: the caption says no log alarmed instead
    fig, axes = subplots(3 if alarms else 2, 1, figsize=(9, 8 if alarms else 5.8))
    ax = axes[0]
    ax.fill_between(x, c - 2 * s, c + 2 * s, alpha=0.3, label="±2σ")
    ax.plot(x, c, "o-", ms=3, label="Ĉ_t per log")
    ax.axhline(limit, color="tab:red", ls="--", label="maintenance limit")
    if fc.reach_day is not None and fc.slope is not None and fc.intercept is not None and fit_from is not None:
        xs = np.linspace(fit_from, max(x.max(), fc.reach_day), 50)
        ax.plot(
            xs,
            fc.slope * xs + fc.intercept,
            "k:",
            label=f"trend over {fc.points} logs: limit at day {fc.reach_day:.1f}",
        )
    ax.set_ylabel("Ĉ_t [m³/(s·Pa½)]")
    ax.set_xlabel(xlabel or f"days since {day0}")
    ax.legend(fontsize=7)
    if alarms:
        axes[1].bar(list(nights), counts, label="logs with an alarm")
        axes[1].set_ylabel("logs with an alarm [1]")
        axes[1].legend(fontsize=7)
    last = axes[-1]
    last.plot(list(nights), level, "o-", label="0.95 quantile of the statistic, logs without alarm")
    if ref_level:
        last.axhline(ref_level, color="tab:gray", ls="--", label="calibration: median window maximum of the statistic")
    last.axhline(1.0, color="tab:red", ls=":", label="threshold μ")
    last.set_ylabel(f"{detector} statistic / μ [1]")
    last.legend(fontsize=7)
    for a in axes[1:]:
        a.tick_params(axis="x", labelrotation=30, labelsize=7)
    save_png(fig, Path(path), dpi=90)


def fault_sizes_figure(by_fault: dict[str, list[tuple[float, float]]], day0: str, path: str | Path) -> None:
    """Each diagnosed fault's size per log against the night, one panel per fault.

    Parameters
    ----------
    by_fault : dict of str to list of (float, float)
        ``"fault [unit]"`` → ``(days since day0, size)`` per log.
    day0 : str
        The first night (``YYYY-MM-DD``), for the axis label.
    path : str or Path
        PNG file to write.
    """
    n = len(by_fault)
    fig, axes = subplots(n, 1, figsize=(9, 2.2 * n + 0.6), sharex=True, squeeze=False)
    for ax, (name, pts) in zip(axes[:, 0], sorted(by_fault.items())):
        x, y = np.array(pts).T
        ax.plot(x, y, "o", ms=4)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(f"days since {day0}")
    save_png(fig, Path(path), dpi=90)
