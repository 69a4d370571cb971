"""Identification on simulated logs recovers the true parameters; its preset is usable."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

from fdtde.analysis.identify import identify
from fdtde.model.params import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate
from fdtde.control import make_controller

# stated tolerances (measured in brackets, paper sensors, 60 s): g_a 5 % (1.2 %), g_b 5 % (1.5 %,
# the tanh-as-linear friction), h_a and h_b 3 % (0.8 %); h_c is held, not identified
TOL = {"g_a": 0.05, "g_b": 0.05, "h_a": 0.03, "h_b": 0.03}


@pytest.mark.parametrize("controller", ["ftc", "pid"])
def test_recovers_the_true_parameters(paper, controller):
    b = simulate(paper, make_scenario("healthy", duration=60.0), seeds=[3],
                 controller=make_controller(controller))
    r = identify(b.run(0), paper)
    for k, tol in TOL.items():
        true = getattr(paper.plant, k)
        assert abs(r.estimates[k] / true - 1) < tol, (k, r.estimates[k], true)
    assert r.estimates["h_c"] == paper.plant.h_c and "h_c" in r.fixed
    assert r.r2["mechanics"] > 0.999 and r.r2["hydraulics"] > 0.99


def test_cli_writes_a_preset_the_other_commands_accept(tmp_path, log_dir):
    out = tmp_path / "identified.toml"
    proc = subprocess.run([sys.executable, "-m", "fdtde.cli", "identify", log_dir / "h1.mcap", "-o", out,
                           "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (tmp_path / "identified.png").stat().st_size > 10_000
    ident = load_preset(out)
    assert ident.plant.g_a == pytest.approx(doc["estimates"]["g_a"])
    lo, hi = doc["ci95"]["g_a"]
    assert lo < doc["estimates"]["g_a"] < hi
    proc = subprocess.run([sys.executable, "-m", "fdtde.cli", "simulate", "--preset", out, "--duration", "2",
                           "-o", tmp_path / "x.mcap"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    bad = subprocess.run([sys.executable, "-m", "fdtde.cli", "identify", log_dir / "leak5.mcap", "-o",
                          tmp_path / "y.toml"], capture_output=True, text=True)
    assert bad.returncode == 2 and "faulty" in bad.stderr


def test_identification_is_refused_when_it_does_not_predict_held_out_data(tmp_path):
    """The paper's sine on the bench-grade plant: eq. (6) fits its own windows and nothing else."""
    import subprocess
    import sys

    import fdtde
    from fdtde.io.mcap_writer import write_run
    log = tmp_path / "bench-sine.mcap"
    write_run(fdtde.simulate(preset="bench", seed=3, day=1, duration=60.0), log)
    out = tmp_path / "p.toml"
    proc = subprocess.run([sys.executable, "-m", "fdtde.cli", "identify", log, "-o", out],
                          capture_output=True, text=True)
    assert proc.returncode == 10 and "held-out" in proc.stderr and proc.stderr.count("\n") == 1
    assert not out.exists()
    proc = subprocess.run([sys.executable, "-m", "fdtde.cli", "identify", log, "-o", out, "--force", "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    doc = __import__("json").loads(proc.stdout)
    assert doc["trusted"] is False and doc["refused"] and doc["held_out_r2"]["hydraulics"] < 0.9
    text = out.read_text()
    assert "REFUSED" in text and "WRITTEN WITH --force" in text


def test_refusal_rules():
    from fdtde.analysis.identify import refusal_reasons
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
    proc = subprocess.run([sys.executable, "-m", "fdtde.cli", "calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap",
                           "--preset", bad, "-o", tmp_path / "c.json"], capture_output=True, text=True)
    assert proc.returncode == 4 and "non-physical" in proc.stderr and "g_b = -13 is negative" in proc.stderr
