"""The nightly pipeline: reports, idempotence, crash safety, the lock, bad logs set aside."""

from __future__ import annotations

import fcntl
import re
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from fdtde._util.errors import InputError


CAL = Path(__file__).resolve().parents[1] / "pipelines" / "calibration.json"


def _setup(root: Path, log_dir: Path, corrupt: bool = True) -> Path:
    (root / "inbox").mkdir(parents=True)
    for name in ("h1", "h2", "h3", "leak5", "leak25"):
        shutil.copy(log_dir / f"{name}.mcap", root / "inbox" / f"{name}.mcap")
    if corrupt:
        raw = (log_dir / "h1.mcap").read_bytes()
        (root / "inbox" / "cut.mcap").write_bytes(raw[: len(raw) // 2])
    shutil.copy(CAL, root / "calibration.json")
    cfg = root / "nightly.toml"
    cfg.write_text(
        'inbox = "inbox"\nreports = "reports"\nhistory = "history.sqlite"\n'
        'calibration = "calibration.json"\npreset = "paper"\nmap = ""\nmaintenance_limit_ct = 2e-8\n'
    )
    return cfg


def _nightly(cfg, *extra, env=None):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "nightly", "--config", cfg, "--date", "2026-12-14", *extra],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


def _history(root: Path):
    db = sqlite3.connect(root / "history.sqlite")
    rows = db.execute("SELECT sha256, path, night, status, alarms, ct_hat, reason FROM logs ORDER BY sha256").fetchall()
    db.close()
    return [(r[0], Path(r[1]).name) + r[2:6] + ((r[6] or "").replace(str(root), "<root>"),) for r in rows]


def test_night_report_trend_and_rejects(tmp_path, log_dir):
    cfg = _setup(tmp_path, log_dir)
    proc = _nightly(cfg)
    assert proc.returncode == 8, proc.stderr  # some logs rejected, the rest processed
    assert proc.stdout == "" and proc.stderr == ""  # quiet by default
    night = (tmp_path / "reports" / "2026-12-14" / "summary.md").read_text()
    leak_row = next(line for line in night.splitlines() if line.startswith("| leak5.mcap"))
    assert leak_row.split("|")[2].strip() != "0"  # the leak raised an alarm
    healthy_row = next(line for line in night.splitlines() if line.startswith("| h3.mcap"))
    assert healthy_row.split("|")[2].strip() == "0"
    assert (tmp_path / "reports" / "trend" / "trend.png").stat().st_size > 10_000
    # each log with an alarm has its figure beside index.html, and the page names the log
    page = (tmp_path / "reports" / "2026-12-14" / "index.html").read_text()
    for name in ("leak5", "leak25"):
        fig = tmp_path / "reports" / "2026-12-14" / f"alarm_{name}.png"
        assert fig.stat().st_size > 10_000 and fig.name in page and f"{name}.mcap" in page
    assert not (tmp_path / "reports" / "2026-12-14" / "alarm_h3.png").exists()
    assert (tmp_path / "inbox" / "rejected" / "cut.mcap").exists()
    assert "truncated" in (tmp_path / "inbox" / "rejected" / "cut.mcap.reason.txt").read_text()
    statuses = sorted(r[3] for r in _history(tmp_path))
    assert statuses == ["ok"] * 5 + ["rejected"]
    assert "processed leak5.mcap" in (tmp_path / "reports" / "nightly.log").read_text()
    # the logs with an alarm are diagnosed and the diagnosis kept; the trend page lists it
    db = sqlite3.connect(tmp_path / "history.sqlite")
    diag = dict(db.execute("SELECT path, diagnosis FROM logs WHERE status = 'ok'").fetchall())
    db.close()
    by_name = {Path(k).name: v for k, v in diag.items()}
    assert by_name["h3.mcap"] is None and by_name["leak5.mcap"] is not None
    trend = (tmp_path / "reports" / "trend" / "index.html").read_text()
    assert "Diagnoses" in trend and by_name["leak5.mcap"] in trend
    # each log carries how much of it the calibration's model explains: all of a healthy log, less of a
    # leaking one (the leak's flow is in no term of the model); the shipped calibration predates the
    # figure, so nothing is marked against it
    db = sqlite3.connect(tmp_path / "history.sqlite")
    fits = {Path(p).name: (r2, w) for p, r2, w in db.execute(
        "SELECT path, model_fit_r2, model_fit_worse FROM logs WHERE status = 'ok'").fetchall()}
    db.close()
    healthy = [v[0] for k, v in fits.items() if k.startswith("h")]
    assert len(healthy) == 3 and min(healthy) > 0.99
    assert max(fits["leak5.mcap"][0], fits["leak25.mcap"][0]) < 0.9 < min(healthy)
    assert all(w == 0 for _, w in fits.values())
    assert "model fit R²" in night


def test_second_run_changes_nothing(tmp_path, log_dir):
    cfg = _setup(tmp_path, log_dir)
    _nightly(cfg)
    before = _history(tmp_path)
    report = tmp_path / "reports" / "2026-12-14" / "index.html"
    stamp = report.stat().st_mtime_ns
    proc = _nightly(cfg)
    assert proc.returncode == 7  # nothing new
    assert _history(tmp_path) == before
    assert report.stat().st_mtime_ns == stamp


def test_a_killed_run_is_finished_by_the_next(tmp_path, log_dir):
    ref = tmp_path / "ref"
    _nightly(_setup(ref, log_dir))
    crashed = tmp_path / "crashed"
    cfg = _setup(crashed, log_dir)
    killed = subprocess.run(
        [
            sys.executable,
            str(Path(__file__).parent / "helpers" / "nightly_killed.py"),
            "2",
            "nightly",
            "--config",
            cfg,
            "--date",
            "2026-12-14",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert killed.returncode == 99, killed.stderr  # killed after two logs
    assert len(_history(crashed)) == 2
    assert _nightly(cfg).returncode == 0  # the corrupt log was set aside before the kill
    assert _history(crashed) == _history(ref)
    assert (crashed / "reports" / "2026-12-14" / "summary.md").read_text().count(".mcap |") == (
        ref / "reports" / "2026-12-14" / "summary.md"
    ).read_text().count(".mcap |")


def test_a_concurrent_run_is_refused(tmp_path, log_dir):
    cfg = _setup(tmp_path, log_dir, corrupt=False)
    with open(tmp_path / "history.sqlite.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        proc = _nightly(cfg)
    assert proc.returncode == 9 and "another nightly run" in proc.stderr
    assert not (tmp_path / "history.sqlite").exists()


def test_bad_configuration(tmp_path):
    cfg = tmp_path / "n.toml"
    cfg.write_text('inbox = "i"\nreports = "r"\nhistory = "h"\ncalibration = "c"\ncolour = "red"\n')
    proc = _nightly(cfg)
    assert proc.returncode == 3 and "unknown key(s) colour" in proc.stderr


@pytest.mark.parametrize(
    "text, said",
    [
        ('inbox = 3\nreports = "r"\nhistory = "h"\ncalibration = "c"\n', "inbox must be a string, got int"),
        (
            'inbox = "i"\nreports = "r"\nhistory = "h"\ncalibration = "c"\nmaintenance_limit_ct = "2e-8"\n',
            "maintenance_limit_ct must be a number, got str",
        ),
        (
            'reports = "r"\nhistory = "h"\n[benches.west]\ninbox = "i"\ncalibration = "c"\ncolour = 1\n',
            "bench 'west': unknown key(s) colour",
        ),
        (
            'reports = "r"\nhistory = "h"\n[benches.west]\ninbox = "i"\ncalibration = ["c"]\n',
            "bench 'west': calibration must be a string, got list",
        ),
        ('inbox = "i"\nreports = "r"\ncalibration = "c"\n', "missing key(s) history"),
    ],
)
def test_a_configuration_is_typed_and_refused_by_name(tmp_path, text, said):
    """The keys a file may hold are the configuration classes' fields; each value's type is checked."""
    from fdtde.ops.config import BENCH_KEYS, NightlyConfig, load_config

    assert BENCH_KEYS == {"inbox", "calibration", "preset", "map", "maintenance_limit_ct"}
    assert BENCH_KEYS < {f.name for f in __import__("dataclasses").fields(NightlyConfig)}
    cfg = tmp_path / "n.toml"
    cfg.write_text(text)
    with pytest.raises(InputError, match=re.escape(said)) as exc:
        load_config(cfg)
    assert "n.toml" in str(exc.value)


def test_a_fleet_of_benches_shares_one_history(tmp_path, log_dir):
    """Two benches, each its inbox; one history; pages per bench and a fleet overview ranking them."""
    from fdtde.ops.history import History
    from fdtde.ops.config import load_config
    from fdtde.ops.fleet import fleet_status

    for bench, logs in (("east", ("h1", "h3")), ("west", ("h2", "leak5", "leak25"))):
        (tmp_path / bench).mkdir()
        for name in logs:
            shutil.copy(log_dir / f"{name}.mcap", tmp_path / bench / f"{name}.mcap")
    shutil.copy(CAL, tmp_path / "calibration.json")
    cfg = tmp_path / "nightly.toml"
    cfg.write_text(
        'reports = "reports"\nhistory = "history.sqlite"\npreset = "paper"\n'
        '[benches.east]\ninbox = "east"\ncalibration = "calibration.json"\n'
        '[benches.west]\ninbox = "west"\ncalibration = "calibration.json"\nmaintenance_limit_ct = 2e-8\n'
    )
    proc = _nightly(cfg)
    assert proc.returncode == 0, proc.stderr
    rows = {Path(r[1]).name: r for r in _history(tmp_path)}
    assert len(rows) == 5
    db = sqlite3.connect(tmp_path / "history.sqlite")
    benches = dict(db.execute("SELECT path, bench FROM logs").fetchall())
    db.close()
    assert {Path(p).parent.name: b for p, b in benches.items()} == {"east": "east", "west": "west"}
    for bench in ("east", "west"):
        assert (tmp_path / "reports" / bench / "2026-12-14" / "index.html").is_file()
        assert (tmp_path / "reports" / bench / "trend" / "index.html").is_file()
    overview = (tmp_path / "reports" / "fleet" / "index.html").read_text()
    assert "east" in overview and "west" in overview
    fleet = load_config(cfg)
    h = History(fleet.history)
    status = fleet_status(h, fleet)
    h.close()
    # west holds a 5e-8 leak, above its 2e-8 limit: it needs maintenance first
    assert [s["bench"] for s in status] == ["west", "east"] and status[0]["share_of_limit"] > 1
    assert _nightly(cfg).returncode == 7  # nothing new on either bench
    bad = tmp_path / "bad.toml"
    bad.write_text('reports = "r"\nhistory = "h.sqlite"\n[benches.a]\ninbox = "east"\n')
    p = _nightly(bad)
    assert p.returncode != 0 and "bench 'a': missing key(s) calibration" in p.stderr


def test_the_per_log_work_on_a_dask_cluster_gives_the_same_history(tmp_path, log_dir):
    """scheduler = a LocalCluster: workers process the logs, the coordinator alone writes the history."""
    distributed = pytest.importorskip("distributed")
    from fdtde.ops.nightly import run_nightly

    roots = {}
    for kind in ("local", "dask"):
        root = tmp_path / kind
        roots[kind] = (root, _setup(root, log_dir))
    assert run_nightly(roots["local"][1], night="2026-12-14") == 8  # the cut log is rejected
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        cfg = roots["dask"][1]
        cfg.write_text(cfg.read_text() + f'scheduler = "{cluster.scheduler_address}"\n')
        assert run_nightly(cfg, night="2026-12-14") == 8
    local, dask = (_history(roots[k][0]) for k in ("local", "dask"))
    assert local == dask and len(local) == 6
    for k in ("local", "dask"):
        assert len(list((roots[k][0] / "reports" / ".figures").glob("*.png"))) == 2  # the two leaks


def test_a_long_log_is_diagnosed_on_the_window_before_its_alarm(tmp_path, monkeypatch):
    # a log longer than the calibration's diagnosis.whole_samples is detected chunk by chunk and
    # diagnosed on the window from diagnosis.before_s before its first alarm: the same answer as whole
    from fdtde import api
    from fdtde.calibration.result import load_calibration
    from fdtde.io.mcap.writer import write_run
    from fdtde.ops import per_log
    from fdtde.ops.config import NightlyConfig

    log = tmp_path / "late-leak.mcap"
    write_run(api.simulate(scenario="leak-abrupt", ct0=5e-8, onset_s=75.0, duration_s=90.0, seed=4), log)
    cfg = NightlyConfig(
        inbox=tmp_path,
        reports=tmp_path,
        history=tmp_path / "h.sqlite",
        calibration=CAL,
        preset="paper",
        map=None,
        maintenance_limit_ct=2e-8,
        log_file=tmp_path / "n.log",
    )
    cal = load_calibration(CAL)
    whole, det, _ = per_log.process_log(log, cfg, cal, "2026-12-14")
    assert det.alarm and det.first_alarm_s > 75.0 and whole["diagnosis"] not in (None, "healthy")
    import dataclasses

    from fdtde.diagnosis.settings import DiagnosisSettings

    short = dataclasses.replace(cal, diagnosis=DiagnosisSettings(whole_samples=100))  # honoured from the calibration
    cut, det2, preview = per_log.process_log(log, cfg, short, "2026-12-14")
    assert det2.to_dict() == det.to_dict()
    assert cut == whole  # the diagnosis too
    assert preview.arrays()["statistic"].max() == pytest.approx(det.peak_statistic)
