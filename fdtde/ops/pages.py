"""A bench's pages, rebuilt from the history alone: the night's report (:func:`write_night`) and the trend
across nights (:func:`write_trend`), with the figures of the logs that alarmed kept between runs."""

from __future__ import annotations

import datetime as _dt
import shutil
import tempfile
from pathlib import Path

import numpy as np

from fdtde.calibration.result import Calibration
from fdtde.ops.config import NightlyConfig
from fdtde.ops.history import History, HistoryRow


def figure_path(cfg: NightlyConfig, sha: str) -> Path:
    """Where the figure of a log with an alarm is kept between runs (by the log's SHA-256).

    Parameters
    ----------
    cfg : NightlyConfig
        The log's bench.
    sha : str
        The log's SHA-256.

    Returns
    -------
    Path
    """
    return cfg.reports / ".figures" / f"{sha[:16]}.png"


def write_night(hist: History, cfg: NightlyConfig, night: str, cal: Calibration) -> Path:
    """The night's report, from the history rows of that night and the kept figures.

    Parameters
    ----------
    hist : History
        The history database.
    cfg : NightlyConfig
        The pipeline's configuration.
    night : str
        The night (``YYYY-MM-DD``).
    cal : Calibration
        The current calibration.

    Returns
    -------
    Path
        The report folder.
    """
    from fdtde.report.html import Figure, Section, write_report

    rows = hist.rows("night = ? AND COALESCE(bench, '') = ?", [night, cfg.bench])
    ok = [r for r in rows if r.status == "ok"]
    table = [
        [
            Path(r.path).name,
            r.alarms,
            r.alarms_outside,
            r.outside_fraction,
            r.first_alarm_s,
            r.ct_hat,
            r.ct_hat_std,
            r.rms_error_mm,
            r.rms_effort_v,
            r.model_fit_r2,
            "MUCH WORSE" if r.model_fit_worse else ("as calibrated" if r.model_fit_r2 is not None else "not measured"),
        ]
        for r in ok
    ]
    rej = [[Path(r.path).name, r.reason] for r in rows if r.status == "rejected"]
    alarmed = [r for r in ok if r.alarms]
    text = _night_text(ok, alarmed, cfg, cal)
    sections = [
        Section(
            "Logs",
            text,
            [
                "log",
                "alarms",
                "outside calibration",
                "share outside envelope",
                "first alarm [s]",
                "Ĉ_t [m³/(s·Pa½)]",
                "σ(Ĉ_t)",
                "RMS error [mm]",
                f"RMS command [{cal.preset.plant.command_unit}]",
                "model fit R²",
                "against calibration",
            ],
            table,
            csv="logs.csv",
        )
    ]
    figures = []
    for r in alarmed:
        fig = figure_path(cfg, r.sha256)
        if fig.is_file():
            name = Path(r.path).name
            figures.append(
                (
                    fig,
                    Figure(
                        f"alarm_{Path(name).stem}.png",
                        f"{name}: the {r.detector} statistic against μ = {r.mu:.4g} "
                        f"(alarms in orange, the fault onset dotted when the log knows it), "
                        f"and below the leak-size estimate Ĉ_t ± σ.",
                    ),
                )
            )
    if figures:
        sections.append(
            Section(
                "Logs with an alarm",
                f"{len(figures)} log(s): " + ", ".join(Path(r.path).name for r in alarmed) + ".",
                figures=[f for _, f in figures],
            )
        )
    if rej:
        sections.append(
            Section("Rejected logs", "Moved to the inbox's rejected/ folder with the reason.", ["log", "reason"], rej)
        )
    with tempfile.TemporaryDirectory() as figdir:
        for src, f in figures:
            shutil.copyfile(src, Path(figdir) / f.file)
        return write_report(
            cfg.reports / night,
            f"fdtde nightly report, {night}" + (f", {cfg.bench}" if cfg.bench else ""),
            sections,
            figures_dir=figdir,
            intro=f"History {cfg.history.name}, calibration {cfg.calibration.name}.",
        )


def _night_text(ok: list[HistoryRow], alarmed: list[HistoryRow], cfg: NightlyConfig, cal: Calibration) -> str:
    """The night's summary: logs and alarms, the largest leak estimate, what the model and the checks cover."""
    worst = max(ok, key=lambda r: r.ct_hat or 0.0, default=None)  # a processed row has its estimate
    text = f"{len(ok)} log(s) processed, {len(alarmed)} with an alarm ({cal.detector.name}, μ = {cal.mu:.4g}); " + (
        f"largest leakage estimate {worst.ct_hat:.3g} in {Path(worst.path).name} "
        f"(maintenance limit {cfg.maintenance_limit_ct:.3g})."
        if worst
        else ""
    )
    worse = [Path(r.path).name for r in ok if r.model_fit_worse]
    if worse:
        text += (
            f" The calibration's model describes {len(worse)} log(s) much worse than the healthy ones it was "
            f"calibrated on (column 'model fit R²': {', '.join(worse[:5])}): a large fault, or an actuator the model "
            "no longer fits (their residuals then carry model error)."
        )
    from fdtde.sensors.summary import healthy_text

    text += " What this calibration can see, and cannot: " + " ".join(
        line.strip() for line in healthy_text(cal.coverage_summary()).splitlines()
    )
    if cal.below_model_fit_floor:
        text += (
            " WARNING: the calibration itself is below the model-fit floor (forced with --min-model-fit off): every "
            "result on this page rests on a model that does not describe the logs."
        )
    outside_alarms = sum(r.alarms_outside or 0 for r in ok)
    if outside_alarms:
        text += (
            f" {outside_alarms} alarm(s) were raised outside the operating envelope the calibration saw "
            "(column 'outside calibration'): not evidence of a leak."
        )
    return text


def write_trend(hist: History, cfg: NightlyConfig, cal: Calibration) -> Path:
    """The trend page across nights: Ĉ_t with its band and forecast, alarms, calibration drift.

    Parameters
    ----------
    hist : History
        The history database.
    cfg : NightlyConfig
        The pipeline's configuration.
    cal : Calibration
        The current calibration.

    Returns
    -------
    Path
        The trend folder.
    """
    from fdtde.ops.trend import forecast
    from fdtde.report.html import Figure, Section, write_report
    from fdtde.ops.nightly_figures import trend_figure

    rows = hist.rows("status = 'ok' AND COALESCE(bench, '') = ?", [cfg.bench])
    nights = sorted({r.night for r in rows})
    day0 = _dt.date.fromisoformat(nights[0]) if nights else _dt.date.today()
    x = np.array(
        [(_dt.date.fromisoformat(r.night) - day0).days + 0.5 * i / max(1, len(rows)) for i, r in enumerate(rows)]
    )
    c = np.array([r.ct_hat for r in rows])
    s = np.array([r.ct_hat_std for r in rows])
    log_nights = [r.night for r in rows]
    fc = forecast(log_nights, [Path(r.path).name for r in rows], x, c, s, cfg.maintenance_limit_ct)
    fit = np.asarray(log_nights) >= fc.first_night if fc.first_night else np.zeros(len(rows), bool)
    counts = [sum(1 for r in rows if r.night == n and r.alarms) for n in nights]
    level = [np.median([r.healthy_level for r in rows if r.night == n and not r.alarms] or [np.nan]) for n in nights]
    ref = cal.healthy.window_max_median
    x_plot, xlabel = one_night_axis(rows) if len(nights) == 1 else (x, None)
    with tempfile.TemporaryDirectory() as figdir:
        trend_figure(
            x_plot,
            c,
            s,
            nights,
            counts,
            level,
            limit=cfg.maintenance_limit_ct,
            fc=fc,
            fit_from=float(x[fit].min()) if fit.any() and xlabel is None else None,
            day0=day0.isoformat(),
            ref_level=ref / cal.mu if ref else None,
            detector=cal.detector.name,
            path=Path(figdir) / "trend.png",
            xlabel=xlabel,
        )
        text = f"{len(rows)} log(s) over {len(nights)} night(s). {fc.text}"
        if not any(counts):
            text += " No log raised an alarm (the figure has no alarm panel)."
        table = [[n, sum(1 for r in rows if r.night == n), cnt] for n, cnt in zip(nights, counts)]
        return write_report(
            cfg.reports / "trend",
            "fdtde trend across nights" + (f", {cfg.bench}" if cfg.bench else ""),
            [
                Section(
                    "Leakage, alarms and calibration drift",
                    text,
                    ["night", "logs", "with alarm"],
                    table,
                    [
                        Figure(
                            "trend.png",
                            "Top: the leakage estimate per log with its ±2σ "
                            "band and, when there is one, the forecast line over the "
                            "stretch it was fitted on; middle: logs with an alarm per "
                            "night; bottom: the healthy level of the detector statistic "
                            "against the calibration's (a drift towards μ means "
                            "recalibrate).",
                        )
                    ],
                    csv="nights.csv",
                )
            ]
            + diagnosis_section(rows, nights, day0, Path(figdir)),
            figures_dir=figdir,
        )


def one_night_axis(rows: list[HistoryRow]) -> tuple[np.ndarray, str]:
    """The logs of one night on their own time axis (seconds to hours, as they span), else in their order."""
    t = np.array([np.nan if r.t_start_s is None else float(r.t_start_s) for r in rows], float)
    if len(t) > 1 and np.isfinite(t).all() and np.ptp(t) > 0:
        span = float(np.ptp(t))
        unit, scale = next(
            (u, k) for u, k in (("hours", 3600.0), ("minutes", 60.0), ("seconds", 1.0)) if span >= 2 * k or k == 1.0
        )
        return (t - t.min()) / scale, f"{unit} since the night's first log"
    return np.arange(len(rows), dtype=float), "log, in the order processed (the logs carry no start time)"


def diagnosis_section(rows: list[HistoryRow], nights: list[str], day0: _dt.date, figdir: Path) -> list:
    """The trend page's diagnoses: each fault's estimated size over the nights, and a table.

    Parameters
    ----------
    rows : list of HistoryRow
        The bench's processed logs.
    nights : list of str
        Their nights, in order.
    day0 : datetime.date
        The first night (day 0 of the figure).
    figdir : Path
        Where the figure is drawn.

    Returns
    -------
    list of Section
    """
    from fdtde.report.html import Figure, Section
    from fdtde.ops.nightly_figures import fault_sizes_figure

    diag = [r for r in rows if r.diagnosis]
    if not diag:
        return [Section("Diagnoses", "No log had an alarm inside the calibration envelope: nothing to diagnose.")]
    table = [
        [
            r.night,
            Path(r.path).name,
            r.diagnosis,
            "" if r.diagnosis_size is None else f"{r.diagnosis_size:.3g} {r.diagnosis_unit}",
        ]
        for r in diag
    ]
    by_fault: dict[str, list[tuple[float, float]]] = {}
    for r in diag:
        if r.diagnosis_size is not None:
            x = (_dt.date.fromisoformat(r.night) - day0).days
            by_fault.setdefault(f"{r.diagnosis} [{r.diagnosis_unit}]", []).append((x, r.diagnosis_size))
    figs = []
    if by_fault:
        fault_sizes_figure(by_fault, day0.isoformat(), figdir / "fault_sizes.png")
        figs = [Figure("fault_sizes.png", "Each diagnosed fault's estimated size per log, over the nights.")]
    n_unknown = sum(1 for r in diag if r.diagnosis == "unknown")
    text = (
        f"{len(diag)} log(s) with an alarm were diagnosed over {len(nights)} night(s); "
        f"{n_unknown} unknown (no fault hypothesis explained the change, or two explained it alike)."
    )
    return [Section("Diagnoses", text, ["night", "log", "diagnosis", "size"], table, figs)]
