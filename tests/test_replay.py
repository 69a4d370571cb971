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
from fdtde.replays import replay_run as replay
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


def test_a_long_log_is_replayed_by_windows_in_bounded_memory(log_dir, monkeypatch, tmp_path):
    """Over MAX_SAMPLES a replay is refused, naming --window; a window is read alone and replayed from t = 0."""
    import fdtde.replays.core as rp
    from fdtde import api
    from fdtde._util.errors import UsageError

    log = log_dir / "h3.mcap"  # 30 s at 200 Hz, made by the FTC
    full = api.replay(log, ["ftc"], mode="twin")
    monkeypatch.setattr(rp, "MAX_SAMPLES", 4000)
    with pytest.raises(UsageError, match="log spans 30 s, more than 4000 samples.*--window T0,T1"):
        api.replay(log, ["ftc"], mode="twin")  # refused from the index, before reading
    from fdtde.io.reader import load_log

    with pytest.raises(UsageError, match="log has more than 4000 samples"):
        api.replay(load_log(log), ["ftc"])  # a run in memory
    w = api.replay(log, ["ftc"], mode="twin", window=(10.0, 25.0))
    assert w.time[0] == 0.0 and len(w.time) == 3001 and w.time[-1] == pytest.approx(15.0)
    assert not w.controllers["ftc"]["diverged"]
    # the FTC's twin tracks the window as it tracks the whole log (measured: see the assertion's message)
    ratio = w.controllers["ftc"]["rms_error_mm"] / full.controllers["ftc"]["rms_error_mm"]
    assert 0.5 < ratio < 2.0, (w.controllers, full.controllers)
    with pytest.raises(UsageError, match="window has 4001 samples"):
        api.replay(log, ["ftc"], window=(0.0, 20.0))  # the window itself too long
    monkeypatch.undo()
    cli = [sys.executable, "-m", "fdtde.cli", "replay", log, "--controllers", "ftc"]
    proc = subprocess.run([*cli, "--window", "10,25", "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["controllers"]["ftc"]["rms_command_diff_v"] >= 0
    bad = subprocess.run([*cli, "--window", "10"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--window takes T0,T1" in bad.stderr and "Traceback" not in bad.stderr
