"""`fdtde residual` of a one-hour 200 Hz log (720 k samples) from MCAP to Parquet, CSV and MCAP.

Run: ``pytest tests/benchmarks/test_series_speed.py -m benchmark -s``

Targets (issue 9): end to end beyond start-up (read the log, SOED + TDE, write the file: the
code the command runs, in one process after the JIT has compiled) ≥ 2 M samples/s to Parquet
and ≥ 1 M samples/s to CSV. The whole command's wall time, start-up included, is printed beside.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import time

import pytest
from perf import record
from synthetic import synthetic_log

from fdtde.cli import main

pytestmark = pytest.mark.benchmark
N = 720_000


@pytest.fixture(scope="module")
def hour_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("hour") / "hour.mcap"
    synthetic_log(path, N)
    return path


@pytest.mark.parametrize("ext,target", [(".parquet", 2e6), (".csv", 1e6), (".mcap", None)])
def test_residual_of_one_hour(benchmark, hour_log, tmp_path, ext, target, capsys):
    out = tmp_path / f"r{ext}"
    args = ["residual", str(hour_log), "-o", str(out)]
    with capsys.disabled():
        assert main(args) == 0  # start-up and JIT outside the measurement

    def quiet():
        with contextlib.redirect_stdout(io.StringIO()):
            return main(args)

    benchmark.pedantic(quiet, rounds=3, iterations=1)
    rate = N / benchmark.stats.stats.mean
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "fdtde.cli", *args], check=True, capture_output=True)
    wall = time.perf_counter() - t0
    with capsys.disabled():
        print(
            f"\nresidual -> {ext}: {benchmark.stats.stats.mean:.3f} s in process = {rate / 1e6:.2f} M samples/s; "
            f"whole command with start-up {wall:.2f} s; file {out.stat().st_size / 1e6:.1f} MB"
        )
    if target is not None:
        row = "residual-parquet" if ext == ".parquet" else "residual-csv"
        record(row, f"{rate / 1e6:.2f} M samples/s (whole command {wall:.1f} s)", rate >= target)
        assert rate >= target, f"{rate:.3g} samples/s < {target:.3g}"
