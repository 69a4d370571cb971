"""Identification on simulated logs recovers the true parameters; its preset is usable."""

from __future__ import annotations

import json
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
