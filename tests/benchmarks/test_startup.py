"""Start-up of the ``fdtde`` command (issue 12 §3), each in a fresh process.

Run: ``pytest tests/benchmarks/test_startup.py -m benchmark -s``

* ``fdtde --help``: <= 0.3 s (the top level lists the subcommands without building their options
  and without importing Numba; ``fdtde/cli/__init__.py``, ``fdtde/_util/jitcache.py``).
* A first ``fdtde detect`` with an empty Numba cache (what a fresh install pays once: JIT compile),
  against the same command with the cache warm. Reported, not bounded: it depends on the machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from perf import record

pytestmark = pytest.mark.benchmark


def _fdtde(*args, env=None) -> float:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    return time.perf_counter() - t0


def test_help_starts_within_0_3_s():
    _fdtde("--help")  # warm the OS file cache
    best = min(_fdtde("--help") for _ in range(5))
    print(f"\nfdtde --help: {best:.3f} s (best of 5)")
    record("help", f"{best:.2f} s", best <= 0.3)
    assert best <= 0.3


def test_first_detect_after_install(tmp_path: Path):
    logs = tmp_path / "logs"
    _fdtde("samples", "--copy", logs)
    cal = tmp_path / "c.json"
    _fdtde("calibrate", logs / "healthy-1.mcap", logs / "healthy-2.mcap", "-o", cal)
    env = dict(os.environ, FDTDE_NUMBA_CACHE_BASE=str(tmp_path / "numba"))
    env.pop("NUMBA_CACHE_DIR", None)
    cold = _fdtde("detect", logs / "leak-5e-8.mcap", "--calibration", cal, env=env)
    warm = min(_fdtde("detect", logs / "leak-5e-8.mcap", "--calibration", cal, env=env) for _ in range(3))
    print(f"\nfirst fdtde detect (empty JIT cache): {cold:.1f} s; warm: {warm:.2f} s")
    assert warm < cold


def test_short_detect_beyond_its_dependencies(tmp_path: Path):
    """``fdtde detect`` of a 30 s log (warm) against importing its dependencies in a bare interpreter (issue 22).

    The reference imports numpy, pandas, numba, pyarrow and mcap (what the issue measured) and, apart, what the
    command actually loads: numpy and numba and a first call of a cached kernel (Numba's registries and its BLAS
    check via SciPy, paid by any compiled call). Target: <= 0.5 s beyond the first reference. Best of 5 each.
    """
    logs = tmp_path / "logs"
    _fdtde("samples", "--copy", logs)
    cal = tmp_path / "c.json"
    _fdtde("calibrate", logs / "healthy-1.mcap", logs / "healthy-2.mcap", "-o", cal)
    _fdtde("detect", logs / "leak-5e-8.mcap", "--calibration", cal)  # warm the JIT cache

    def bare(code: str) -> float:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        return time.perf_counter() - t0

    deps = min(bare("import numpy, pandas, numba, pyarrow, mcap") for _ in range(5))
    kernel = (
        "import fdtde; fdtde.configure_jit_cache(); import numpy as np; "
        "from fdtde.io.mcap.format import walk_chunk_records; walk_chunk_records(np.zeros(0, np.uint8))"
    )
    numba_call = min(bare(kernel) for _ in range(5))
    detect = min(_fdtde("detect", logs / "leak-5e-8.mcap", "--calibration", cal) for _ in range(5))
    print(
        f"\nfdtde detect of a 30 s log (warm): {detect:.2f} s; bare imports of numpy, pandas, numba, pyarrow, mcap: "
        f"{deps:.2f} s (beyond: {detect - deps:.2f} s); numpy + numba + one cached kernel call: {numba_call:.2f} s"
    )
    record("detect-30s-startup", f"{detect - deps:.2f} s", detect - deps <= 0.5)


def test_sweep_fixed_start_up(tmp_path: Path):
    """The fixed start-up of ``fdtde sweep`` (issue 37): what a sweep costs beyond its runs.

    ``t(h) = F + h·c`` for sweeps of one cell and ``h`` healthy hours (calibration and held-out): F = 2·t(0.5) − t(1),
    best of 3 of each, interleaved. Printed beside it, the floor of any process that needs what a sweep's processes
    need: numpy, Numba and scipy.stats imported and one cached kernel called, in a bare interpreter.
    """

    def sweep(hours: float) -> float:
        out = Path(tempfile.mkdtemp(dir=tmp_path)) / "s.csv"  # a fresh state folder: no chunk resumed
        args = ["sweep", "--alpha", "8", "--ct0", "5e-8", "--seeds", "1", "--healthy-hours", hours]
        return _fdtde(*args, "--detectors", "threshold", "-q", "-o", out)

    sweep(0.5)  # the JIT cache warm
    half, one = [], []
    for _ in range(3):
        half.append(sweep(0.5))
        one.append(sweep(1.0))
    fixed = 2 * min(half) - min(one)
    code = (
        "import fdtde; fdtde.configure_jit_cache(); import numpy as np, scipy.stats; "
        "from fdtde.io.mcap.format import walk_chunk_records; walk_chunk_records(np.zeros(0, np.uint8))"
    )
    floor = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        floor.append(time.perf_counter() - t0)
    print(
        f"\nfdtde sweep, 1 cell: 0.5 h {min(half):.2f} s, 1 h {min(one):.2f} s -> fixed {fixed:.2f} s; "
        f"one process's floor (numpy, numba, scipy.stats, one cached kernel): {min(floor):.2f} s"
    )
    record("sweep-startup", f"{fixed:.1f} s (a bare process's floor {min(floor):.1f} s)", fixed <= 2.0)
