"""The separation experiment (``fdtde excite --separate``) and the joint fit with its log (own simulation).

Measured on the bench preset's model (2026-12-20): external leakage against a supply drop is separated
by every candidate (worst relative margin of the truth 10-52 %); internal leakage against a valve gain
loss by none (the leak's own hypothesis trails by 0.5-2 % of its score on every candidate and day).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from fdtde.experiments.separation import design_separation
from fdtde.calibration.bank import calibrate_bank
from fdtde.calibration.fitting import calibrate_residuals
from fdtde.calibration.result import CalibrationSettings
from fdtde.detect.factory import make_detector
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.faults import FaultSpec
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import fault_scenario, make_scenario
from fdtde.sim.simulate import simulate

PAIR = ("internal-leakage", "valve-gain-loss")


@pytest.fixture(scope="module")
def bench():
    return load_preset("bench")


def test_external_leak_and_supply_drop_are_separated(bench):
    d = design_separation(bench, ("external-leakage", "supply-pressure-drop"), days=(100, 103))
    assert d.separates
    worst = d.margins[d.family]["worst"]
    assert worst > d.required and worst > 0.05  # measured 0.52 (load-passes)
    assert len(d.margins[d.family]["cases"]) == 4  # two truths x two days
    pk = d.excitation.to_dict()["peaks"]
    assert pk["travel_m"] <= 0.015 + 1e-9 and pk["speed_m_s"] <= 0.010 + 1e-9


def test_internal_leak_and_gain_loss_are_not_separated_on_the_bench_model(bench):
    d = design_separation(bench, PAIR, days=(100, 103))
    assert not d.separates
    leak_cases = [c for m in d.margins.values() for c in m["cases"] if c["truth"] == "internal-leakage"]
    # the leak's own hypothesis never leads by the bank's margin: the valve gain loss fits it as well or better
    assert max(c["margin"] for c in leak_cases) < d.required


def test_cli_refuses_then_forced_writes(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, a)], capture_output=True, text=True)  # noqa: E731
    out = tmp_path / "sep.csv"
    p = run("excite", "--separate", ",".join(PAIR), "--preset", "bench", "-o", out)
    assert p.returncode == 11, p.stderr
    assert "no experiment within the limits separates" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) <= 4  # progress lines, then one error line
    assert not out.exists()
    p = run("excite", "--separate", ",".join(PAIR), "--preset", "bench", "-o", out, "--force", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["separates"] is False and out.exists() and out.with_suffix(".mcap").exists()
    p = run("excite", "--separate", "internal-leakage", "--preset", "bench", "-o", out)
    assert p.returncode == 2 and "two faults" in p.stderr


def test_diagnose_fits_the_separation_log_jointly(bench):
    est = ResidualEstimator.from_preset_table(bench.estimator)
    b = simulate(bench, make_scenario("healthy", duration_s=120.0, profile="multisine"), seeds=[1, 2], days=[0, 1])
    cal = calibrate_residuals(
        b.residuals(bench, est), [], CalibrationSettings(method="max-margin"), make_detector("threshold-normalized")
    )
    cal.bank = calibrate_bank([b.run(0), b.run(1)], bench.plant, settle_s=cal.settle_s)
    size = 2.5e-8
    log = simulate(
        bench,
        fault_scenario([FaultSpec(PAIR[0], size, 8.0, 8.0)], duration_s=16.0, profile="multisine"),
        seeds=[5],
        days=[100],
    ).run(0)
    alone = cal.diagnose(log)
    assert alone.diagnosis == "unknown" and sorted(alone.indistinguishable) == sorted(PAIR)  # measured
    assert alone.separation is None
    design = design_separation(bench, PAIR, days=(100,))
    dur = sum(design.reference.moves) + sum(design.reference.holds) + 1.0
    scen = dataclasses.replace(
        fault_scenario([FaultSpec(PAIR[0], size, 8.0, 0.0)], duration_s=dur), reference=design.reference
    )
    sep = simulate(bench, scen, seeds=[6], days=[100]).run(0)
    d = cal.diagnose(log, separation=sep)
    assert d.separation is not None and "separation log" in d.reason
    assert d.to_dict()["separation"][0]["fault"] in PAIR
    leak = next(c for c in d.separation if c.fault == PAIR[0])
    assert abs(leak.size / size - 1.0) < 0.3  # one size explains both logs
    assert d.candidates == alone.candidates  # the log's own fit is kept
