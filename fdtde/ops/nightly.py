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

A **fleet**: ``nightly.toml`` may name several benches, each a ``[benches.NAME]`` table with its
own ``inbox``, ``calibration``, ``preset``, ``map`` and ``maintenance_limit_ct``, sharing one
``history`` (each row carries its bench) and ``reports`` folder: each bench gets its night and trend
pages under ``reports/NAME/``, and ``reports/fleet/`` ranks the benches by which needs maintenance
first. A configuration without ``[benches]`` is one bench whose pages are at the top of ``reports``.

**Buckets.** ``inbox`` and ``reports`` may be object-store URLs (``s3://bucket/inbox``: see
:mod:`fdtde._util.location`). A bucket inbox is listed, its logs read by range requests and a bad one
moved to ``<inbox>/rejected/``; a bucket's reports are written to a local mirror beside the history
(``<history folder>/.nightly-reports/<bucket and prefix>/``, filled from the bucket on its first run)
and every file the run changed is then put to the bucket, one object each, after the local pages are
complete. The history and the lock stay local files.

Exit codes: 0 new logs processed, 7 nothing new, 8 some logs rejected (the rest processed),
9 another run holds the lock, 1 failure (logged).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import logging
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.errors import ExitCode, FdtdeError, InputError, UsageError
from fdtde._util.files import sha256_of
from fdtde._util.tomlfile import read_toml
from fdtde.calibration.result import Calibration, load_calibration
from fdtde.detect.detection import Detection
from fdtde.detect.stream import SeriesPreview
from fdtde._util.location import Remote, as_path, is_url
from fdtde.io.reader import open_log
from fdtde.ops.history import History

LOG_SUFFIXES = (".mcap", ".csv", ".mat", ".tdms")
_KEYS = {
    "inbox",
    "reports",
    "history",
    "calibration",
    "preset",
    "map",
    "maintenance_limit_ct",
    "log_file",
    "benches",
    "scheduler",
}
_BENCH_KEYS = {"inbox", "calibration", "preset", "map", "maintenance_limit_ct"}


@dataclass(frozen=True)
class NightlyConfig:
    """One bench's configuration; relative paths are relative to the configuration file.

    ``reports`` is where this bench's night and trend pages go (the configuration's ``reports`` for
    a single bench, ``reports/NAME`` in a fleet); ``bench`` is its name (``""`` for a single bench).
    """

    inbox: Path | Remote
    reports: Path
    history: Path
    calibration: Path
    preset: str
    map: Path | None
    maintenance_limit_ct: float
    log_file: Path
    bench: str = ""


@dataclass(frozen=True)
class FleetConfig:
    """``nightly.toml``: the benches, and the history, reports folder and log they share."""

    benches: tuple[NightlyConfig, ...]
    reports: Path
    history: Path
    log_file: Path
    scheduler: str | None = None
    #: the bucket the reports go to (``reports`` is then its local mirror)
    reports_url: Remote | None = None

    @property
    def is_fleet(self) -> bool:
        """The configuration names its benches (``[benches.NAME]``)."""
        return bool(self.benches and self.benches[0].bench)


def load_config(path: str | Path) -> FleetConfig:
    """Read and validate ``nightly.toml`` (one bench, or ``[benches.NAME]`` tables of a fleet)."""
    path = Path(path)
    d = read_toml(path, "nightly configuration")
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_KEYS))})", path=path)
    fleet = d.get("benches")
    need = {"reports", "history"} | (set() if fleet else {"inbox", "calibration"})
    missing = sorted(need - set(d))
    if missing:
        raise InputError(f"missing key(s) {', '.join(missing)}", path=path)
    base = path.resolve().parent

    def rel(v: str) -> Path:
        return (base / v).resolve()

    def place(v: str) -> Path | Remote:
        return as_path(v) if is_url(v) else rel(v)

    history = rel(d["history"])
    reports_url = as_path(d["reports"]) if is_url(d["reports"]) else None
    if isinstance(reports_url, Remote):
        mirror = "".join(c if c.isalnum() or c in "-_." else "_" for c in reports_url.url)
        reports = history.parent / ".nightly-reports" / mirror
    else:
        reports = rel(d["reports"])
    log_file = rel(d["log_file"]) if d.get("log_file") else reports / "nightly.log"

    def bench(name: str, t: dict, where: Path) -> NightlyConfig:
        lacking = sorted({"inbox", "calibration"} - set(t))
        if lacking:
            raise InputError(
                f"{'bench ' + repr(name) + ': ' if name else ''}missing key(s) {', '.join(lacking)}", path=path
            )
        limit = float(t.get("maintenance_limit_ct", d.get("maintenance_limit_ct", 2e-8)))
        if not (limit > 0 and math.isfinite(limit)):
            raise InputError("maintenance_limit_ct must be positive", path=path)
        return NightlyConfig(
            inbox=place(t["inbox"]),
            reports=where,
            history=history,
            calibration=rel(t["calibration"]),
            preset=str(t.get("preset", d.get("preset", "paper"))),
            map=rel(t["map"]) if t.get("map") else None,
            maintenance_limit_ct=limit,
            log_file=log_file,
            bench=name,
        )

    scheduler = str(d["scheduler"]) if d.get("scheduler") else None
    if not fleet:
        return FleetConfig(
            benches=(bench("", d, reports),),
            reports=reports,
            history=history,
            log_file=log_file,
            scheduler=scheduler,
            reports_url=reports_url,  # type: ignore[arg-type]
        )
    if not isinstance(fleet, dict) or not all(isinstance(t, dict) for t in fleet.values()):
        raise InputError("benches must be tables: [benches.NAME] with inbox, calibration, ...", path=path)
    benches = []
    for name, t in fleet.items():
        bad = sorted(set(t) - _BENCH_KEYS)
        if bad:
            raise InputError(
                f"bench {name!r}: unknown key(s) {', '.join(bad)} (known: {', '.join(sorted(_BENCH_KEYS))})", path=path
            )
        if not name or name in ("fleet", ".figures") or "/" in name:
            raise InputError(f"bench name {name!r} is not usable as a folder name", path=path)
        benches.append(bench(name, t, reports / name))
    return FleetConfig(
        benches=tuple(benches),
        reports=reports,
        history=history,
        log_file=log_file,
        scheduler=scheduler,
        reports_url=reports_url,  # type: ignore[arg-type]
    )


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


def process_log(
    path: Path | Remote, cfg: NightlyConfig, cal: Calibration, night: str
) -> tuple[dict[str, Any], Detection, SeriesPreview]:
    """Numbers of one log for the history, its detection and a preview of its series (raises FdtdeError for a bad log).

    The log is read and detected chunk by chunk (:func:`fdtde.io.reader.open_log`), keeping
    summaries and a figure's worth of the series, so a day-long log fits in memory; one with an
    alarm is diagnosed whole up to the calibration's ``diagnosis.whole_samples``, else on the
    window before its first alarm (:func:`fdtde.diagnosis.bank.diagnose`).

    Parameters
    ----------
    path : Path or Remote
        The log (a local file or an object in a store).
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
        The detection, with Ĉ_t ± σ (summaries).
    preview : SeriesPreview
        Its statistic and Ĉ_t ± σ in a few thousand points, for the night report's figure.
    """
    log = open_log(path, map=cfg.map, preset=cfg.preset)
    preview = SeriesPreview()
    acc = {"e2": 0.0, "u2": 0.0, "n": 0, "t_end": 0.0}

    def on_chunk(chunk, cols) -> None:
        preview.add(cols)
        e, u = chunk["y"] - chunk["y_d"], np.asarray(chunk["u"], float)
        acc["e2"] += float(e @ e)
        acc["u2"] += float(u @ u)
        acc["n"] += len(chunk)
        if len(chunk):
            acc["t_end"] = float(chunk.time[-1])

    det = cal.evaluate(log, size=True, path=str(path), keep_series=False, on_chunk=on_chunk)
    summary = det.size_summary()
    assert summary is not None  # evaluated with size=True: the leak size is estimated
    ct, ct_sd = summary
    n = max(acc["n"], 1)
    row = {
        "path": str(path),
        "night": night,
        "status": "ok",
        "t_start_s": float(log.start_ns) / 1e9,
        "t_end_s": float(log.start_ns) / 1e9 + acc["t_end"],
        "detector": det.detector,
        "mu": cal.mu,
        "alarms": det.alarms,
        "first_alarm_s": det.first_alarm_s,
        "ct_hat": ct,
        "ct_hat_std": ct_sd,
        "rms_error_mm": math.sqrt(acc["e2"] / n) * 1e3,
        "rms_effort_v": math.sqrt(acc["u2"] / n),
        # drift indicator: the detector statistic's level, in units of mu (as the calibration's)
        "healthy_level": det.level(0.95),
        # alarms raised where the log left the calibration's operating envelope: counted apart
        "alarms_outside": (n_outside := int(det.alarm_outside_calibration.sum())),
        "outside_fraction": det.outside_envelope_fraction,
        # how much of this log the calibration's model explains, and whether much worse than calibration's
        "model_fit_r2": (det.model_fit or {}).get("r2"),
        "model_fit_worse": bool(
            (det.model_fit or {}).get("worse_than_calibration") or (det.model_fit or {}).get("calibration_below_floor")
        ),
    }
    if det.sensor_faults:  # a signal check's finding comes before any model: named with its signal
        first = det.sensor_faults[0]
        row["diagnosis"] = f"{first.fault} ({first.signal})"
        if first.size is not None:
            row["diagnosis_size"], row["diagnosis_unit"] = first.size, first.unit
    elif det.alarms > n_outside:  # an alarm inside the envelope: which fault, how big
        diag = cal.diagnose(log, path=str(path), detection=det)
        row["diagnosis"] = diag.diagnosis
        best = diag.best
        if best is not None:
            row["diagnosis_size"], row["diagnosis_unit"] = best.size, best.unit
    return row, det, preview


def run_nightly(config: str | Path, *, night: str | None = None) -> int:
    """Run the pipeline once.

    Parameters
    ----------
    config : str or Path
        ``nightly.toml``.
    night : str, optional
        Night to file the logs under (default today).

    Returns
    -------
    int
        The exit code (see the module docstring).
    """
    fleet = load_config(config)
    if fleet.reports_url is not None and not fleet.reports.exists():
        _pull(fleet.reports_url, fleet.reports)  # the mirror's first run: what the bucket holds already
    fleet.reports.mkdir(parents=True, exist_ok=True)
    log = logging.getLogger("fdtde.ops.nightly")
    log.setLevel(logging.INFO)
    handler = logging.FileHandler(fleet.log_file)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    try:
        lock = _Lock(fleet.history.with_name(fleet.history.name + ".lock"))
    except Locked:
        log.info("another nightly run holds the lock; exiting")
        log.removeHandler(handler)
        raise
    try:
        night = night or _dt.date.today().isoformat()
        codes = []
        with _Workers(fleet.scheduler) as work:
            for cfg in fleet.benches:
                codes.append(_run(cfg, night, log, work))
        if fleet.is_fleet:
            write_fleet(fleet)
        if fleet.reports_url is not None:
            n = _push(fleet.reports, fleet.reports_url, skip=fleet.log_file)
            log.info("put %d report file(s) to %s", n, fleet.reports_url)
        if ExitCode.REJECTED in codes:
            return ExitCode.REJECTED
        return ExitCode.OK if ExitCode.OK in codes else ExitCode.NOTHING_NEW
    except Exception:
        log.exception("nightly failed")
        raise
    finally:
        lock.release()
        log.removeHandler(handler)
        handler.close()


def _run(cfg: NightlyConfig, night: str, log: logging.Logger, work: "_Workers") -> int:
    cal = load_calibration(cfg.calibration)
    cal_sha = sha256_of(cfg.calibration)
    _CALIBRATIONS[(str(cfg.calibration), cal_sha)] = cal  # the local work uses this one, not a second load
    if not _inbox_exists(cfg.inbox):
        raise UsageError(f"{cfg.inbox}: the inbox folder does not exist")
    rejected_dir = cfg.inbox / "rejected"
    hist = History(cfg.history)
    new = rejected = 0
    try:
        known_rejected = {r["sha256"] for r in hist.rows("status = 'rejected'")}
        if cfg.bench:
            log.info("bench %s", cfg.bench)
        todo = []
        inbox: list[Any] = list(cfg.inbox.iterdir())
        for path in sorted((p for p in inbox if p.is_file() and p.suffix.lower() in LOG_SUFFIXES), key=str):
            sha = sha256_of(path)
            if hist.has(sha):
                if sha in known_rejected:  # recorded, but the move did not happen
                    _set_aside(path, rejected_dir, None)
                continue
            todo.append((path, sha))
        # the per-log work runs here or on the cluster; the history is written here only, in log order
        for (path, sha), out in zip(todo, work.map(cfg, cal_sha, night, [str(p) for p, _ in todo])):
            now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            if "row" in out:
                row = out["row"]
                if out["png"] is not None:  # its figure, kept for every rebuild of the night's page
                    fig = _figure_path(cfg, sha)
                    fig.parent.mkdir(parents=True, exist_ok=True)
                    tmp = fig.with_name(fig.name + ".tmp")
                    tmp.write_bytes(out["png"])
                    tmp.replace(fig)
                hist.record(dict(row, sha256=sha, processed_at=now, calibration_sha256=cal_sha, bench=cfg.bench))
                new += 1
                log.info("processed %s: %d alarm(s), C_t %.3g", path.name, row["alarms"], row["ct_hat"])
            else:
                hist.record(
                    {
                        "sha256": sha,
                        "path": str(path),
                        "night": night,
                        "processed_at": now,
                        "status": "rejected",
                        "reason": out["error"],
                        "calibration_sha256": cal_sha,
                        "bench": cfg.bench,
                    }
                )
                _set_aside(path, rejected_dir, out["error"])
                rejected += 1
                log.warning("rejected %s: %s", path.name, out["error"])
        if new or rejected:
            write_night(hist, cfg, night, cal)
            write_trend(hist, cfg, cal)
    finally:
        hist.close()
    log.info("night %s%s: %d new, %d rejected", night, f" ({cfg.bench})" if cfg.bench else "", new, rejected)
    if rejected:
        return ExitCode.REJECTED
    return ExitCode.OK if new else ExitCode.NOTHING_NEW


_CALIBRATIONS: dict[tuple[str, str], Calibration] = {}


def work_on_log(path: str, cfg: NightlyConfig, cal_sha: str, night: str) -> dict[str, Any]:
    """One log's work wherever it runs (here or on a Dask worker): its history row and figure.

    Parameters
    ----------
    path : str
        The log (on a file system the worker sees).
    cfg : NightlyConfig
        Its bench's configuration.
    cal_sha : str
        SHA-256 of the calibration file (a worker keeps the calibration it loaded per file and hash).
    night : str
        The night (``YYYY-MM-DD``).

    Returns
    -------
    dict
        ``{"row": ..., "png": bytes | None}``, or ``{"error": one line}`` for a bad log.
    """
    key = (str(cfg.calibration), cal_sha)
    cal = _CALIBRATIONS.get(key)
    if cal is None:
        cal = _CALIBRATIONS.setdefault(key, load_calibration(cfg.calibration))
    try:
        row, det, preview = process_log(as_path(path), cfg, cal, night)
    except FdtdeError as exc:
        return {"error": str(exc)}
    png = None
    if det.alarm:
        from fdtde.ops.nightly_figures import detection_figure

        with tempfile.TemporaryDirectory() as d:
            f = Path(d) / "alarm.png"
            detection_figure(det, Path(path).name, f, onset_s=det.onset_s, preview=preview)
            png = f.read_bytes()
    return {"row": row, "png": png}


class _Workers:
    """Where the per-log work runs: in this process, or on the Dask scheduler of ``nightly.toml``."""

    def __init__(self, scheduler: str | None) -> None:
        self.scheduler = scheduler
        self.client: Any = None

    def __enter__(self) -> "_Workers":
        if self.scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise UsageError("scheduler needs dask.distributed: pip install 'fdtde[dask]'") from None
            try:
                self.client = Client(self.scheduler, timeout="5s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler at {self.scheduler} ({exc})") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()

    def map(self, cfg: NightlyConfig, cal_sha: str, night: str, paths: list[str]):
        """Results of :func:`work_on_log` for ``paths``, in their order (lazily when local)."""
        if self.client is None or not paths:
            return (work_on_log(p, cfg, cal_sha, night) for p in paths)
        futures = self.client.map(work_on_log, paths, cfg=cfg, cal_sha=cal_sha, night=night, pure=False)
        return self.client.gather(futures)


def _figure_path(cfg: NightlyConfig, sha: str) -> Path:
    """Where the figure of a log with an alarm is kept between runs (by the log's SHA-256)."""
    return cfg.reports / ".figures" / f"{sha[:16]}.png"


def _inbox_exists(inbox: Path | Remote) -> bool:
    if isinstance(inbox, Remote):  # a prefix with no object in it is an empty inbox, if its bucket exists
        return inbox.exists() or Remote(inbox.url.split("://")[0] + "://" + inbox.key.split("/")[0]).exists()
    return inbox.is_dir()


def _set_aside(path: Any, rejected_dir: Any, reason: str | None) -> None:
    if isinstance(path, Remote):
        if reason is not None:
            (rejected_dir / f"{path.name}.reason.txt").write_text(reason + "\n")
        path.move_to(rejected_dir / path.name)
        return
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

    rows = hist.rows("night = ? AND COALESCE(bench, '') = ?", [night, cfg.bench])
    ok = [r for r in rows if r["status"] == "ok"]
    table = [
        [
            Path(r["path"]).name,
            r["alarms"],
            r["alarms_outside"],
            r["outside_fraction"],
            r["first_alarm_s"],
            r["ct_hat"],
            r["ct_hat_std"],
            r["rms_error_mm"],
            r["rms_effort_v"],
            r["model_fit_r2"],
            "MUCH WORSE"
            if r["model_fit_worse"]
            else ("as calibrated" if r["model_fit_r2"] is not None else "not measured"),
        ]
        for r in ok
    ]
    rej = [[Path(r["path"]).name, r["reason"]] for r in rows if r["status"] == "rejected"]
    alarmed = [r for r in ok if r["alarms"]]
    worst = max(ok, key=lambda r: r["ct_hat"], default=None)
    text = f"{len(ok)} log(s) processed, {len(alarmed)} with an alarm ({cal.detector.name}, μ = {cal.mu:.4g}); " + (
        f"largest leakage estimate {worst['ct_hat']:.3g} in {Path(worst['path']).name} "
        f"(maintenance limit {cfg.maintenance_limit_ct:.3g})."
        if worst
        else ""
    )
    worse = [Path(r["path"]).name for r in ok if r["model_fit_worse"]]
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
    outside_alarms = sum(r["alarms_outside"] or 0 for r in ok)
    if outside_alarms:
        text += (
            f" {outside_alarms} alarm(s) were raised outside the operating envelope the calibration saw "
            "(column 'outside calibration'): not evidence of a leak."
        )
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
        fig = _figure_path(cfg, r["sha256"])
        if fig.is_file():
            name = Path(r["path"]).name
            figures.append(
                (
                    fig,
                    Figure(
                        f"alarm_{Path(name).stem}.png",
                        f"{name}: the {r['detector']} statistic against μ = {r['mu']:.4g} "
                        f"(alarms in orange, the fault onset dotted when the log knows it), "
                        f"and below the leak-size estimate Ĉ_t ± σ.",
                    ),
                )
            )
    if figures:
        sections.append(
            Section(
                "Logs with an alarm",
                f"{len(figures)} log(s): " + ", ".join(Path(r["path"]).name for r in alarmed) + ".",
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
    nights = sorted({r["night"] for r in rows})
    day0 = _dt.date.fromisoformat(nights[0]) if nights else _dt.date.today()
    x = np.array(
        [(_dt.date.fromisoformat(r["night"]) - day0).days + 0.5 * i / max(1, len(rows)) for i, r in enumerate(rows)]
    )
    c = np.array([r["ct_hat"] for r in rows])
    s = np.array([r["ct_hat_std"] for r in rows])
    log_nights = [r["night"] for r in rows]
    fc = forecast(log_nights, [Path(r["path"]).name for r in rows], x, c, s, cfg.maintenance_limit_ct)
    fit = np.asarray(log_nights) >= fc.first_night if fc.first_night else np.zeros(len(rows), bool)
    counts = [sum(1 for r in rows if r["night"] == n and r["alarms"]) for n in nights]
    level = [
        np.median([r["healthy_level"] for r in rows if r["night"] == n and not r["alarms"]] or [np.nan]) for n in nights
    ]
    ref = cal.healthy.window_max_median
    x_plot, xlabel = _one_night_axis(rows) if len(nights) == 1 else (x, None)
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
        table = [[n, sum(1 for r in rows if r["night"] == n), cnt] for n, cnt in zip(nights, counts)]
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
            + _diagnosis_section(rows, nights, day0, Path(figdir)),
            figures_dir=figdir,
        )


def _one_night_axis(rows: list[dict]) -> tuple[np.ndarray, str]:
    """The logs of one night on their own time axis (seconds to hours, as they span), else in their order."""
    t = np.array([np.nan if r.get("t_start_s") is None else float(r["t_start_s"]) for r in rows], float)
    if len(t) > 1 and np.isfinite(t).all() and np.ptp(t) > 0:
        span = float(np.ptp(t))
        unit, scale = next(
            (u, k) for u, k in (("hours", 3600.0), ("minutes", 60.0), ("seconds", 1.0)) if span >= 2 * k or k == 1.0
        )
        return (t - t.min()) / scale, f"{unit} since the night's first log"
    return np.arange(len(rows), dtype=float), "log, in the order processed (the logs carry no start time)"


def _diagnosis_section(rows: list[dict], nights: list[str], day0: _dt.date, figdir: Path) -> list:
    """The trend page's diagnoses: each fault's estimated size over the nights, and a table."""
    from fdtde.report.html import Figure, Section
    from fdtde.ops.nightly_figures import fault_sizes_figure

    diag = [r for r in rows if r.get("diagnosis")]
    if not diag:
        return [Section("Diagnoses", "No log had an alarm inside the calibration envelope: nothing to diagnose.")]
    table = [
        [
            r["night"],
            Path(r["path"]).name,
            r["diagnosis"],
            "" if r.get("diagnosis_size") is None else f"{r['diagnosis_size']:.3g} {r['diagnosis_unit']}",
        ]
        for r in diag
    ]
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
    text = (
        f"{len(diag)} log(s) with an alarm were diagnosed over {len(nights)} night(s); "
        f"{n_unknown} unknown (no fault hypothesis explained the change, or two explained it alike)."
    )
    return [Section("Diagnoses", text, ["night", "log", "diagnosis", "size"], table, figs)]


def fleet_status(hist: History, fleet: FleetConfig) -> list[dict[str, Any]]:
    """Each bench's standing, the one that needs maintenance first first.

    The order: a bench already at or above its limit, then by the nights until the forecast
    reaches it (sooner first), then by the latest Ĉ_t as a share of its limit.

    Parameters
    ----------
    hist : History
        The shared history.
    fleet : FleetConfig
        The benches.

    Returns
    -------
    list of dict
        ``bench, logs, nights, last_night, alarms_last_night, ct_latest, limit, share_of_limit,
        forecast, diagnosis``.
    """
    from fdtde.ops.trend import forecast

    out: list[dict[str, Any]] = []
    for cfg in fleet.benches:
        rows = hist.rows("status = 'ok' AND COALESCE(bench, '') = ?", [cfg.bench])
        nights = sorted({r["night"] for r in rows})
        if not rows:
            out.append(
                {
                    "bench": cfg.bench,
                    "logs": 0,
                    "nights": 0,
                    "last_night": None,
                    "alarms_last_night": 0,
                    "ct_latest": None,
                    "limit": cfg.maintenance_limit_ct,
                    "share_of_limit": None,
                    "forecast": "no logs yet",
                    "diagnosis": None,
                    "_key": (3, math.inf, 0.0),
                }
            )
            continue
        day0 = _dt.date.fromisoformat(nights[0])
        x = np.array(
            [(_dt.date.fromisoformat(r["night"]) - day0).days + 0.5 * i / len(rows) for i, r in enumerate(rows)]
        )
        c = np.array([r["ct_hat"] for r in rows])
        fc = forecast(
            [r["night"] for r in rows],
            [Path(r["path"]).name for r in rows],
            x,
            c,
            np.array([r["ct_hat_std"] for r in rows]),
            cfg.maintenance_limit_ct,
        )
        last = [r for r in rows if r["night"] == nights[-1]]
        share = float(c[-1] / cfg.maintenance_limit_ct)
        diag = next((r["diagnosis"] for r in reversed(rows) if r.get("diagnosis")), None)
        days_left = (fc.reach_day - x[-1]) if fc.reach_day is not None else math.inf
        key = (0 if fc.exceeded else 1 if math.isfinite(days_left) else 2, days_left, -share)
        out.append(
            {
                "bench": cfg.bench,
                "logs": len(rows),
                "nights": len(nights),
                "last_night": nights[-1],
                "alarms_last_night": sum(1 for r in last if r["alarms"]),
                "ct_latest": float(c[-1]),
                "limit": cfg.maintenance_limit_ct,
                "share_of_limit": share,
                "forecast": fc.text,
                "diagnosis": diag,
                "_key": key,
            }
        )
    out.sort(key=lambda r: r.pop("_key"))
    return out


def write_fleet(fleet: FleetConfig) -> Path:
    """The fleet overview ``reports/fleet/``: every bench, the one that needs maintenance first first.

    Parameters
    ----------
    fleet : FleetConfig
        The benches.

    Returns
    -------
    Path
        The overview folder.
    """
    from fdtde.report.html import Section, write_report

    hist = History(fleet.history)
    try:
        status = fleet_status(hist, fleet)
    finally:
        hist.close()
    table = [
        [
            s["bench"],
            s["logs"],
            s["last_night"] or "",
            s["alarms_last_night"],
            "" if s["ct_latest"] is None else f"{s['ct_latest']:.3g}",
            "" if s["share_of_limit"] is None else f"{s['share_of_limit']:.0%}",
            s["diagnosis"] or "",
            s["forecast"],
        ]
        for s in status
    ]
    first = status[0] if status else None
    text = (
        f"{len(status)} bench(es). "
        + (f"Maintenance first: **{first['bench']}** ({first['forecast']})" if first and first["logs"] else "")
        + " Each bench's pages: reports/NAME/trend/ and reports/NAME/NIGHT/."
    )
    return write_report(
        fleet.reports / "fleet",
        "fdtde fleet overview",
        [
            Section(
                "Benches, the one that needs maintenance first first",
                text,
                [
                    "bench",
                    "logs",
                    "last night",
                    "alarms last night",
                    "latest Ĉ_t",
                    "of limit",
                    "last diagnosis",
                    "forecast",
                ],
                table,
                csv="benches.csv",
            )
        ],
    )


#: in a bucket's local mirror: each file's size and modification time when it was last put to the bucket
PUSHED = ".pushed.json"


def _files_state(root: Path) -> dict[str, list[int]]:
    """Every file below ``root`` (by relative name) with its size and modification time."""
    return {
        f.relative_to(root).as_posix(): [f.stat().st_size, f.stat().st_mtime_ns]
        for f in root.rglob("*")
        if f.is_file() and f.name != PUSHED and not f.name.endswith(".tmp")
    }


def _push(root: Path, bucket: Remote, *, skip: Path | None = None) -> int:
    """Put the files below ``root`` that the bucket does not have as they are now (same relative keys).

    What was put is kept in ``root/.pushed.json`` (written after the puts), so a run killed before or
    during its puts has them made by the next run.
    """
    manifest = root / PUSHED
    try:
        pushed = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        pushed = {}
    skipped = skip.relative_to(root).as_posix() if skip is not None and skip.is_relative_to(root) else None
    n = 0
    now = _files_state(root)
    for rel, state in sorted(now.items()):
        if pushed.get(rel) == state or rel == skipped:
            continue
        (bucket / rel).upload(root / rel)
        pushed[rel] = state
        n += 1
    if skipped is not None and skipped in now:
        (bucket / skipped).upload(root / skipped)  # the run's log, up to here
    tmp = manifest.with_name(PUSHED + ".tmp")
    tmp.write_text(json.dumps(pushed, sort_keys=True), encoding="utf-8")
    tmp.replace(manifest)
    return n


def _pull(bucket: Remote, root: Path) -> None:
    """Fill a new local mirror with what the bucket's reports prefix holds (figures, earlier nights)."""
    tmp = root.with_name(root.name + ".pulling")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    if bucket.exists():
        for key in bucket.fs.find(bucket.key):
            rel = key[len(bucket.key.rstrip("/")) + 1 :]
            dest = tmp / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            bucket.fs.get_file(key, str(dest))
    (tmp / PUSHED).write_text(json.dumps(_files_state(tmp), sort_keys=True), encoding="utf-8")
    tmp.replace(root)
