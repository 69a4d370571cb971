"""Controllers of the comparison: tracking, determinism, Table 2 ordering, what the TDE buys."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fdtde.paper.compare import compare_preset as compare, indices
from fdtde.control import CONTROLLERS, load_gains, make_controller, parse_controller_list
from fdtde._util.errors import InputError, UsageError
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

# Index 1 bound per controller, scenario 1, paper preset and sensors [mm] (measured in brackets)
BOUND_MM = {
    "pid": 8.0,  # 6.55
    "bctde": 0.01,  # 0.0051
    "bctde-notde": 0.2,  # 0.118
    "ftc": 0.01,  # 0.0049
    "ftc-notde": 3.0,  # 2.05, the valve saturating most of the time (see the report)
    "ftc-fixed": 0.01,
}  # 0.0045


@pytest.fixture(scope="module")
def scenario1():
    from fdtde.model.presets import load_preset

    return compare(load_preset("paper"), 1, list(CONTROLLERS), n_seeds=3)


@pytest.fixture(scope="module")
def scenario2():
    from fdtde.model.presets import load_preset

    return compare(load_preset("paper"), 2, list(CONTROLLERS), n_seeds=3)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_each_controller_is_stable_and_tracks(name, scenario1):
    b = scenario1.traces[name]
    assert np.isfinite(b.data).all()
    e, u = scenario1.indices[name]
    assert (e < BOUND_MM[name]).all(), e
    late = np.abs(b.signal("x1") - b.signal("y_d"))[:, b.time > 20]
    assert late.max() < 3 * BOUND_MM[name] * 1e-3  # no drift away at the end
    assert np.abs(b.signal("u")).max() <= 10.0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_is_deterministic_for_a_fixed_seed(name, paper, scenario2):
    again = simulate(paper, make_scenario("leak-abrupt"), seeds=[1], controller=make_controller(name))
    np.testing.assert_array_equal(again.data[0], scenario2.traces[name].data[1])


def test_table2_ordering_of_index_1(scenario1, scenario2):
    for cmp in (scenario1, scenario2):
        m = {c: np.mean(cmp.indices[c][0]) for c in ("pid", "bctde", "ftc")}
        assert m["pid"] > m["bctde"] > m["ftc"], m


def test_tde_buys_a_measured_margin_in_scenario_2(scenario2):
    m = {c: np.mean(scenario2.indices[c][0]) for c in CONTROLLERS}
    assert m["bctde-notde"] > 50 * m["bctde"]  # measured 163x
    assert m["ftc-notde"] > 100 * m["ftc"]  # measured 370x


def test_fixed_gain_ablation_holds_eta(scenario2):
    np.testing.assert_array_equal(scenario2.traces["ftc-fixed"].signal("eta_hat"), 2.0)
    assert (np.diff(scenario2.traces["ftc"].signal("eta_hat"), axis=1) >= 0).all()


def test_backstepping_model_part_without_tde(noise_free):
    # Without its TDE, the backstepping law relies on the model terms alone, so this checks the
    # signs of eq. (42) (three are misprinted in the paper): +g_b·x2 in x3d alone flipped would
    # leave 2·g_b·x2/g_a ≈ 17 MPa uncompensated. Measured 0.118 mm; with its TDE 0.004 mm.
    b = simulate(noise_free, make_scenario("healthy"), seeds=[0], controller=make_controller("bctde-notde"))
    assert indices(b)[0][0] < 0.2
    b = simulate(noise_free, make_scenario("healthy"), seeds=[0], controller=make_controller("bctde"))
    assert indices(b)[0][0] < 0.01


def test_gains_files_are_validated(tmp_path):
    good = tmp_path / "g.toml"
    good.write_text("[pid]\nkp = 1200.0\n[ftc-fixed]\neta0 = 5.0\n")
    cfg = load_gains(good)
    assert make_controller("pid", cfg).gains.kp == 1200.0
    assert make_controller("ftc-fixed", cfg).gains.eta0 == 5.0
    assert make_controller("ftc", cfg).gains.eta0 == 0.0
    for text, err in (
        ("[ftc]\nbogus = 1\n", InputError),
        ("[lqr]\nq = 1\n", InputError),
        ("[ftc]\nvarpi = 0\n", UsageError),
        ("[ftc]\ngamma = -80\n", UsageError),
        ("[bctde]\nkb2 = -1\n", UsageError),
        ("[pid\n", InputError),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(err):
            load_gains(bad)
    with pytest.raises(UsageError):
        parse_controller_list("pid,pid")
    with pytest.raises(UsageError, match="known: pid"):
        parse_controller_list("pid,lqr")


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def test_compare_json_and_bad_input(tmp_path):
    proc = _cli(
        "compare", "--scenario", "2", "--controllers", "pid,bctde,ftc", "--seeds", "2", "--json", "-o", tmp_path / "cmp"
    )
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["scenario"] == 2 and set(r["controllers"]) == {"pid", "bctde", "ftc"}
    assert r["controllers"]["ftc"]["paper_rms_error_mm"] == 0.1824
    assert {"rms_error_mm", "rms_effort_v", "rms_error_mm_std"} <= set(r["controllers"]["pid"])
    for fig in r["figures"]:
        assert (tmp_path / "cmp" / fig).stat().st_size > 10_000
    (tmp_path / "g.toml").write_text("[ftc]\nvarpi = -40\n")
    for args, code in (
        (("--scenario", "3"), 2),
        (("--controllers", "lqr"), 2),
        (("--gains", tmp_path / "g.toml"), 2),
        (("--gains", tmp_path / "none.toml"), 3),
    ):
        p = _cli("compare", *args)
        assert p.returncode == code and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert "Traceback" not in p.stderr


def test_reproduction_report_is_generated(tmp_path):
    from fdtde.paper.reproduce import run_reproduction

    r = run_reproduction(tmp_path, n_seeds=2, n_small_seeds=2)
    doc = (tmp_path / "README.md").read_text()
    for heading in (
        "## Summary",
        "## Table 2",
        "## Ablations",
        "## Why our numbers differ",
        "## Beyond the paper: robustness",
        "## Figures",
    ):
        assert heading in doc
    assert r["ordering_holds"] == {1: True, 2: True}
    assert (tmp_path / "table2.csv").read_text().count("\n") == 7
    for name in ("fig_scenario1_controllers.png", "fig_scenario2_residual.png", "fig_scenario2_adaptive_gain.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert r["explanations"]["paper_literal"]["ftc"][0] > 10  # mm: Table 1 cannot track
