"""`fdtde detect` of a long 1 kHz log: speed and peak memory (issue 12 §1), the whole command.

Run: ``pytest tests/benchmarks/test_long_log.py -m benchmark -s`` (``FDTDE_LONG_HOURS`` sets the
length, default 1 h = 3.6 M samples; the issue's target is 24 h at >= 3 M samples/s end to end with
peak RSS <= 1.5 GiB, which needs chunked processing — not built yet). The figures are printed, and
the memory per sample, which a day-long log multiplies by 86.4 M, is what to watch; nothing is
asserted but that the command succeeds.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time

import pytest
from synthetic import synthetic_log

pytestmark = pytest.mark.benchmark


def test_detect_on_a_long_1khz_log(tmp_path):
    hours = float(os.environ.get("FDTDE_LONG_HOURS", "1"))
    n = int(hours * 3600 * 1000)
    log = tmp_path / "long.mcap"
    t0 = time.perf_counter()
    synthetic_log(log, n, period=0.001, keep=False)
    write_s = time.perf_counter() - t0
    cal_log = tmp_path / "healthy.mcap"
    synthetic_log(cal_log, 600_000, period=0.001)
    cli = [sys.executable, "-m", "fdtde.cli"]
    subprocess.run([*cli, "calibrate", str(cal_log), "--preset", "paper", "-o", str(tmp_path / "c.json")],
                   check=True, capture_output=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    p = subprocess.run([*cli, "detect", str(log), "--calibration", str(tmp_path / "c.json"), "--json"],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    assert p.returncode in (0, 3), p.stderr          # 3: refused as bad input is a result too, reported
    peak = max(peak_kib, before) / 2**20              # GiB (ru_maxrss is in KiB on Linux)
    print(f"\n{hours:g} h at 1 kHz ({n / 1e6:.1f} M samples, written in {write_s:.1f} s): fdtde detect "
          f"{wall:.1f} s = {n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB "
          f"({peak * 2**30 / n:.0f} bytes a sample; exit {p.returncode})")
