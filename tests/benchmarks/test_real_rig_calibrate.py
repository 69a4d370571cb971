"""``fdtde calibrate`` of the real rig's 20 runs, whole command, warm (real recordings; skipped without them).

Run: ``pytest tests/benchmarks/test_real_rig_calibrate.py -m benchmark -s``

The shipped map and preset, one detector and ``--detector auto``; prints the wall time, the samples per
second and what the calibration chose (the figures of docs/performance.md). Warm: one untimed run first,
so the JIT cache holds every detector's kernels.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from perf import record

pytestmark = pytest.mark.benchmark
ROOT = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("FDTDE_REAL_EHA") or ROOT.parent / "shared" / "data" / "real-eha") / "2024-10-18"
FILES = sorted(DATA.glob("exp_data_*.csv")) if DATA.is_dir() else []


def _calibrate(out: Path, *extra: str) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "calibrate", *map(str, FILES), "--map", "real-eha", "-o", str(out), *extra],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    return time.perf_counter() - t0


@pytest.mark.skipif(not FILES, reason=f"the real rig's recordings are not in {DATA}")
@pytest.mark.parametrize("detector", ["threshold-normalized", "auto"])
def test_calibrate_the_real_rigs_day(tmp_path, detector):
    out = tmp_path / "cal.json"
    _calibrate(out, "--detector", detector)  # warm
    times = [_calibrate(out, "--detector", detector) for _ in range(1 if detector == "auto" else 2)]
    doc = json.loads(out.read_text())
    samples = sum(i["samples"] for i in doc["inputs"])
    best = min(times)
    print(
        f"\ncalibrate of {len(FILES)} real runs ({samples} samples), --detector {detector}: "
        f"{', '.join(f'{t:.1f}' for t in times)} s ({samples / best / 1e3:.0f} k samples/s); "
        f"chose {doc['detector']['name']}, mu = {doc['mu']:.4g}"
    )
    assert doc["sensor_coverage"]["groups"] == len(FILES)
    limit = 5.0 if detector == "auto" else 3.0
    record("calibrate-real-rig", f"{best:.1f} s", best <= limit, part=detector)
