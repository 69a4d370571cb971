"""Sweeps: metric definitions, calibration to a target rate, worker-count independence, resume, errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fdtde.calibration.thresholds import pot_threshold
from fdtde._util.errors import UsageError
from fdtde.sweeps import worker
from fdtde.sweeps.grid import parse_values
from fdtde.sweeps.aggregate import _censored_quantile
from fdtde.sweeps.runner import Executor, SweepConfig, run_sweep

SMALL = dict(alphas=[8.0], ct0s=[2.5e-8, 5e-8], n_seeds=4, healthy_hours=0.1, window_s=1.0, chunk_runs=4, fit_runs=4)


def test_censored_quantiles_on_hand_made_delays():
    assert _censored_quantile([0.1, 0.3, None], 0.5) == 0.3  # a miss counts as +inf
    assert _censored_quantile([0.1, None, None], 0.5) is None  # the median is a miss
    assert _censored_quantile([0.2, 0.1, 0.4, 0.3], 0.5) == 0.2
    assert _censored_quantile([0.1] * 19 + [None], 0.95) == 0.1
    assert _censored_quantile([0.1] * 18 + [None] * 2, 0.95) is None
    assert _censored_quantile([], 0.5) is None


def test_value_lists_and_ranges():
    assert parse_values("1,2,4", "alpha") == [1.0, 2.0, 4.0]
    np.testing.assert_allclose(parse_values("log:1e-9:1e-7:3", "ct0"), [1e-9, 1e-8, 1e-7])
    assert parse_values("lin:0:1:3", "ct0", allow_zero=True) == [0.0, 0.5, 1.0]
    for bad in ("", "lin:2:1:3", "-1,2", "log:0:1:3", "lin:1:2:0", "a,b", "1,1"):
        with pytest.raises(UsageError):
            parse_values(bad, "alpha")


def test_pot_recovers_a_known_tail():
    rng = np.random.default_rng(0)
    maxima = rng.exponential(1.0, 200_000)  # P(M > h) = exp(-h)
    h, fit = pot_threshold(maxima, target_per_window=1e-6, quantile=0.9)
    assert h == pytest.approx(np.log(1e6), rel=0.05)  # 13.8; beyond every sample but a few
    assert abs(fit["gpd_shape"]) < 0.05


@pytest.fixture(scope="module")
def sweep_results(tmp_path_factory):
    cfg = SweepConfig(**SMALL)
    out = {}
    for label, kw in (("one", {"workers": 1}), ("two", {"workers": 2})):
        ex = Executor(state_dir=tmp_path_factory.mktemp(label), **kw)
        try:
            out[label] = run_sweep(cfg, ex).to_dict()
        finally:
            ex.close()
    return out


def test_same_results_with_one_and_two_workers(sweep_results):
    a, b = sweep_results["one"], sweep_results["two"]
    assert a["cells"] == b["cells"] and a["healthy"] == b["healthy"] and a["tradeoff"] == b["tradeoff"]
    assert len(a["cells"]) == 3 * 2 and a["failures"] == []


def test_same_results_on_a_dask_local_cluster(sweep_results):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        ex = Executor(scheduler=cluster.scheduler_address)
        try:
            got = run_sweep(SweepConfig(**SMALL), ex).to_dict()
        finally:
            ex.close()
    assert got["cells"] == sweep_results["one"]["cells"]
    assert got["healthy"] == sweep_results["one"]["healthy"]


def test_cells_carry_the_metrics(sweep_results):
    cell = next(c for c in sweep_results["one"]["cells"] if c["detector"] == "leakage" and c["ct0"] == 5e-8)
    assert set(cell) >= {
        "controller",
        "detector",
        "alpha",
        "ct0",
        "runs",
        "detected",
        "miss_rate",
        "median_delay_s",
        "p95_delay_s",
    }
    assert cell["runs"] == 4 and cell["detected"] == 4 and cell["median_delay_s"] < 0.5
    h = sweep_results["one"]["healthy"][0]
    assert set(h) >= {"controller", "detector", "hours", "false_alarms", "far_per_hour", "runs_with_alarm"}


def test_interrupted_sweep_resumes_from_persisted_chunks(tmp_path, monkeypatch, sweep_results):
    cfg = SweepConfig(**SMALL)
    ex = Executor(workers=1, state_dir=tmp_path)
    first = run_sweep(cfg, ex).to_dict()
    saved = sorted(p.name for p in tmp_path.iterdir())
    assert saved and first["cells"] == sweep_results["one"]["cells"]

    def boom(spec):
        raise AssertionError("a persisted chunk was run again")

    monkeypatch.setattr("fdtde.sweeps.executor.run_chunk", boom)
    again = run_sweep(cfg, Executor(workers=1, state_dir=tmp_path)).to_dict()
    assert again["cells"] == first["cells"]
    assert sorted(p.name for p in tmp_path.iterdir()) == saved


def test_a_crashing_chunk_is_reported_and_the_rest_completes(monkeypatch):
    real = worker._chunk

    def flaky(spec):
        if spec["kind"] == "fault" and spec["ct0"] == 5e-8:
            raise RuntimeError("simulated worker crash")
        return real(spec)

    monkeypatch.setattr(worker, "_chunk", flaky)
    res = run_sweep(SweepConfig(**SMALL), Executor(workers=1)).to_dict()
    assert res["failures"] and all(f["ct0"] == 5e-8 and "simulated worker crash" in f["error"] for f in res["failures"])
    assert {c["ct0"] for c in res["cells"]} == {2.5e-8}


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "sweep", *map(str, args)], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(
    "args,words",
    [
        (("--alpha", "", "--ct0", "1e-8"), "--alpha is empty"),
        (("--alpha", "lin:8:1:3", "--ct0", "1e-8"), "inverted"),
        (("--alpha", "-8", "--ct0", "1e-8"), "not allowed"),
        (("--alpha", "8", "--ct0=-1e-8"), "not allowed"),
        (("--alpha", "8", "--ct0", "1e-8", "--seeds", "0"), "--seeds must be >= 1"),
        (("--alpha", "8", "--ct0", "1e-8", "--scheduler", "tcp://127.0.0.1:9"), "cannot reach the Dask scheduler"),
        (("--alpha", "8", "--ct0", "1e-8", "-o", "r.xlsx"), "use one of .csv, .parquet"),
        (("--alpha", "8", "--ct0", "1e-8", "--detectors", "magic"), "unknown detector"),
    ],
)
def test_bad_input_fails_before_any_work(args, words):
    proc = _cli(*args, "-q")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr


def test_cli_json_and_tables(tmp_path):
    out = tmp_path / "r.csv"
    proc = _cli(
        "--alpha",
        "8",
        "--ct0",
        "2.5e-8",
        "--seeds",
        "3",
        "--healthy-hours",
        "0.5",
        "--detectors",
        "threshold,leakage",
        "-o",
        out,
        "--figures",
        tmp_path / "fig",
        "--json",
        "-q",
        "--workers",
        "1",
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert {c["detector"] for c in doc["cells"]} == {"threshold", "leakage"}
    assert len(doc["healthy"]) == 2
    assert out.exists() and (tmp_path / "r.healthy.csv").exists()
    assert (tmp_path / "fig" / "heatmap_ftc.png").stat().st_size > 10_000
    assert (tmp_path / "fig" / "tradeoff.png").stat().st_size > 10_000


def test_a_heavy_tail_threshold_is_marked_as_calibrate_refuses_it(monkeypatch, sweep_results):
    """The sweep's pot levels follow calibrate's rule (thresholds.tail_refusal): a fit heavier than
    MAX_GPD_SHAPE is marked, measured anyway, and said in the report; a light one is not marked."""
    import fdtde.sweeps.runner as runner
    from fdtde.sweeps.output import markdown_report
    from fdtde.calibration.thresholds import MAX_GPD_SHAPE

    assert all("threshold_refused" not in h for h in sweep_results["one"]["healthy"])  # the light tails
    real = runner.pot_threshold

    def heavy(maxima, **kw):
        h, fit = real(maxima, **kw)
        return h, fit | {"gpd_shape": MAX_GPD_SHAPE + 0.3}

    monkeypatch.setattr(runner, "pot_threshold", heavy)
    res = run_sweep(SweepConfig(**SMALL), Executor(workers=1))
    rows = res.to_dict()["healthy"]
    assert rows and all("heavy tail" in h["threshold_refused"] for h in rows)
    assert all("not trusted" in h["threshold_refused"] for h in rows)
    assert [h["threshold"] for h in rows] == [h["threshold"] for h in sweep_results["one"]["healthy"]]
    assert "not trusted: heavy tail" in markdown_report(res, "fdtde sweep ...")


@pytest.mark.parametrize("window_s, duration_s", [(5.0, 30.0), (1.0, 30.0), (5.0, 12.0)])
def test_too_few_healthy_hours_are_refused_with_a_figure_that_is_enough(window_s, duration_s):
    """The refusal names the healthy hours the tail fit needs, counted in whole runs after settling."""
    import re

    from fdtde._util.errors import UsageError

    kw = dict(alphas=[8.0], ct0s=[1e-8], n_seeds=1, window_s=window_s, duration_s=duration_s, onset_s=6.0)
    with pytest.raises(UsageError, match="the tail fit needs") as exc:
        SweepConfig(healthy_hours=0.01, **kw)
    need = float(re.search(r"needs ([0-9.e+-]+) h", str(exc.value)).group(1))
    SweepConfig(healthy_hours=need, **kw)  # the figure given is enough
    with pytest.raises(UsageError):
        SweepConfig(healthy_hours=need * 0.9, **kw)  # and not more than needed, by a run or so


@pytest.mark.parametrize("kind", ["fault", "healthy-test"])
def test_a_chunks_alarms_are_those_evaluate_finds(kind):
    """The sweep counts alarm events itself; they must be what a detection of each run finds."""
    from fdtde.detect.factory import make_detector
    from fdtde.detect.stream import evaluate
    from fdtde.model.presets import load_preset
    from fdtde.sweeps.worker import run_chunk, simulate_chunk

    spec = dict(
        preset=load_preset("paper").to_dict(), controller="ftc", gains=None, duration=12.0, onset=4.0,
        settle_s=1.0, window_s=1.0, base_seed=3, nuisance=True, mismatch=False, kind=kind,
        alpha=8.0 if kind == "fault" else 0.0, ct0=5e-8 if kind == "fault" else 0.0, first=0, count=4,
        detectors={"threshold": {"params": {}, "thresholds": [5.0, 20.0, 40.0, 80.0]}},
    )  # fmt: skip
    out = run_chunk(spec)
    assert out["ok"], out
    _, residuals = simulate_chunk(spec)
    det = make_detector("threshold", {})
    got = out["detectors"]["threshold"]
    onset = spec["onset"] if kind == "fault" else None
    many = 0
    for k, h in enumerate(spec["detectors"]["threshold"]["thresholds"]):
        found = [evaluate(r, det, h, settle_s=1.0, onset_s=onset, keep_series=False, level=False) for r in residuals]
        many += sum(f.alarms > 1 for f in found)
        if onset is None:
            assert got["alarms"][k] == [f.alarms for f in found]
        else:
            assert got["delays"][k] == [f.detection_delay_s for f in found]
            assert got["before"][k] == [f.alarms_before_onset for f in found]
    assert many  # some runs alarm more than once: the re-arm rule is exercised
    if onset is not None:
        assert any(d is not None for row in got["delays"] for d in row)  # and some detect the leak
