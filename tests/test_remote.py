"""Logs, inboxes and reports in an object store: a real S3 API (moto's server, tests/s3server.py) on loopback.

The store runs in this process, reached by s3fs over HTTP like any S3 endpoint; subprocesses reach it
through ``AWS_ENDPOINT_URL``.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("s3fs", reason="S3 tests need s3fs and moto (pip install '.[test]')")
pytest.importorskip("moto.server", reason="S3 tests need moto with flask (pip install '.[test]')")

from fdtde._util.location import Remote, as_path, is_url  # noqa: E402
from fdtde.io.mcap.index import _index_records, summary_index  # noqa: E402
from fdtde.io.reader import open_log  # noqa: E402
from s3server import s3_server  # noqa: E402

CAL = Path(__file__).resolve().parents[1] / "pipelines" / "calibration.json"


@pytest.fixture(scope="module")
def s3():
    """moto's S3 server on a free loopback port: the s3fs file system on it and a subprocess's environment."""
    with s3_server() as (fs, env):
        yield fs, env


@pytest.fixture(scope="module")
def bucket(s3, log_dir):
    fs, _ = s3
    fs.mkdir("logs")
    for name in ("h1", "h2", "h3", "leak5"):
        fs.put_file(str(log_dir / f"{name}.mcap"), f"logs/{name}.mcap")
    raw = (log_dir / "h1.mcap").read_bytes()
    fs.pipe_file("logs/cut.mcap", raw[: len(raw) // 2])
    return "s3://logs"


def _fdtde(env, *args):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True, env=env, timeout=300
    )


def test_urls_are_told_from_paths():
    assert is_url("s3://b/k.mcap") and is_url("memory://x/y") and is_url("gs://b/k")
    assert not is_url("k.mcap") and not is_url(Path("s3:/b/k")) and not is_url("C://x") and not is_url("file:///tmp/x")
    assert as_path("file:///tmp/x.mcap") == Path("/tmp/x.mcap")


def test_the_summary_index_is_the_walked_index(log_dir):
    """What an object in a store is indexed by (the file's summary) equals the local walk of its top level."""
    for name in ("h1", "leak5"):
        a, b = summary_index(log_dir / f"{name}.mcap"), _index_records(log_dir / f"{name}.mcap")
        assert a is not None and b is not None
        assert a.chunks == b.chunks and a.metadata == b.metadata and a.chunk_channels == b.chunk_channels
        assert len(a.chunks) > 10


def test_a_log_in_s3_reads_as_the_local_file_by_range_requests(s3, bucket, log_dir, monkeypatch):
    fs, _ = s3
    fetched: list[tuple[int, int]] = []
    real = Remote.read_range

    def counting(self, start, end):
        fetched.append((start, end))
        return real(self, start, end)

    monkeypatch.setattr(Remote, "read_range", counting)
    monkeypatch.setattr(Remote, "read_bytes", lambda self: pytest.fail("a whole-object read"))
    for extra in (True, False):
        fetched.clear()
        remote = open_log(f"{bucket}/leak5.mcap", extra=extra)
        local = open_log(log_dir / "leak5.mcap", extra=extra)
        assert remote.streamed and str(remote.path) == f"{bucket}/leak5.mcap"
        r, l_ = remote.read(), local.read()
        assert r.metadata == l_.metadata and r.start_ns == l_.start_ns
        assert sorted(r.signals) == sorted(l_.signals)
        for k in l_.signals:
            np.testing.assert_array_equal(r.signals[k], l_.signals[k])
        size = (log_dir / "leak5.mcap").stat().st_size
        got = sum(e - s for s, e in fetched)
        # ranges, never the whole object in one: the summary, the metadata, the first chunk, then the
        # groups of chunks (each one request for its span, the extras' chunks between included)
        assert all(e - s < size for s, e in fetched) and 4 <= len(fetched) <= 12, fetched
        assert got <= 1.1 * size, (got, size)


def test_detect_and_calibrate_take_s3_urls(s3, bucket, log_dir, tmp_path):
    _, env = s3
    cal = tmp_path / "cal.json"
    proc = _fdtde(env, "calibrate", f"{bucket}/h1.mcap", f"{bucket}/h2.mcap", "-o", cal)
    assert proc.returncode == 0, proc.stderr
    local_cal = tmp_path / "local.json"
    assert _fdtde(env, "calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "-o", local_cal).returncode == 0
    a, b = json.loads(cal.read_text()), json.loads(local_cal.read_text())
    assert a["mu"] == b["mu"] and a["detector"] == b["detector"]
    # provenance names the objects, with the same content hashes as the local files
    sha = [x["sha256"] for x in a["inputs"]]
    assert sha == [x["sha256"] for x in b["inputs"]] and all(len(h) == 64 for h in sha)
    assert [x["path"] for x in a["inputs"]] == [f"{bucket}/h1.mcap", f"{bucket}/h2.mcap"]
    assert [x["samples"] for x in a["inputs"]] == [x["samples"] for x in b["inputs"]]
    det = json.loads(_fdtde(env, "detect", f"{bucket}/leak5.mcap", "--calibration", cal, "--json").stdout)
    ref = json.loads(_fdtde(env, "detect", log_dir / "leak5.mcap", "--calibration", cal, "--json").stdout)
    assert det["alarms"] == ref["alarms"] > 0 and det["first_alarm_s"] == ref["first_alarm_s"]


def test_bad_objects_fail_in_one_line_naming_the_url(s3, bucket, tmp_path):
    _, env = s3
    for url, code, words in (
        (f"{bucket}/cut.mcap", 3, ("s3://logs/cut.mcap", "truncated")),
        (f"{bucket}/absent.mcap", 3, ("s3://logs/absent.mcap", "no such object")),
    ):
        proc = _fdtde(env, "detect", url, "--calibration", CAL, "--json")
        assert proc.returncode == code, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert all(w in lines[0] for w in words), lines[0]
        assert "fdtde-remote-" not in lines[0]  # the local copy is never named


def test_an_empty_bucket_inbox_is_nothing_new(s3, tmp_path):
    fs, env = s3
    fs.mkdir("empty-inbox")
    shutil.copy(CAL, tmp_path / "calibration.json")
    cfg = tmp_path / "nightly.toml"
    cfg.write_text(
        'inbox = "s3://empty-inbox/bench"\nreports = "reports"\nhistory = "history.sqlite"\n'
        'calibration = "calibration.json"\n'
    )
    proc = _fdtde(env, "nightly", "--config", cfg, "--date", "2026-12-14")
    assert proc.returncode == 7 and "Traceback" not in proc.stderr, proc.stderr
    cfg.write_text(cfg.read_text().replace("s3://empty-inbox/bench", "s3://no-such-bucket/bench"))
    proc = _fdtde(env, "nightly", "--config", cfg, "--date", "2026-12-14")
    assert proc.returncode == 2 and "the inbox folder does not exist" in proc.stderr, proc.stderr


def test_a_nightly_whose_inbox_and_reports_are_buckets(s3, log_dir, tmp_path):
    fs, env = s3
    fs.mkdir("bench-inbox")
    fs.mkdir("bench-reports")
    for name in ("h3", "leak5"):
        fs.put_file(str(log_dir / f"{name}.mcap"), f"bench-inbox/night/{name}.mcap")
    raw = (log_dir / "h1.mcap").read_bytes()
    fs.pipe_file("bench-inbox/night/cut.mcap", raw[: len(raw) // 2])
    shutil.copy(CAL, tmp_path / "calibration.json")
    cfg = tmp_path / "nightly.toml"
    cfg.write_text(
        'inbox = "s3://bench-inbox/night"\nreports = "s3://bench-reports/eha"\nhistory = "history.sqlite"\n'
        'calibration = "calibration.json"\npreset = "paper"\nmaintenance_limit_ct = 2e-8\n'
    )
    run = lambda: _fdtde(env, "nightly", "--config", cfg, "--date", "2026-12-14")  # noqa: E731
    proc = run()
    assert proc.returncode == 8, proc.stderr  # the cut log rejected, the rest processed
    # the reports are objects in the bucket, the bad log moved aside in the inbox's bucket
    summary = fs.cat_file("bench-reports/eha/2026-12-14/summary.md").decode()
    leak_row = next(line for line in summary.splitlines() if line.startswith("| leak5.mcap"))
    assert leak_row.split("|")[2].strip() != "0"
    assert next(line for line in summary.splitlines() if line.startswith("| h3.mcap")).split("|")[2].strip() == "0"
    assert fs.size("bench-reports/eha/trend/trend.png") > 10_000
    assert fs.exists("bench-reports/eha/2026-12-14/alarm_leak5.png")
    assert "processed leak5.mcap" in fs.cat_file("bench-reports/eha/nightly.log").decode()
    assert fs.exists("bench-inbox/night/rejected/cut.mcap") and not fs.exists("bench-inbox/night/cut.mcap")
    assert "truncated" in fs.cat_file("bench-inbox/night/rejected/cut.mcap.reason.txt").decode()
    db = sqlite3.connect(tmp_path / "history.sqlite")
    paths = sorted(r[0] for r in db.execute("SELECT path FROM logs WHERE status = 'ok'"))
    db.close()
    assert paths == ["s3://bench-inbox/night/h3.mcap", "s3://bench-inbox/night/leak5.mcap"]
    # idempotent: nothing new the second time; a page written locally but never put (a run killed
    # before its puts) is put by the next run
    mirror = next((tmp_path / ".nightly-reports").iterdir())
    manifest = json.loads((mirror / ".pushed.json").read_text())
    assert "trend/trend.png" in manifest and ".pushed.json" not in manifest
    del manifest["trend/trend.png"]
    (mirror / ".pushed.json").write_text(json.dumps(manifest))
    fs.rm("bench-reports/eha/trend/trend.png")
    assert run().returncode == 7
    assert fs.size("bench-reports/eha/trend/trend.png") == (mirror / "trend" / "trend.png").stat().st_size
    # a new log the next night lands in the bucket
    fs.put_file(str(log_dir / "h2.mcap"), "bench-inbox/night/h2.mcap")
    proc = _fdtde(env, "nightly", "--config", cfg, "--date", "2026-12-15")
    assert proc.returncode == 0, proc.stderr
    assert "| h2.mcap" in fs.cat_file("bench-reports/eha/2026-12-15/summary.md").decode()
    assert fs.exists("bench-reports/eha/2026-12-14/summary.md")
    # a new machine (no local mirror): the mirror is filled from the bucket, nothing is lost
    shutil.rmtree(tmp_path / ".nightly-reports")
    assert _fdtde(env, "nightly", "--config", cfg, "--date", "2026-12-15").returncode == 7
    assert (mirror / "2026-12-14" / "summary.md").read_text() == fs.cat_file(
        "bench-reports/eha/2026-12-14/summary.md"
    ).decode()
