"""The nightly job's per-log work on a Dask cluster (issue 12 §2).

Run: ``pytest tests/benchmarks/test_fleet.py -m benchmark -s``

* 1000 logs of 60 s (paper plant, 10 % with a leak) through ``run_nightly`` locally and with
  ``scheduler`` = a ``LocalCluster`` of 2 workers: the cluster run within 2× the local one (what is
  measured is the overhead: shipping each log's work and its figure, and the coordinator writing
  the history alone), the histories identical.
"""

from __future__ import annotations

import shutil
import sqlite3
import time
from pathlib import Path

import pytest
from perf import record

from fdtde.io.mcap.writer import write_run
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

pytestmark = pytest.mark.benchmark
CAL = Path(__file__).resolve().parents[2] / "pipelines" / "calibration.json"
N = 1000


def _rows(root: Path):
    db = sqlite3.connect(root / "history.sqlite")
    rows = db.execute(
        "SELECT sha256, night, status, alarms, first_alarm_s, ct_hat, ct_hat_std, diagnosis FROM logs ORDER BY sha256"
    ).fetchall()
    db.close()
    return rows


def test_1000_logs_on_a_local_cluster_within_twice_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    from fdtde.ops.nightly import run_nightly

    logs = tmp_path / "logs"
    logs.mkdir()
    paper = load_preset("paper")
    for start in range(0, N, 100):
        scen = [
            make_scenario("leak-abrupt", duration_s=60.0, ct0=3e-8)
            if (start + i) % 10 == 0
            else make_scenario("healthy", duration_s=60.0)
            for i in range(100)
        ]
        batch = simulate(paper, scen, seeds=list(range(start, start + 100)))
        for i in range(100):
            write_run(batch.run(i), logs / f"log-{start + i:04d}.mcap")
    took = {}
    for kind in ("local", "dask"):
        root = tmp_path / kind
        shutil.copytree(logs, root / "inbox")
        shutil.copy(CAL, root / "calibration.json")
        cfg = root / "nightly.toml"
        cfg.write_text(
            'inbox = "inbox"\nreports = "reports"\nhistory = "history.sqlite"\n'
            'calibration = "calibration.json"\npreset = "paper"\n'
        )
        if kind == "local":
            t0 = time.perf_counter()
            assert run_nightly(cfg, night="2026-12-14") == 0
            took[kind] = time.perf_counter() - t0
        else:
            with distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                cfg.write_text(cfg.read_text() + f'scheduler = "{cluster.scheduler_address}"\n')
                # warm the workers (imports, compiled code) as a standing cluster would be
                cluster_client = distributed.Client(cluster)
                cluster_client.run(lambda: __import__("fdtde.ops.nightly"))
                cluster_client.close()
                t0 = time.perf_counter()
                assert run_nightly(cfg, night="2026-12-14") == 0
                took[kind] = time.perf_counter() - t0
    print(
        f"\n{N} logs of 60 s: local {took['local']:.1f} s, LocalCluster (2 workers) {took['dask']:.1f} s, "
        f"ratio {took['dask'] / took['local']:.2f}"
    )
    assert _rows(tmp_path / "local") == _rows(tmp_path / "dask")
    ratio = took["dask"] / took["local"]
    record("nightly-dask-1000", f"{ratio:.2f}×, histories identical", ratio <= 2.0)
    assert took["dask"] <= 2.0 * took["local"]
