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
import logging
import shutil
from pathlib import Path
from typing import Any

from fdtde._util.errors import ExitCode, UsageError
from fdtde._util.executor import Executor
from fdtde._util.files import sha256_of
from fdtde._util.location import Remote
from fdtde.calibration.result import load_calibration
from fdtde.ops.config import LOG_SUFFIXES, NightlyConfig, load_config
from fdtde.ops.fleet import write_fleet
from fdtde.ops.history import History
from fdtde.ops.pages import figure_path, write_night, write_trend
from fdtde.ops.per_log import CALIBRATIONS, work_on_log
from fdtde.ops.sync import pull, push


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
        pull(fleet.reports_url, fleet.reports)  # the mirror's first run: what the bucket holds already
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
        with Executor(workers=1, scheduler=fleet.scheduler, option="scheduler") as work:
            for cfg in fleet.benches:
                codes.append(_run(cfg, night, log, work))
        if fleet.is_fleet:
            write_fleet(fleet)
        if fleet.reports_url is not None:
            n = push(fleet.reports, fleet.reports_url, skip=fleet.log_file)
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


def _run(cfg: NightlyConfig, night: str, log: logging.Logger, work: Executor) -> int:
    cal = load_calibration(cfg.calibration)
    cal_sha = sha256_of(cfg.calibration)
    CALIBRATIONS[(str(cfg.calibration), cal_sha)] = cal  # the local work uses this one, not a second load
    if not _inbox_exists(cfg.inbox):
        raise UsageError(f"{cfg.inbox}: the inbox folder does not exist")
    rejected_dir = cfg.inbox / "rejected"
    hist = History(cfg.history)
    new = rejected = 0
    try:
        known_rejected = {r.sha256 for r in hist.rows("status = 'rejected'")}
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
        outs = work.map(work_on_log, [str(p) for p, _ in todo], cfg=cfg, cal_sha=cal_sha, night=night, on_lost=_lost)
        for (path, sha), out in zip(todo, outs):
            now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            if "row" in out:
                row = out["row"]
                if out["png"] is not None:  # its figure, kept for every rebuild of the night's page
                    fig = figure_path(cfg, sha)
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


def _lost(exc: BaseException) -> dict[str, Any]:
    """A lost worker is no fault of its log: the run fails (logged) and the next one does the work."""
    raise exc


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
