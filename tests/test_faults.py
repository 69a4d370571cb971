"""The fault library: each fault injected where it belongs, against ground truth the plant gives directly."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from fdtde.model.faults import ALL, FaultSpec, drift_offset, fault_array
from fdtde.model.params import I_FC, I_GB, I_HA, I_KF, I_PS
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import fault_scenario, make_scenario
from fdtde.sim.simulate import simulate

ABRUPT = dict(alpha=1e6, onset_s=-1.0)  # there before the run began: at full size throughout


@pytest.fixture(scope="module")
def quiet():
    p = load_preset("paper")
    return dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, pressure_noise_std=0.0))


@pytest.mark.parametrize(
    "name,size,scale",
    [
        ("valve-gain-loss", 0.3, {I_HA: 0.7}),
        ("supply-pressure-drop", 0.25, {I_PS: 0.75}),
        ("friction-increase", 1.5, {I_GB: 1.5, I_KF: 1.5, I_FC: 1.5}),
    ],
)
def test_parameter_faults_on_eq6_are_the_plant_with_that_parameter(quiet, name, size, scale):
    """At full size from t = 0, the faulty run is the healthy run of a plant with the parameter changed."""
    faulty = simulate(quiet, fault_scenario([FaultSpec(name, size, **ABRUPT)], duration_s=5.0), seeds=[1])
    true = quiet.plant.pack()[None, :].copy()
    for i, k in scale.items():
        true[0, i] *= k
    ref = simulate(
        quiet,
        make_scenario("healthy", duration_s=5.0),
        seeds=[1],
        plant_params=true,
        model_params=quiet.plant.pack()[None, :],
    )
    np.testing.assert_allclose(faulty["x1"], ref["x1"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(faulty["x3"], ref["x3"], rtol=1e-9, atol=1e-3)
    np.testing.assert_allclose(faulty["u"], ref["u"], rtol=0, atol=1e-9)
    assert faulty.metadata[0]["healthy"] is False and faulty.metadata[0]["faults"][0]["fault"] == name


def test_sensor_faults_change_the_readings_by_their_size(quiet):
    bias = simulate(
        quiet,
        fault_scenario([FaultSpec("pressure-sensor-bias", 2e5, alpha=2.0, onset_s=3.0)], duration_s=8.0),
        seeds=[1],
    )
    t = bias.time
    read = bias["p1"][0] - 0.5 * (quiet.plant.P_s + bias["x3"][0])  # no noise: the reading's error
    truth = np.where(t < 3.0, 0.0, 2e5 * -np.expm1(-2.0 * (t - 3.0)))
    np.testing.assert_allclose(read, truth, atol=1e-6)
    np.testing.assert_allclose(bias["p2"][0], 0.5 * (quiet.plant.P_s - bias["x3"][0]), atol=1e-6)
    drift = simulate(
        quiet,
        fault_scenario([FaultSpec("position-sensor-drift", 1e-4, alpha=1.0, onset_s=2.0)], duration_s=8.0),
        seeds=[1],
    )
    f = fault_array([FaultSpec("position-sensor-drift", 1e-4, alpha=1.0, onset_s=2.0)])
    offset = np.array([drift_offset(tk, f) for tk in drift.time])
    assert offset[-1] == pytest.approx(1e-4 * (6.0 - (1 - np.exp(-6.0))), rel=1e-9)
    q = quiet.sensors.position_quantum
    assert np.max(np.abs(drift["y"][0] - drift["x1"][0] - offset)) <= 0.5 * q + 1e-12
    # the loop follows the reading: the piston moves away by the offset, the pressures do not see it
    assert abs((drift["x1"][0] - drift["y_d"][0])[-1] + offset[-1]) < 2e-5


def test_an_external_leak_shows_in_the_chamber_pressures_of_the_bench_only():
    bench, paper = load_preset("bench"), load_preset("paper")
    leak = [FaultSpec("external-leakage", 3e-8, alpha=8.0, onset_s=5.0)]
    for preset, drops in ((bench, True), (paper, False)):
        h = simulate(preset, make_scenario("healthy", duration_s=15.0), seeds=[2])
        f = simulate(preset, fault_scenario(leak, duration_s=15.0), seeds=[2])
        late = h.time > 10.0
        s_h = np.mean((h["p1"][0] + h["p2"][0])[late])
        s_f = np.mean((f["p1"][0] + f["p2"][0])[late])
        # a leak out of chamber 1 lowers P1 + P2 (two pressure states); eq. (6) keeps it at P_s
        assert (s_f < s_h - 2e6) if drops else abs(s_f - s_h) < 1e3, (preset.name, s_h, s_f)
        # and in δ̂ on both, as a steady offset (the flow it takes out is not in the model)
        assert abs(np.mean(f["delta_hat"][0][late]) - np.mean(h["delta_hat"][0][late])) > 10.0


def test_every_fault_on_the_bench_moves_what_it_should():
    bench = load_preset("bench")
    h = simulate(bench, make_scenario("healthy", duration_s=12.0), seeds=[3])
    late = h.time > 8.0

    def run(*specs):
        return simulate(bench, fault_scenario(list(specs), duration_s=12.0), seeds=[3])

    gain = run(FaultSpec("valve-gain-loss", 0.4, alpha=8.0, onset_s=4.0))
    rms = lambda r: np.sqrt(np.mean(r["u"][0][late] ** 2))  # noqa: E731
    assert rms(gain) > 1.3 * rms(h)  # the loop opens the valve more
    sup = run(FaultSpec("supply-pressure-drop", 0.3, alpha=8.0, onset_s=4.0))
    assert np.mean((sup["p1"][0] + sup["p2"][0])[late]) < 0.8 * np.mean((h["p1"][0] + h["p2"][0])[late])
    fr = run(FaultSpec("friction-increase", 3.0, alpha=8.0, onset_s=4.0))
    assert np.mean(np.abs(fr["p1"][0] - fr["p2"][0])[late]) > 1.5 * np.mean(np.abs(h["p1"][0] - h["p2"][0])[late])
    two = run(
        FaultSpec("valve-gain-loss", 0.4, alpha=8.0, onset_s=4.0), FaultSpec("pressure-sensor-bias", 3e5, onset_s=4.0)
    )
    assert [f["fault"] for f in two.metadata[0]["faults"]] == ["valve-gain-loss", "pressure-sensor-bias"]
    assert np.mean((two["p1"][0] - gain["p1"][0])[late]) == pytest.approx(3e5, rel=0.1)


def test_fault_specs_refuse_what_no_actuator_has():
    from fdtde._util.errors import UsageError

    with pytest.raises(UsageError, match="unknown fault"):
        FaultSpec("rust", 1.0)
    with pytest.raises(UsageError, match="valve-gain-loss size must be in"):
        FaultSpec("valve-gain-loss", 1.5)
    with pytest.raises(UsageError, match="given twice"):
        fault_array([FaultSpec("valve-gain-loss", 0.1), FaultSpec("valve-gain-loss", 0.2)])
    assert set(ALL) >= {"internal-leakage", "external-leakage", "position-sensor-drift"}


def test_cli_injects_two_faults_and_writes_the_truth(tmp_path):
    out = tmp_path / "two.mcap"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "simulate",
            "--preset",
            "bench",
            "--duration",
            "8",
            "--fault",
            "internal-leakage",
            "--fault-size",
            "2.5e-8",
            "--fault",
            "friction-increase",
            "--fault-size",
            "1.5",
            "--alpha",
            "8",
            "--alpha",
            "0.5",
            "-o",
            out,
            "--json",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert [(f["fault"], f["alpha"]) for f in doc["faults"]] == [("internal-leakage", 8.0), ("friction-increase", 0.5)]
    assert doc["fault"]["ct0"] == 2.5e-8
    import fdtde

    back = fdtde.load_log(out)
    assert back.metadata["faults"] == doc["faults"] and back.healthy is False
    bad = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "simulate", "--fault", "valve-gain-loss", "-o", tmp_path / "x.mcap"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "one size per fault" in bad.stderr and bad.stderr.count("\n") == 1
