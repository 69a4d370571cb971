"""A long log read from object storage against the same log on local disk (issue 37: client CPU <= 1.3x local).

Run: ``pytest tests/benchmarks/test_remote_log.py -m benchmark -s``; ``FDTDE_REMOTE_HOURS`` sets the simulated
log's length (default 1 h at 200 Hz; the issue asks for a day). The store is moto's S3 server on loopback
(tests/s3server.py) on this machine's two cores, serving GETs by range (moto as it is builds the whole
object for each one; printed too, for one run of a log under 512 MB). The log is put straight into the
server's store (an upload of gigabytes through moto's HTTP server kept 20 GB in memory). Prints `fdtde
detect`'s whole command from the bucket and from the local file, three alternating runs each: the best
wall of each, and the least CPU the client (the command) and the server (this process) spent.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest
from perf import record

pytestmark = pytest.mark.benchmark
pytest.importorskip("s3fs")
pytest.importorskip("moto.server")  # moto[s3] with flask and flask-cors (the test extra)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from s3server import put_file, ranged_reads, s3_server  # noqa: E402

CLI = [sys.executable, "-m", "fdtde.cli"]
#: runs from the bucket and from the local file, alternating
PAIRS = 3


def _cpu(who: int) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def _detect(src: str, cal: Path, env: dict) -> tuple[float, float, float, dict]:
    s0, c0, t0 = _cpu(resource.RUSAGE_SELF), _cpu(resource.RUSAGE_CHILDREN), time.perf_counter()
    p = subprocess.run(
        [*CLI, "detect", src, "--calibration", str(cal), "--json"], capture_output=True, text=True, env=env
    )
    wall = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr
    return wall, _cpu(resource.RUSAGE_SELF) - s0, _cpu(resource.RUSAGE_CHILDREN) - c0, json.loads(p.stdout)


def test_detect_a_long_log_from_s3_against_local_disk(tmp_path):
    hours = float(os.environ.get("FDTDE_REMOTE_HOURS", "1"))
    cal_log, cal, log = tmp_path / "healthy.mcap", tmp_path / "c.json", tmp_path / "sim.mcap"
    subprocess.run([*CLI, "simulate", "--duration", "600", "--seed", "3", "-o", str(cal_log)], check=True)
    subprocess.run([*CLI, "calibrate", str(cal_log), "-o", str(cal)], check=True, capture_output=True)
    subprocess.run([*CLI, "simulate", "--duration", str(hours * 3600), "-o", str(log)], check=True, capture_output=True)
    n = int(hours * 3600 * 200) + 1
    with s3_server() as (fs, env):
        fs.mkdir("bench")
        put_file(str(log), "bench", "sim.mcap")  # straight into the server's store: the upload is not measured
        fs.invalidate_cache()
        url = "s3://bench/sim.mcap"
        # moto as it is copies the whole object for every GET: only for a small one
        as_is = _detect(url, cal, env) if log.stat().st_size < 2**29 else None
        with ranged_reads():
            runs: dict[str, list] = {"local": [], "s3": []}
            for _ in range(PAIRS):  # alternating: this machine's speed drifts between minutes
                runs["local"].append(_detect(str(log), cal, env))
                runs["s3"].append(_detect(url, cal, env))
    for k in ("alarms", "first_alarm_s", "max_abs"):
        for r in runs["s3"] + ([as_is] if as_is else []):
            if k in runs["local"][0][3]:
                assert r[3][k] == runs["local"][0][3][k], k
    # wall: the best of each; CPU: the least each spent (the least disturbed by the machine's other work)
    local, remote = min(runs["local"]), min(runs["s3"])
    local_cpu, remote_cpu = min(r[2] for r in runs["local"]), min(r[2] for r in runs["s3"])
    server_cpu = min(r[1] for r in runs["s3"])
    pairs = ", ".join(f"{b[2] / a[2]:.2f}" for a, b in zip(runs["local"], runs["s3"]))
    print(
        f"\n{hours:g} h at 200 Hz ({n / 1e6:.1f} M samples, {log.stat().st_size / 2**30:.2f} GiB): fdtde detect "
        f"local {local[0]:.2f} s = {n / local[0] / 1e6:.2f} M samples/s (client CPU at least {local_cpu:.1f} s); "
        f"from S3 {remote[0]:.2f} s = {n / remote[0] / 1e6:.2f} M samples/s (client CPU at least {remote_cpu:.1f} s, "
        f"the server's {server_cpu:.1f} s): {local[0] / remote[0]:.0%} of the local speed; client CPU S3/local "
        f"per pair: {pairs}" + (f"; moto as it is (whole object built per GET): {as_is[0]:.2f} s" if as_is else "")
    )
    cpu = remote_cpu / local_cpu
    if hours >= 24:  # the row is a day's
        text = (
            f"client CPU {cpu:.2f}× local ({remote_cpu:.1f} s against {local_cpu:.1f} s, the least of {PAIRS} "
            f"alternating runs each; per pair {pairs}; the server's {server_cpu:.1f} s apart)"
        )
        record("detect-s3", text + f", wall {local[0] / remote[0]:.0%} of local", cpu <= 1.3)
