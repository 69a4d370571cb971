"""Replay: the shadow consistency check, and a twin that reproduces the simulated indices."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fdtde.paper.compare import indices
from fdtde.control import make_controller
from fdtde.io.mcap.reader import read_run
from fdtde.io.mcap.writer import write_run
from fdtde.analysis.replay import replay
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


@pytest.mark.parametrize("name", ["ftc", "bctde", "pid"])
def test_shadow_of_the_controller_that_made_the_log_reproduces_its_command(name, paper, tmp_path):
    b = simulate(paper, make_scenario("leak-abrupt"), seeds=[5], controller=make_controller(name))
    write_run(b.run(0), tmp_path / "run.mcap")
    run = read_run(tmp_path / "run.mcap")
    r = replay(run, [name], "shadow")
    assert r.controllers[name]["rms_command_diff_v"] < 1e-9
    np.testing.assert_allclose(r.traces[name]["u"], run["u"], atol=1e-9)


def test_twin_reproduces_the_simulated_indices(paper, tmp_path):
    # a log made by the FTC on the paper's plant; the twin of each controller should land near
    # that controller's own simulation (measured: FTC 0.0047 vs 0.0049 mm, BCTDE 0.0052 vs 0.0051,
    # PID 6.54 vs 6.55)
    run = simulate(paper, make_scenario("healthy"), seeds=[7]).run(0)
    r = replay(run, ["pid", "bctde", "ftc"], "twin")
    for name, tol in (("pid", 0.05), ("bctde", 0.3), ("ftc", 0.3)):
        own = indices(simulate(paper, make_scenario("healthy"), seeds=[7], controller=make_controller(name)))[0][0]
        assert abs(r.controllers[name]["rms_error_mm"] / own - 1) < tol, (name, r.controllers[name], own)


def test_twin_carries_the_leak_of_the_log(paper):
    run = simulate(paper, make_scenario("leak-abrupt", ct0=5e-8), seeds=[8]).run(0)
    r = replay(run, ["bctde", "bctde-notde"], "twin")
    # without its TDE the backstepping loop feels the leak the log revealed (measured 3.0 mm)
    assert r.controllers["bctde-notde"]["rms_error_mm"] > 10 * r.controllers["bctde"]["rms_error_mm"]


def test_cli_json(log_dir, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "replay",
            log_dir / "leak5.mcap",
            "--mode",
            "twin",
            "--controllers",
            "pid,ftc",
            "--json",
            "-o",
            tmp_path,
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["mode"] == "twin" and set(d["controllers"]) == {"pid", "ftc"}
    assert {"rms_error_mm", "rms_effort_v"} <= set(d["controllers"]["ftc"])
    assert (tmp_path / "replay_twin.png").stat().st_size > 10_000
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "replay", log_dir / "h1.mcap", "--json"], capture_output=True, text=True
    )
    d = json.loads(proc.stdout)
    assert d["mode"] == "shadow" and d["controllers"]["ftc"]["rms_command_diff_v"] < 1e-9
