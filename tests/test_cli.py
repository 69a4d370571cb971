"""The ``fdtde`` command end to end, in subprocesses, with every bad input of the spine."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from mcap.writer import Writer

from fdtde.io.mcap.writer import write_run
from fdtde.io.run import Run


def fdtde(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def assert_clean_failure(proc, code, *words):
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture(scope="module")
def calibration(log_dir):
    out = log_dir / "calibration.json"
    proc = fdtde("calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "-o", out)
    assert proc.returncode == 0, proc.stderr
    return out


def test_help_explains_every_command():
    top = fdtde("--help")
    assert top.returncode == 0
    for cmd in ("demo", "simulate", "residual", "calibrate", "detect"):
        assert cmd in top.stdout
        sub = fdtde(cmd, "--help")
        assert sub.returncode == 0 and "exit codes" in sub.stdout and len(sub.stdout) > 300


def test_calibration_file_records_provenance(calibration, log_dir):
    cal = json.loads(calibration.read_text())
    assert cal["method"] == "max-margin" and cal["mu"] > 0
    assert cal["settings"]["margin"] == 1.2
    assert [i["path"] for i in cal["inputs"]] == [str(log_dir / "h1.mcap"), str(log_dir / "h2.mcap")]
    assert all(len(i["sha256"]) == 64 and i["samples"] == 6001 for i in cal["inputs"])
    assert cal["preset"]["plant"]["g_a"] == 1.5e-7
    assert cal["estimator"]["differentiator"]["discretization"] == "implicit"
    assert cal["software_version"]
    assert cal["healthy"]["max_abs"] * 1.2 == pytest.approx(cal["mu"])


def test_unseen_healthy_seed_raises_no_alarm(calibration, log_dir):
    proc = fdtde("detect", log_dir / "h3.mcap", "--calibration", calibration, "--json")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["alarm"] is False and r["first_alarm_s"] is None and r["detection_delay_s"] is None


def test_twice_the_papers_leak_is_detected_after_onset(calibration, log_dir):
    proc = fdtde("detect", log_dir / "leak5.mcap", "--calibration", calibration, "--json")
    r = json.loads(proc.stdout)
    assert r["alarm"] is True
    assert r["first_alarm_s"] >= 6.0
    assert r["alarms_before_onset"] == 0
    assert 0.0 <= r["detection_delay_s"] < 1.0  # measured 0.1 s
    assert r["detection_delay_s"] == pytest.approx(r["first_alarm_s"] - 6.0)


def test_papers_leak_is_at_the_edge_of_the_threshold(calibration, log_dir):
    # design.md §6: measured peak |δ̂| after onset about 1.1 μ (healthy: about 0.85 μ), so the
    # plain threshold sees C_t0 = 2.5e-8 only by its noise peaks. Reported in the README.
    r = json.loads(fdtde("detect", log_dir / "leak25.mcap", "--calibration", calibration, "--json").stdout)
    h = json.loads(fdtde("detect", log_dir / "h3.mcap", "--calibration", calibration, "--json").stdout)
    assert 0.9 < r["peak_over_mu"] < 1.4
    assert h["peak_over_mu"] < r["peak_over_mu"]


def test_simulate_and_residual(tmp_path):
    out = tmp_path / "run.mcap"
    proc = fdtde(
        "simulate",
        "--scenario",
        "leak-abrupt",
        "--duration",
        "5",
        "--seed",
        "3",
        "--ct0",
        "5e-8",
        "--fault-time",
        "2",
        "--pressure-noise",
        "0",
        "--position-quantum",
        "1e-5",
        "-o",
        out,
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["samples"] == 1001 and s["fault"]["onset_s"] == 2.0
    from fdtde.io.mcap.reader import read_run

    run = read_run(out)
    assert run.metadata["preset"]["sensors"]["pressure_noise_std"] == 0.0
    np.testing.assert_allclose(run["p1"] + run["p2"], 16e6, rtol=1e-12)  # no noise
    np.testing.assert_allclose(run["y"] / 1e-5, np.round(run["y"] / 1e-5), atol=1e-6)
    csv = tmp_path / "res.csv"
    assert fdtde("residual", out, "-o", csv).returncode == 0
    df = pd.read_csv(csv)
    assert list(df.columns) == ["t", "psi1", "psi2", "psi3", "delta_hat"]
    assert len(df) == 1001 and np.isfinite(df.to_numpy()).all()


def test_calibrate_refuses_faulty_logs_and_too_little_data(log_dir, tmp_path):
    proc = fdtde("calibrate", log_dir / "h1.mcap", log_dir / "leak5.mcap", "-o", tmp_path / "c.json")
    assert_clean_failure(proc, 4, "leak5.mcap", "faulty")
    assert not (tmp_path / "c.json").exists()
    short = tmp_path / "short.mcap"
    assert fdtde("simulate", "--duration", "5", "-o", short).returncode == 0
    proc = fdtde("calibrate", short, "-o", tmp_path / "c.json")
    assert_clean_failure(proc, 4, "at least 20 s")
    proc = fdtde("calibrate", short, "--method", "quantile", "-o", tmp_path / "c.json")
    assert_clean_failure(proc, 4, "windows")


def _mcap_without_samples(path):
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("Foo", "jsonschema", b"{}")
        cid = w.register_channel("/camera/info", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()


def _run_with(path, **edit):
    t = np.arange(400) * 0.005
    sig = {k: np.zeros(400) for k in ("y", "y_d", "p1", "p2", "u")}
    if "nan" in edit:
        sig["y"][100] = np.nan
    if "backwards" in edit:
        t[200] = t[150]
    write_run(Run(time=t, signals=sig, metadata={}), path)


@pytest.mark.parametrize(
    "case,words",
    [
        ("missing", ["missing.mcap", "no such file"]),
        ("empty", ["empty.mcap", "empty file"]),
        ("text", ["text.mcap", "not an MCAP file"]),
        ("topics", ["topics.mcap", "/eha/samples", "/camera/info"]),
        ("nan", ["nan.mcap", "non-finite", "in y"]),
        ("backwards", ["backwards.mcap", "go backwards"]),
        ("truncated", ["truncated.mcap", "truncated"]),
    ],
)
def test_bad_inputs_fail_cleanly(case, words, tmp_path, calibration, log_dir):
    p = tmp_path / f"{case}.mcap"
    if case == "empty":
        p.write_bytes(b"")
    elif case == "text":
        p.write_text("t,y\n0,0\n")
    elif case == "topics":
        _mcap_without_samples(p)
    elif case in ("nan", "backwards"):
        _run_with(p, **{case: True})
    elif case == "truncated":
        raw = (log_dir / "h1.mcap").read_bytes()
        p.write_bytes(raw[: len(raw) // 3])
    out = tmp_path / "out.csv"
    assert_clean_failure(fdtde("residual", p, "-o", out), 3, *words)
    assert not out.exists()
    assert_clean_failure(fdtde("detect", p, "--calibration", calibration, "--json"), 3, *words)
    cal = tmp_path / "cal.json"
    assert_clean_failure(fdtde("calibrate", p, "-o", cal), 3, *words)
    assert not cal.exists()
    assert [x.name for x in tmp_path.iterdir() if x.name.startswith(".")] == []


def test_usage_errors_exit_2(tmp_path):
    assert_clean_failure(fdtde("simulate", "--preset", "nope", "-o", tmp_path / "x.mcap"), 2, "unknown preset")
    assert not (tmp_path / "x.mcap").exists()
    assert fdtde("simulate", "--scenario", "bogus", "-o", tmp_path / "x.mcap").returncode == 2
    assert fdtde("simulate", "--ct0", "-1", "-o", tmp_path / "x.mcap").returncode == 2
