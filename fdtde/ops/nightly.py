"""``fdtde nightly``: the pipeline users put on a schedule.

Each run takes the logs in the inbox that the history does not know yet (by sha256),
computes their residual, alarms against the current calibration and the leakage
estimate Ĉ_t, records each log in the history (one transaction per log), and writes
that night's report (``reports/<date>/``) and the trend page across nights
(``reports/trend/``), both rebuilt from the history alone.

* Idempotent: a log already in the history is skipped; a second run changes nothing.
* Crash-safe: a log's row is written in one transaction after its numbers are known;
  reports are written to a temporary folder and swapped in; a killed run leaves the
  previous reports and history intact and the next run finishes the work.
* One at a time: an exclusive lock on ``<history>.lock``; a second run exits at once.
* Bad logs are moved to ``<inbox>/rejected/`` with ``<name>.reason.txt`` and recorded as
  rejected; they never stop the rest.

Exit codes: 0 new logs processed, 7 nothing new, 8 some logs rejected (the rest processed),
9 another run holds the lock, 1 failure (logged).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import logging
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.errors import ExitCode, FdtdeError, InputError, UsageError
from fdtde._util.files import sha256_of
from fdtde._util.metrics import tracking_indices
from fdtde._util.tomlfile import read_toml
from fdtde.detect.calibration import Calibration, load_calibration
from fdtde.detect.detection import Detection
from fdtde.io.load import load_log
from fdtde.ops.history import History

LOG_SUFFIXES = (".mcap", ".csv", ".mat", ".tdms")
_KEYS = {"inbox", "reports", "history", "calibration", "preset", "map", "maintenance_limit_ct", "log_file"}


@dataclass(frozen=True)
class NightlyConfig:
    """The pipeline's configuration; relative paths are relative to the configuration file."""

    inbox: Path
    reports: Path
    history: Path
    calibration: Path
    preset: str
    map: Path | None
    maintenance_limit_ct: float
    log_file: Path


def load_config(path: str | Path) -> NightlyConfig:
    """Read and validate ``nightly.toml``."""
    path = Path(path)
    d = read_toml(path, "nightly configuration")
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_KEYS))})", path=path)
    missing = sorted({"inbox", "reports", "history", "calibration"} - set(d))
    if missing:
        raise InputError(f"missing key(s) {', '.join(missing)}", path=path)
    base = path.resolve().parent

    def rel(v: str) -> Path:
        return (base / v).resolve()
    limit = float(d.get("maintenance_limit_ct", 2e-8))
    if not (limit > 0 and math.isfinite(limit)):
        raise InputError("maintenance_limit_ct must be positive", path=path)
    reports = rel(d["reports"])
    return NightlyConfig(inbox=rel(d["inbox"]), reports=reports, history=rel(d["history"]),
                         calibration=rel(d["calibration"]), preset=str(d.get("preset", "paper")),
                         map=rel(d["map"]) if d.get("map") else None, maintenance_limit_ct=limit,
                         log_file=rel(d["log_file"]) if d.get("log_file") else reports / "nightly.log")


class Locked(Exception):
    """Another nightly run holds the lock."""


class _Lock:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(path, "a")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.close()
            raise Locked(str(path)) from None

    def release(self) -> None:
        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()


def process_log(path: Path, cfg: NightlyConfig, cal: Calibration, night: str) -> tuple[dict[str, Any], Detection]:
    """Numbers of one log for the history, and its detection (raises FdtdeError for a bad log).

    Parameters
    ----------
    path : Path
        The log.
    cfg : NightlyConfig
        The pipeline's configuration (map and preset of the bench's logs).
    cal : Calibration
        The calibration the log is evaluated against.
    night : str
        The night the log is filed under (``YYYY-MM-DD``).

    Returns
    -------
    row : dict
        The history row.
    detection : Detection
        The detection, with Ĉ_t ± σ, for the night report's figures.
    """
    run = load_log(path, map=cfg.map, preset=cfg.preset)
    det = cal.evaluate(run, size=True, path=str(path))
    ct, ct_sd = det.size_summary()
    idx = tracking_indices(run["y"] - run["y_d"], run["u"])
    row = {"path": str(path), "night": night, "status": "ok", "t_start_s": float(run.start_ns) / 1e9,
           "t_end_s": float(run.start_ns) / 1e9 + float(run.time[-1]),
           "detector": det.detector, "mu": cal.mu, "alarms": det.alarms, "first_alarm_s": det.first_alarm_s,
           "ct_hat": ct, "ct_hat_std": ct_sd, "rms_error_mm": idx[0], "rms_effort_v": idx[1],
           # drift indicator: the detector statistic's level, in units of mu (as the calibration's)
           "healthy_level": det.level(0.95),
           # alarms raised where the log left the calibration's operating envelope: counted apart
           "alarms_outside": int(det.alarm_outside_calibration.sum()),
           "outside_fraction": det.to_dict()["outside_envelope_fraction"]}
    if det.alarms > row["alarms_outside"]:            # an alarm inside the envelope: which fault, how big
        diag = cal.diagnose(run, path=str(path), detection=det)
        row["diagnosis"] = diag.diagnosis
        best = next((c for c in diag.candidates if c["fault"] == diag.diagnosis), None)
        if best is not None:
            row["diagnosis_size"], row["diagnosis_unit"] = best["size"], best["unit"]
    return row, det


def run_nightly(config: str | Path, *, night: str | None = None, crash_after: int | None = None) -> int:
    """Run the pipeline once.

    Parameters
    ----------
    config : str or Path
        ``nightly.toml``.
    night : str, optional
        Night to file the logs under (default today).
    crash_after : int, optional
        Tests only: kill the process after this many logs.

    Returns
    -------
    int
        The exit code (see the module docstring).
    """
    cfg = load_config(config)
    cfg.reports.mkdir(parents=True, exist_ok=True)
    log = logging.getLogger("fdtde.ops.nightly")
    log.setLevel(logging.INFO)
    handler = logging.FileHandler(cfg.log_file)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    try:
        lock = _Lock(cfg.history.with_name(cfg.history.name + ".lock"))
    except Locked:
        log.info("another nightly run holds the lock; exiting")
        log.removeHandler(handler)
        raise
    try:
        return _run(cfg, night or _dt.date.today().isoformat(), log, crash_after)
    except Exception:
        log.exception("nightly failed")
        raise
    finally:
        lock.release()
        log.removeHandler(handler)
        handler.close()


def _run(cfg: NightlyConfig, night: str, log: logging.Logger, crash_after: int | None) -> int:
    cal = load_calibration(cfg.calibration)
    cal_sha = sha256_of(cfg.calibration)
    if not cfg.inbox.is_dir():
        raise UsageError(f"{cfg.inbox}: the inbox folder does not exist")
    rejected_dir = cfg.inbox / "rejected"
    hist = History(cfg.history)
    new = rejected = 0
    try:
        known_rejected = {r["sha256"] for r in hist.rows("status = 'rejected'")}
        for path in sorted(p for p in cfg.inbox.iterdir() if p.is_file() and p.suffix.lower() in LOG_SUFFIXES):
            sha = sha256_of(path)
            if hist.has(sha):
                if sha in known_rejected:          # recorded, but the move did not happen
                    _set_aside(path, rejected_dir, None)
                continue
            now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            try:
                row, det = process_log(path, cfg, cal, night)
                if det.alarm:                      # its figure, kept for every rebuild of the night's page
                    from fdtde.report.nightly_figures import detection_figure
                    detection_figure(det, path.name, _figure_path(cfg, sha), onset_s=det.onset_s)
                hist.record(dict(row, sha256=sha, processed_at=now, calibration_sha256=cal_sha))
                new += 1
                log.info("processed %s: %d alarm(s), C_t %.3g", path.name, row["alarms"], row["ct_hat"])
            except FdtdeError as exc:
                hist.record({"sha256": sha, "path": str(path), "night": night, "processed_at": now,
                             "status": "rejected", "reason": str(exc), "calibration_sha256": cal_sha})
                _set_aside(path, rejected_dir, str(exc))
                rejected += 1
                log.warning("rejected %s: %s", path.name, exc)
            if crash_after is not None and new + rejected >= crash_after:
                os._exit(99)                        # tests: a kill in the middle of a night
        if new or rejected:
            write_night(hist, cfg, night, cal)
            write_trend(hist, cfg, cal)
    finally:
        hist.close()
    log.info("night %s: %d new, %d rejected", night, new, rejected)
    if rejected:
        return ExitCode.REJECTED
    return ExitCode.OK if new else ExitCode.NOTHING_NEW


def _figure_path(cfg: NightlyConfig, sha: str) -> Path:
    """Where the figure of a log with an alarm is kept between runs (by the log's SHA-256)."""
    return cfg.reports / ".figures" / f"{sha[:16]}.png"


def _set_aside(path: Path, rejected_dir: Path, reason: str | None) -> None:
    rejected_dir.mkdir(exist_ok=True)
    if reason is not None:
        (rejected_dir / f"{path.name}.reason.txt").write_text(reason + "\n", encoding="utf-8")
    shutil.move(str(path), rejected_dir / path.name)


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

    rows = hist.rows("night = ?", [night])
    ok = [r for r in rows if r["status"] == "ok"]
    table = [[Path(r["path"]).name, r["alarms"], r["alarms_outside"], r["outside_fraction"], r["first_alarm_s"],
              r["ct_hat"], r["ct_hat_std"], r["rms_error_mm"], r["rms_effort_v"]] for r in ok]
    rej = [[Path(r["path"]).name, r["reason"]] for r in rows if r["status"] == "rejected"]
    alarmed = [r for r in ok if r["alarms"]]
    worst = max(ok, key=lambda r: r["ct_hat"], default=None)
    text = (f"{len(ok)} log(s) processed, {len(alarmed)} with an alarm ({cal.detector().name}, μ = {cal.mu:.4g}); "
            + (f"largest leakage estimate {worst['ct_hat']:.3g} in {Path(worst['path']).name} "
               f"(maintenance limit {cfg.maintenance_limit_ct:.3g})." if worst else ""))
    outside_alarms = sum(r["alarms_outside"] or 0 for r in ok)
    if outside_alarms:
        text += (f" {outside_alarms} alarm(s) were raised outside the operating envelope the calibration saw "
                 "(column 'outside calibration'): not evidence of a leak.")
    sections = [Section("Logs", text, ["log", "alarms", "outside calibration", "share outside envelope",
                                       "first alarm [s]", "Ĉ_t [m³/(s·Pa½)]", "σ(Ĉ_t)",
                                       "RMS error [mm]", "RMS command [V]"], table, csv="logs.csv")]
    figures = []
    for r in alarmed:
        fig = _figure_path(cfg, r["sha256"])
        if fig.is_file():
            name = Path(r["path"]).name
            figures.append((fig, Figure(f"alarm_{Path(name).stem}.png",
                                        f"{name}: the {r['detector']} statistic against μ = {r['mu']:.4g} "
                                        f"(alarms in orange, the fault onset dotted when the log knows it), "
                                        f"and below the leak-size estimate Ĉ_t ± σ.")))
    if figures:
        sections.append(Section("Logs with an alarm", f"{len(figures)} log(s): "
                                + ", ".join(Path(r["path"]).name for r in alarmed) + ".",
                                figures=[f for _, f in figures]))
    if rej:
        sections.append(Section("Rejected logs", "Moved to the inbox's rejected/ folder with the reason.",
                                ["log", "reason"], rej))
    with tempfile.TemporaryDirectory() as figdir:
        for src, f in figures:
            shutil.copyfile(src, Path(figdir) / f.file)
        return write_report(cfg.reports / night, f"fdtde nightly report, {night}", sections, figures_dir=figdir,
                            intro=f"History {cfg.history.name}, calibration {cfg.calibration.name}.")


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
    from fdtde.report.nightly_figures import trend_figure

    rows = hist.rows("status = 'ok'")
    nights = sorted({r["night"] for r in rows})
    day0 = _dt.date.fromisoformat(nights[0]) if nights else _dt.date.today()
    x = np.array([(_dt.date.fromisoformat(r["night"]) - day0).days + 0.5 * i / max(1, len(rows)) for i, r in
                  enumerate(rows)])
    c = np.array([r["ct_hat"] for r in rows])
    s = np.array([r["ct_hat_std"] for r in rows])
    log_nights = [r["night"] for r in rows]
    fc = forecast(log_nights, [Path(r["path"]).name for r in rows], x, c, s, cfg.maintenance_limit_ct)
    fit = np.asarray(log_nights) >= fc.first_night if fc.first_night else np.zeros(len(rows), bool)
    counts = [sum(1 for r in rows if r["night"] == n and r["alarms"]) for n in nights]
    level = [np.median([r["healthy_level"] for r in rows if r["night"] == n and not r["alarms"]] or [np.nan])
             for n in nights]
    ref = cal.healthy.get("window_max_median")
    with tempfile.TemporaryDirectory() as figdir:
        trend_figure(x, c, s, nights, counts, level, limit=cfg.maintenance_limit_ct, fc=fc,
                     fit_from=float(x[fit].min()) if fit.any() else None, day0=day0.isoformat(),
                     ref_level=ref / cal.mu if ref else None, detector=cal.detector().name,
                     path=Path(figdir) / "trend.png")
        text = f"{len(rows)} log(s) over {len(nights)} night(s). {fc.text}"
        table = [[n, sum(1 for r in rows if r["night"] == n), cnt] for n, cnt in zip(nights, counts)]
        return write_report(cfg.reports / "trend", "fdtde trend across nights",
                            [Section("Leakage, alarms and calibration drift", text, ["night", "logs", "with alarm"],
                                     table, [Figure("trend.png", "Top: the leakage estimate per log with its ±2σ "
                                                    "band and, when there is one, the forecast line over the "
                                                    "stretch it was fitted on; middle: logs with an alarm per "
                                                    "night; bottom: the healthy level of the detector statistic "
                                                    "against the calibration's (a drift towards μ means "
                                                    "recalibrate).")], csv="nights.csv")]
                            + _diagnosis_section(rows, nights, day0, Path(figdir)),
                            figures_dir=figdir)


def _diagnosis_section(rows: list[dict], nights: list[str], day0: _dt.date, figdir: Path) -> list:
    """The trend page's diagnoses: each fault's estimated size over the nights, and a table."""
    from fdtde.report.html import Figure, Section
    from fdtde.report.nightly_figures import fault_sizes_figure
    diag = [r for r in rows if r.get("diagnosis")]
    if not diag:
        return [Section("Diagnoses", "No log had an alarm inside the calibration envelope: nothing to diagnose.")]
    table = [[r["night"], Path(r["path"]).name, r["diagnosis"],
              "" if r.get("diagnosis_size") is None else f"{r['diagnosis_size']:.3g} {r['diagnosis_unit']}"]
             for r in diag]
    by_fault: dict[str, list[tuple[float, float]]] = {}
    for r in diag:
        if r.get("diagnosis_size") is not None:
            x = (_dt.date.fromisoformat(r["night"]) - day0).days
            by_fault.setdefault(f"{r['diagnosis']} [{r['diagnosis_unit']}]", []).append((x, r["diagnosis_size"]))
    figs = []
    if by_fault:
        fault_sizes_figure(by_fault, day0.isoformat(), figdir / "fault_sizes.png")
        figs = [Figure("fault_sizes.png", "Each diagnosed fault's estimated size per log, over the nights.")]
    n_unknown = sum(1 for r in diag if r["diagnosis"] == "unknown")
    text = (f"{len(diag)} log(s) with an alarm were diagnosed over {len(nights)} night(s); "
            f"{n_unknown} unknown (no fault hypothesis explained the change, or two explained it alike).")
    return [Section("Diagnoses", text, ["night", "log", "diagnosis", "size"], table, figs)]
