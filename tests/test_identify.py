"""Identification on simulated logs recovers the true parameters; its preset is usable."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from fdtde.identification.identify import bench_day_truth, identify
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate
from fdtde.control import make_controller

# stated tolerances (measured in brackets, paper sensors, 60 s): g_a 5 % (1.2 %), g_b 5 % (1.5 %,
# the tanh-as-linear friction), h_a and h_b 3 % (0.8 %); h_c is held, not identified
TOL = {"g_a": 0.05, "g_b": 0.05, "h_a": 0.03, "h_b": 0.03}


@pytest.mark.parametrize("controller", ["ftc", "pid"])
def test_recovers_the_true_parameters(paper, controller):
    b = simulate(paper, make_scenario("healthy", duration_s=60.0), seeds=[3], controller=make_controller(controller))
    r = identify(b.run(0), paper)
    for k, tol in TOL.items():
        true = getattr(paper.plant, k)
        assert abs(r.estimates[k] / true - 1) < tol, (k, r.estimates[k], true)
    assert r.estimates["h_c"] == paper.plant.h_c and "h_c" in r.fixed
    # R² of the mechanics is over y − y0 with each window's initial speed projected out (0.998 measured)
    assert r.r2["mechanics"] > 0.995 and r.r2["hydraulics"] > 0.99
    assert r.terms == {}, "eq. (6)'s own log needs no term beyond eq. (6)"
    assert r.held_out_r2["mechanics"] > 0.99 and r.held_out_r2["hydraulics"] > 0.99
    assert r.free_run["p_l_relative"] < 0.05


def test_cli_writes_a_preset_the_other_commands_accept(tmp_path, log_dir):
    out = tmp_path / "identified.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "identify", log_dir / "h1.mcap", "-o", out, "--json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (tmp_path / "identified.png").stat().st_size > 10_000
    ident = load_preset(out)
    assert ident.plant.g_a == pytest.approx(doc["estimates"]["g_a"])
    lo, hi = doc["ci95"]["g_a"]
    assert lo < doc["estimates"]["g_a"] < hi
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "simulate", "--preset", out, "--duration", "2", "-o", tmp_path / "x.mcap"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "identify", log_dir / "leak5.mcap", "-o", tmp_path / "y.toml"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "faulty" in bad.stderr


def test_the_papers_sine_on_the_bench_is_within_15_percent_or_refused(tmp_path):
    """The paper's sine on the bench-grade plant: identified within 15 % of the day's truth, or refused."""
    import fdtde
    from fdtde.io.mcap.writer import write_run

    bench = load_preset("bench")
    for seed, day in ((3, 1), (4, 3)):
        log = tmp_path / f"bench-sine-{day}.mcap"
        write_run(fdtde.simulate(preset="bench", seed=seed, day=day, duration_s=60.0), log)
        out = tmp_path / f"p{day}.toml"
        proc = subprocess.run(
            [sys.executable, "-m", "fdtde.cli", "identify", log, "-o", out, "--json"], capture_output=True, text=True
        )
        if proc.returncode == 10:
            assert "refused" in proc.stderr and proc.stderr.count("\n") == 1 and not out.exists()
            continue
        assert proc.returncode == 0, proc.stderr
        est = json.loads(proc.stdout)["estimates"]
        truth = bench_day_truth(bench, day)
        for k in ("g_a", "g_b", "h_a", "h_b"):
            assert abs(est[k] / truth[k] - 1) < 0.15, (day, k, est[k], truth[k])
        # the written preset keeps the base's estimator (its L, its ψ3) and its [detection] table
        ident = load_preset(out)
        assert ident.estimator == {**bench.estimator, "command_delay": 0}, ident.estimator
        assert ident.detection == bench.detection and bench.detection == {"damping_tc": 30.0}


@pytest.fixture(scope="module")
def excitation(tmp_path_factory):
    d = tmp_path_factory.mktemp("excite")
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "excite", "--preset", "bench", "-o", d / "ex.csv", "--no-mcap"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return d / "ex.csv"


def test_bench_excitation_log_identifies_within_15_percent_with_its_terms(excitation, tmp_path):
    """Target of issue 10: one 60 s excitation log of the bench, g_a ... h_b within 15 % of the linearized values."""
    import fdtde

    bench = load_preset("bench")
    run = fdtde.simulate(preset="bench", profile=f"csv:{excitation}", duration_s=60.0, seed=1, day=1)
    r = identify(run, bench)
    truth = bench_day_truth(bench, 1)
    err = {k: r.estimates[k] / truth[k] - 1 for k in truth}
    assert all(abs(v) < 0.15 for v in err.values()), err  # measured: -3.0, -4.2, +3.4, +2.4 %
    assert r.trusted, r.refused
    assert r.terms.get("overlap_v") == pytest.approx(0.1) and r.terms.get("delay_samples", 0) == 0
    assert r.held_out_r2["hydraulics"] > 0.99  # 0.74 without the overlap term
    assert r.selection[0]["held_out_r2_before"] < r.selection[0]["held_out_r2_after"]


def test_the_command_delay_is_found_exactly_and_written_to_the_preset(excitation, tmp_path):
    """A bench with a one-period computation delay (under the backstepping controller, which holds it)."""
    import dataclasses

    import fdtde
    from fdtde.io.mcap.writer import write_run

    bench = load_preset("bench")
    delayed = dataclasses.replace(bench, bench=dataclasses.replace(bench.bench, delay_samples=1.0))
    run = fdtde.simulate(
        preset=delayed, profile=f"csv:{excitation}", duration_s=60.0, seed=1, day=1, controller="bctde"
    )
    log = tmp_path / "delayed.mcap"
    write_run(run, log)
    out = tmp_path / "ident.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "identify", log, "-o", out, "--force", "--json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["terms"]["delay_samples"] == 1
    truth = bench_day_truth(bench, 1)
    for k in ("h_a", "h_b"):
        assert abs(doc["estimates"][k] / truth[k] - 1) < 0.15, k
    ident = load_preset(out)
    assert ident.estimator["command_delay"] == 1 and ident.plant.overlap_v == pytest.approx(0.1)
    # the residual replays with the recorded delay (the preset's, over the log's own estimator), and δ̂
    # is quieter with it (measured 12.8 against 14.0 m/s³: the unmodelled spool lag keeps the rest)
    from fdtde.estimation.residual import compute_residual

    with_delay = compute_residual(run, preset=ident)
    without = compute_residual(
        run, preset=dataclasses.replace(ident, estimator={**ident.estimator, "command_delay": 0})
    )
    assert with_delay.estimator.command_delay == 1 and without.estimator.command_delay == 0
    ok = run.time > 1.0
    assert np.std(with_delay.delta_hat[ok]) < 0.95 * np.std(without.delta_hat[ok])


def test_refusal_rules():
    from fdtde.identification.identify import refusal_reasons

    good = {"g_a": 1.5e-7, "g_b": 100.0, "h_a": 1.6e5, "h_b": 50.0, "h_c": 2e7}
    ci = {k: [0.99 * v, 1.01 * v] for k, v in good.items()}
    assert refusal_reasons(good, ci, {"mechanics": 0.99, "hydraulics": 0.98}) == []
    bad = dict(good, g_b=-13.0)
    reasons = refusal_reasons(bad, dict(ci, g_b=[-20.0, -6.0]), {"mechanics": 0.99, "hydraulics": 0.06})
    assert any("g_b = -13 is non-physical" in r for r in reasons)
    assert any("hydraulics R² on held-out data is 0.060" in r for r in reasons)
    assert any("g_b's 95 % interval" in r for r in reasons)


def test_calibrate_refuses_a_non_physical_preset(tmp_path, log_dir):
    import subprocess
    import sys

    src = (Path(__file__).resolve().parents[1] / "datasets" / "presets" / "paper.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace("g_b = 100.0", "g_b = -13.0"))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "calibrate",
            log_dir / "h1.mcap",
            log_dir / "h2.mcap",
            "--preset",
            bad,
            "-o",
            tmp_path / "c.json",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 4 and "non-physical" in proc.stderr and "g_b = -13 is negative" in proc.stderr


@pytest.mark.parametrize("day", [0, 3])
def test_the_documented_experiment_on_the_held_out_variant_is_accepted_and_right(day, tmp_path):
    """Issue 21 §3: `fdtde excite` (defaults, 60 s) on the held-out plant, then `fdtde identify` against `bench`.

    The variant (datasets/presets/bench-variant.toml) has a one-sample command delay, a 60 Hz spool with
    0.15 V overlap, 1.2 N Coulomb / 2.0 N breakaway friction, softer oil and 1 ms pressure sensors; the
    base preset `bench` knows only its Table 1 and the sensors' lag. Accepted, within 15 % of the day's
    truth, the delay and the overlap exact. Measured on days 0-7 (reports/identification): g_a -0.9..-2.0 %,
    g_b within 4.5 % of the day's, h_a, h_b within 8 %; held-out mechanics R² 0.987-0.996 (it was
    0.925-0.967 with the SOED's velocity for the friction's sign and no sensor lag, and g_a +15 %).
    """
    import fdtde

    ex = tmp_path / "ex.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "excite", "--preset", "bench-variant", "-o", ex, "--no-mcap"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    variant = load_preset("bench-variant")
    run = fdtde.simulate(preset=variant, profile=f"csv:{ex}", duration_s=60.0, seed=day, day=day)
    r = identify(run, load_preset("bench"))
    assert r.trusted, r.refused
    truth = bench_day_truth(variant, day)
    err = {k: r.estimates[k] / truth[k] - 1 for k in truth}
    assert all(abs(v) < 0.15 for v in err.values()), err
    assert r.terms["delay_samples"] == 1 and r.terms["overlap_v"] == pytest.approx(0.15)
    # the lag is given, not chosen: a wrong one biases g_a (0 instead of 1 ms: +15 %): a datasheet input
    wrong = identify(run, load_preset("bench"), pressure_lag_s=0.0)
    assert wrong.estimates["g_a"] / truth["g_a"] - 1 > 0.05


def test_a_long_log_is_identified_on_one_stretch_in_bounded_memory(paper, monkeypatch):
    """Over MAX_SAMPLES, the stretch whose command varies most is identified, and said so; a short log whole."""
    import fdtde.identification.stretch as st
    from fdtde import api
    from fdtde.estimation.residual import SETTLE_S
    from fdtde.io.chunks import LogChunks

    run = simulate(paper, make_scenario("healthy", duration_s=90.0), seeds=[5]).run(0)
    monkeypatch.setattr(st, "MAX_SAMPLES", 6000)  # 30 s at 200 Hz: three full stretches and one sample
    r = api.identify(run, preset=paper)
    s = r.settings["stretch"]
    assert s["stretches"] == 4 and s["log_s"] == pytest.approx(90.0)
    # the chosen stretch is the full one with the largest std of u after settling, computed here apart
    stds = []
    for k in range(3):
        part = run.time[k * 6000 : (k + 1) * 6000]
        u = run["u"][k * 6000 : (k + 1) * 6000][part >= part[0] + SETTLE_S]
        stds.append(np.std(u))
    k = int(np.argmax(stds))
    assert s["t0_s"] == run.time[k * 6000] and s["t1_s"] == run.time[(k + 1) * 6000 - 1]
    assert s["u_std"] == pytest.approx(stds[k], rel=1e-12)
    for name, tol in TOL.items():  # 30 s of the paper's sine still identify within the stated tolerances
        assert abs(r.estimates[name] / getattr(paper.plant, name) - 1) < tol, name
    # the same as identifying that stretch directly, settling from its start
    sl = slice(k * 6000, (k + 1) * 6000)
    from fdtde.io.run import Run

    part = Run(time=run.time[sl], signals={n: v[sl] for n, v in run.signals.items()}, metadata=run.metadata)
    direct = identify(part, paper, settle_s=float(run.time[k * 6000]) + SETTLE_S)
    assert direct.estimates == r.estimates
    # a log read chunk by chunk gives the same; a short one is identified whole (no stretch)
    assert api.identify(LogChunks.of_run(run, samples=2500), preset=paper).estimates == r.estimates
    monkeypatch.setattr(st, "MAX_SAMPLES", 20_000)
    assert "stretch" not in api.identify(run, preset=paper).settings
