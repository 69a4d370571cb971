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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdtde.commands import sha256_of
from fdtde.detect.base import threshold_alarms
from fdtde.detect.calibration import load_calibration
from fdtde.detect.leakage import LeakageDetector
from fdtde.errors import FdtdeError, InputError, UsageError
from fdtde.history import History
from fdtde.io.load import load_log
from fdtde.io.tomlfile import read_toml
from fdtde.model.params import preset_from_dict
from fdtde.residual import compute_residual, estimator_from_dict

EXIT_OK, EXIT_NOTHING_NEW, EXIT_REJECTED, EXIT_LOCKED, EXIT_FAILURE = 0, 7, 8, 9, 1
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


def process_log(path: Path, cfg: NightlyConfig, cal, night: str) -> dict[str, Any]:
    """Numbers of one log for the history (raises FdtdeError for a bad log)."""
    run, _ = load_log(path, map_file=cfg.map, preset=cfg.preset)
    model = preset_from_dict(cal.model, source="calibration")
    res = compute_residual(run, preset=model, estimator=estimator_from_dict(cal.estimator), path=str(path))
    det = cal.detector()
    leak = det if isinstance(det, LeakageDetector) else LeakageDetector(bias=0.0)
    c, sd = leak.statistic_and_std(res)            # Ĉ_t − bias, one filter run
    z = c if leak is det else det.statistic(res)
    al = threshold_alarms(res.time, z, cal.mu, settle_s=cal.settle_s)
    late = res.time >= res.time[-1] - 5.0          # the estimate over the last 5 s of the log
    return {"path": str(path), "night": night, "status": "ok", "t_start_s": float(run.start_ns) / 1e9,
            "t_end_s": float(run.start_ns) / 1e9 + float(run.time[-1]),
            "detector": det.name, "mu": cal.mu, "alarms": int(al.times.size), "first_alarm_s": al.first,
            "ct_hat": float(np.mean(c[late])), "ct_hat_std": float(np.mean(sd[late])),
            "rms_error_mm": float(np.sqrt(np.mean((run["y"] - run["y_d"]) ** 2)) * 1e3),
            "rms_effort_v": float(np.sqrt(np.mean(run["u"] ** 2))),
            # drift indicator: the detector statistic's level, in units of mu (as the calibration's)
            "healthy_level": float(np.quantile(z[res.time >= cal.settle_s], 0.95) / cal.mu)}


def run_nightly(config: str | Path, *, night: str | None = None, crash_after: int | None = None) -> int:
    """Run the pipeline once; returns the exit code (see the module docstring)."""
    cfg = load_config(config)
    cfg.reports.mkdir(parents=True, exist_ok=True)
    log = logging.getLogger("fdtde.nightly")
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
                row = process_log(path, cfg, cal, night)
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
        return EXIT_REJECTED
    return EXIT_OK if new else EXIT_NOTHING_NEW


def _set_aside(path: Path, rejected_dir: Path, reason: str | None) -> None:
    rejected_dir.mkdir(exist_ok=True)
    if reason is not None:
        (rejected_dir / f"{path.name}.reason.txt").write_text(reason + "\n", encoding="utf-8")
    shutil.move(str(path), rejected_dir / path.name)


def write_night(hist: History, cfg: NightlyConfig, night: str, cal) -> Path:
    """The night's report, from the history rows of that night."""
    from fdtde.report.html import Section, write_report

    rows = hist.rows("night = ?", [night])
    ok = [r for r in rows if r["status"] == "ok"]
    table = [[Path(r["path"]).name, r["alarms"], r["first_alarm_s"], r["ct_hat"], r["ct_hat_std"],
              r["rms_error_mm"], r["rms_effort_v"]] for r in ok]
    rej = [[Path(r["path"]).name, r["reason"]] for r in rows if r["status"] == "rejected"]
    alarms = sum(1 for r in ok if r["alarms"])
    worst = max(ok, key=lambda r: r["ct_hat"], default=None)
    text = (f"{len(ok)} log(s) processed, {alarms} with an alarm ({cal.detector().name}, μ = {cal.mu:.4g}); "
            + (f"largest leakage estimate {worst['ct_hat']:.3g} in {Path(worst['path']).name} "
               f"(maintenance limit {cfg.maintenance_limit_ct:.3g})." if worst else ""))
    sections = [Section("Logs", text, ["log", "alarms", "first alarm [s]", "Ĉ_t [m³/(s·Pa½)]", "σ(Ĉ_t)",
                                       "RMS error [mm]", "RMS command [V]"], table, csv="logs.csv")]
    if rej:
        sections.append(Section("Rejected logs", "Moved to the inbox's rejected/ folder with the reason.",
                                ["log", "reason"], rej))
    return write_report(cfg.reports / night, f"fdtde nightly report, {night}", sections,
                        intro=f"History {cfg.history.name}, calibration {cfg.calibration.name}.")


def write_trend(hist: History, cfg: NightlyConfig, cal) -> Path:
    """The trend page across nights: Ĉ_t with its band and forecast, alarms, calibration drift."""
    import tempfile

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fdtde.report.html import Figure, Section, write_report

    rows = hist.rows("status = 'ok'")
    nights = sorted({r["night"] for r in rows})
    day0 = _dt.date.fromisoformat(nights[0]) if nights else _dt.date.today()
    x = np.array([(_dt.date.fromisoformat(r["night"]) - day0).days + 0.5 * i / max(1, len(rows)) for i, r in
                  enumerate(rows)])
    c = np.array([r["ct_hat"] for r in rows])
    s = np.array([r["ct_hat_std"] for r in rows])
    forecast = None
    with tempfile.TemporaryDirectory() as figdir:
        fig, axes = plt.subplots(3, 1, figsize=(9, 8))
        ax = axes[0]
        ax.fill_between(x, c - 2 * s, c + 2 * s, alpha=0.3, label="±2σ")
        ax.plot(x, c, "o-", ms=3, label="Ĉ_t per log")
        ax.axhline(cfg.maintenance_limit_ct, color="tab:red", ls="--", label="maintenance limit")
        if len(np.unique(x)) >= 2:
            k, b = np.polyfit(x, c, 1)
            if k > 0:
                forecast = (cfg.maintenance_limit_ct - b) / k
                xs = np.linspace(x.min(), max(x.max(), forecast), 50)
                ax.plot(xs, k * xs + b, "k:", label=f"linear trend: limit at day {forecast:.1f}")
        ax.set_ylabel("Ĉ_t [m³/(s·Pa½)]")
        ax.set_xlabel(f"days since {day0.isoformat()}")
        ax.legend(fontsize=7)
        counts = [sum(1 for r in rows if r["night"] == n and r["alarms"]) for n in nights]
        axes[1].bar(nights, counts, label="logs with an alarm")
        axes[1].set_ylabel("logs with an alarm [1]")
        axes[1].legend(fontsize=7)
        level = [np.median([r["healthy_level"] for r in rows if r["night"] == n and not r["alarms"]] or [np.nan])
                 for n in nights]
        axes[2].plot(nights, level, "o-", label="0.95 quantile of the statistic, logs without alarm")
        ref = cal.healthy.get("window_max_median")
        if ref:
            axes[2].axhline(ref / cal.mu, color="tab:gray", ls="--",
                            label="calibration: median 1 s maximum of the statistic")
        axes[2].axhline(1.0, color="tab:red", ls=":", label="threshold μ")
        axes[2].set_ylabel(f"{cal.detector().name} statistic / μ [1]")
        axes[2].legend(fontsize=7)
        for a in axes[1:]:
            a.tick_params(axis="x", labelrotation=30, labelsize=7)
        fig.tight_layout()
        fig.savefig(Path(figdir) / "trend.png", dpi=100)
        plt.close(fig)
        text = (f"{len(rows)} log(s) over {len(nights)} night(s). "
                + (f"At the current trend Ĉ_t reaches the maintenance limit {cfg.maintenance_limit_ct:.3g} "
                   f"{forecast:.1f} days after {day0.isoformat()}." if forecast is not None else
                   "No rising trend of Ĉ_t to forecast."))
        table = [[n, sum(1 for r in rows if r["night"] == n), cnt] for n, cnt in zip(nights, counts)]
        return write_report(cfg.reports / "trend", "fdtde trend across nights",
                            [Section("Leakage, alarms and calibration drift", text, ["night", "logs", "with alarm"],
                                     table, [Figure("trend.png", "Top: the leakage estimate per log with its ±2σ "
                                                    "band and the linear forecast to the maintenance limit; "
                                                    "middle: logs with an alarm per night; bottom: the healthy "
                                                    "level of the detector statistic against the calibration's "
                                                    "(a drift towards μ means recalibrate).")], csv="nights.csv")],
                            figures_dir=figdir)
