"""Diagnosis: each fault injected into a simulation and recovered (or honestly not), against the truth.

Measured on the runs below (one noise seed each unless said): paper plant, threshold detector
calibrated on two healthy sine runs; bench plant, cusum-normalized on 20 min of healthy multisine
and pick-and-place.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import fdtde
from fdtde.diagnosis.bank_scan import scan
from fdtde.calibration.result import CalibrationSettings
from fdtde.calibration.bank import calibrate_bank
from fdtde.calibration.fitting import calibrate_residuals
from fdtde.diagnosis.bank import decide, fit_bank
from fdtde.diagnosis.bank_healthy import covered, healthy_segment
from fdtde.diagnosis.whitening import PHYSICAL, whiten
from fdtde.diagnosis.equations import equation_residuals
from fdtde.diagnosis.signatures import signatures
from fdtde.detect.factory import make_detector
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.faults import FaultSpec
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import fault_scenario, make_scenario
from fdtde.sim.simulate import simulate


def _calibration(preset, detector, profiles, duration_s):
    est = ResidualEstimator.from_preset_table(preset.estimator)
    res, runs = [], []
    for p in profiles:
        b = simulate(
            preset,
            make_scenario("healthy", duration_s=duration_s, profile=p, profile_seed=1),
            seeds=[1, 2],
            days=[0, 1],
        )
        res += b.residuals(preset, est)
        runs += [b.run(0), b.run(1)]
    cal = calibrate_residuals(res, [], CalibrationSettings(method="max-margin"), make_detector(detector))
    cal.bank = calibrate_bank(runs, preset.plant, settle_s=cal.settle_s)
    return cal


@pytest.fixture(scope="module")
def paper_cal():
    return _calibration(load_preset("paper"), "threshold", ("sine",), 60.0)


@pytest.fixture(scope="module")
def bench_cal():
    return _calibration(load_preset("bench"), "cusum-normalized", ("multisine", "pick-and-place"), 300.0)


def _run(preset, specs, seed=5, profile="sine", duration_s=20.0):
    return simulate(
        preset, fault_scenario(specs, duration_s=duration_s, profile=profile, profile_seed=3), seeds=[seed], days=[100]
    ).run(0)


@pytest.mark.parametrize(
    "name,size,tol",
    [
        ("external-leakage", 3e-8, 0.10),  # measured 3.02e-8
        (
            "supply-pressure-drop",
            0.3,
            0.35,
        ),  # measured 0.397: eq. 6 has no chamber equation; the linear signature overshoots
        ("pressure-sensor-bias", 3e5, 0.25),  # measured 3.5e5 (the target: within 25 %)
    ],
)
def test_paper_plant_faults_are_isolated_and_sized(paper_cal, name, size, tol):
    d = paper_cal.diagnose(_run(load_preset("paper"), [FaultSpec(name, size)]))
    assert d.diagnosis == name, d.to_dict()
    best = d.candidates[0]
    assert best.fault == name and abs(best.size / size - 1) < tol, best
    lo, hi = best.size_ci95
    assert lo < best.size < hi
    assert d.first_alarm_s >= 6.0 and d.isolated_at_s is not None and d.isolated_at_s >= d.first_alarm_s


def test_bench_valve_gain_loss_is_isolated_and_sized(bench_cal):
    d = bench_cal.diagnose(_run(load_preset("bench"), [FaultSpec("valve-gain-loss", 0.3)], profile="multisine"))
    assert d.diagnosis == "valve-gain-loss", d.to_dict()
    assert d.candidates[0].size == pytest.approx(0.3, rel=0.25)  # measured 0.25


def test_bench_external_leak_is_told_from_a_supply_drop(bench_cal):
    """Both pull P1 + P2 down; only the leak takes oil out of chamber 1 alone (the chamber-rate residual).

    Before the chamber-rate equation a leak of 1e-8 was called a supply drop in 39 of 50 report runs.
    """
    bench = load_preset("bench")
    d = bench_cal.diagnose(_run(bench, [FaultSpec("external-leakage", 1e-8)], profile="multisine"))
    assert d.diagnosis == "external-leakage", d.to_dict()
    assert d.candidates[0].size == pytest.approx(1e-8, rel=0.5)  # measured 1.3e-8 (β(P) of the bench)
    d = bench_cal.diagnose(_run(bench, [FaultSpec("supply-pressure-drop", 0.4)], profile="multisine"))
    assert d.diagnosis == "supply-pressure-drop", d.to_dict()
    assert d.candidates[0].size == pytest.approx(0.4, rel=0.05)  # from where P1 + P2 settles: 0.40


def test_the_bank_detects_a_friction_increase_on_its_own(bench_cal):
    """Seal friction × 2 moves the mechanics residual far more than δ̂ (the controller absorbs it).

    Measured with this calibration on seeds 1-4 (2026-12-19, the SOED at L = 1): the detector silent in
    all, the bank alarms at 7.2-12.4 s and sizes 1.91-1.92. Since 2026-12-20 (the bench's L = 2, its
    replay's damping adaptation) the detector catches it too (seed 1: 6.4 s); the bank is checked on its
    own here, with the detector's alarms taken away.
    """
    import dataclasses

    from fdtde.detect.base import Alarms

    run = _run(load_preset("bench"), [FaultSpec("friction-increase", 2.0)], profile="multisine", seed=1)
    silent = dataclasses.replace(
        bench_cal.evaluate(run), alarm_events=Alarms(np.zeros(0), None), alarm_outside_calibration=np.zeros(0, bool)
    )
    d = bench_cal.diagnose(run, detection=silent)
    assert d.detected_by == "bank" and d.diagnosis == "friction-increase", d.to_dict()
    assert 6.0 <= d.first_alarm_s <= 8.0
    assert d.candidates[0].size == pytest.approx(2.0, rel=0.1)
    assert bench_cal.bank.threshold == pytest.approx(max(2.0 * bench_cal.bank.healthy_max, 100.0))
    old = type(bench_cal)(**{**bench_cal.__dict__, "bank": None})  # a calibration from before the bank
    assert old.diagnose(run, detection=silent).diagnosis == "healthy"


def test_alarms_outside_the_envelope_do_not_stop_the_bank(bench_cal):
    """A detector alarm raised outside the calibration envelope is no detection, but the bank still scans:
    the friction increase it sees is named (it answered `unknown` unseen before 2026-12-20); with nothing
    for the bank either, the answer stays `unknown`, never `healthy`."""
    import dataclasses

    from fdtde.detect.base import Alarms

    def outside(det):
        return dataclasses.replace(
            det, alarm_events=Alarms(np.array([6.5]), None), alarm_outside_calibration=np.array([True])
        )

    run = _run(load_preset("bench"), [FaultSpec("friction-increase", 2.0)], profile="multisine", seed=1)
    d = bench_cal.diagnose(run, detection=outside(bench_cal.evaluate(run)))
    assert d.detected_by == "bank" and d.diagnosis == "friction-increase", d.to_dict()
    scen = make_scenario("healthy", duration_s=20.0, profile="multisine", profile_seed=3)
    healthy = simulate(load_preset("bench"), scen, seeds=[2], days=[100]).run(0)
    d = bench_cal.diagnose(healthy, detection=outside(bench_cal.evaluate(healthy)))
    assert d.diagnosis == "unknown" and "outside the calibration envelope" in d.reason, d.to_dict()


def test_bench_position_sensor_drift_is_recovered(bench_cal):
    """1 mm/s of drift: the loop follows it, so δ̂ barely moves; the mechanics see b·r (b the log's damping).

    Measured 1.12e-3 (the issue's target: within 25 %).
    """
    d = bench_cal.diagnose(
        _run(load_preset("bench"), [FaultSpec("position-sensor-drift", 1e-3)], profile="multisine", seed=1)
    )
    assert d.diagnosis == "position-sensor-drift", d.to_dict()
    assert d.candidates[0].size == pytest.approx(1e-3, rel=0.25)


def test_the_windowed_scan_equals_a_least_squares_fit_of_each_window(bench_cal):
    """scan() from cumulative sums against fit_bank's direct solve on the same windows (1e-6 relative)."""
    bench = load_preset("bench")
    run = _run(bench, [FaultSpec("valve-gain-loss", 0.3)], profile="multisine")
    res = equation_residuals(run, bench.plant)
    base, n = slice(300, 1100), 200
    sl = slice(1100, res.time.size)
    sigs = signatures(res, bench.plant)
    y, cols, c_sum = whiten(res, bench.plant, base, sl, sigs)
    score = scan(y, cols, c_sum, n, PHYSICAL)
    for end in (250, 900, 1500):
        win = slice(sl.start + end - n + 1, sl.start + end + 1)
        best = max(c["score"] for c in fit_bank(res, bench.plant, base, win, sigs) if c["physical"])
        assert score[end] == pytest.approx(best, rel=1e-6, abs=1e-6)


def test_the_scan_fits_a_signature_with_a_free_nuisance(bench_cal):
    """The external leak's second column (its chamber level): the scan's closed form against least squares."""
    bench = load_preset("bench")
    run = _run(bench, [FaultSpec("external-leakage", 3e-9)], profile="multisine")
    res = equation_residuals(run, bench.plant)
    base, n = slice(300, 1100), 200
    sl = slice(1100, res.time.size)
    sigs = signatures(res, bench.plant)
    assert sigs["external-leakage"].shape[2] == 2
    y, cols, c_sum = whiten(res, bench.plant, base, sl, sigs)
    one = {"external-leakage": cols["external-leakage"]}
    score = scan(y, one, c_sum, n, {"external-leakage": (-np.inf, np.inf)})
    for end in (250, 900, 1500):
        w = slice(end - n + 1, end + 1)
        S = np.concatenate([one["external-leakage"][w, j, :] for j in range(y.shape[1])], axis=0)
        yy = y[w].T.ravel()
        theta, *_ = np.linalg.lstsq(S, yy, rcond=None)
        e = yy - S @ theta
        glr = float(yy @ yy - e @ e) - 2 * np.log(max(n * c_sum, 2.0))
        assert score[end] == pytest.approx(glr, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("bias", [5e5, -5e5])
def test_a_pressure_sensor_bias_is_seen_in_the_chamber_level_and_named(bench_cal, bias):
    """A P1 bias moves P1 + P2 by exactly the bias; nothing else in the log moves (ground truth: the injected bias).

    Before the chamber-level equation the bank never saw 0.3 MPa (0 of 100 report runs; the rate
    equation cannot see a constant), and cusum-leak rejects offsets by design.
    """
    bench = load_preset("bench")
    healthy = equation_residuals(_run(bench, [], profile="multisine"), bench.plant)
    run = _run(bench, [FaultSpec("pressure-sensor-bias", bias)], profile="multisine")
    res = equation_residuals(run, bench.plant)
    t, lev = res.time, res.r[:, 3]
    before, after = lev[(t > 2) & (t < 6)], lev[t > 7]
    assert np.std(healthy.r[healthy.time > 2, 3]) < 20e3  # the lands hold P1 + P2 at P_s within 20 kPa
    assert np.mean(after) - np.mean(before) == pytest.approx(bias, rel=0.02)
    d = bench_cal.diagnose(run)
    assert d.diagnosis == "pressure-sensor-bias", d.to_dict()
    assert d.candidates[0].size == pytest.approx(bias, rel=0.15)


def test_the_bank_does_not_judge_rest_or_a_saturated_valve(bench_cal):
    """A healthy trapezoid holds still between ramps: static friction and the spool overlap hold any P_L and
    small command there, which the model cannot say (it scored ~1200 before rest was left out)."""
    bench = load_preset("bench")
    run = _run(bench, [], profile="trapezoid", seed=2)
    res = equation_residuals(run, bench.plant)
    b0, b1 = healthy_segment(res.time, bench_cal.settle_s)
    base, sl = slice(b0, b1), slice(b1, res.time.size)
    judged = covered(res, base, sl, bench.plant)
    still = np.abs(res.v[sl]) < 5e-4
    assert still.any() and not judged[still].any()
    sat = np.abs(res.u_e[sl]) >= 0.95 * bench.plant.u_max
    assert not judged[sat, 1:].any()  # the hydraulics are not judged where the valve saturates
    assert bench_cal.diagnose(run).diagnosis == "healthy"


def test_internal_leakage_and_valve_gain_loss_look_alike_and_are_reported_so(bench_cal):
    """Both act in the hydraulics only; where P_L follows the flow (viscous load) their shapes coincide."""
    d = bench_cal.diagnose(_run(load_preset("bench"), [FaultSpec("internal-leakage", 2.5e-8)], profile="multisine"))
    assert d.diagnosis == "unknown" and set(d.indistinguishable) == {"internal-leakage", "valve-gain-loss"}
    leak = d.candidate("internal-leakage")
    assert leak.size == pytest.approx(2.5e-8, rel=0.1)  # the size is right all the same


def test_healthy_runs_are_diagnosed_healthy(paper_cal, bench_cal):
    for preset, cal, profile in (
        (load_preset("paper"), paper_cal, "sine"),
        (load_preset("bench"), bench_cal, "multisine"),
    ):
        for seed in (7, 8):
            assert cal.diagnose(_run(preset, [], seed=seed, profile=profile)).diagnosis == "healthy"


def test_a_change_no_hypothesis_explains_is_unknown(paper_cal):
    """An oscillating pressure disturbance (not in the fault library) raises the alarm; nothing fits it."""
    paper = load_preset("paper")
    t = np.arange(4001) * 0.005
    w = np.where(t > 6.0, 1e8 * np.sin(2 * np.pi * 3.0 * t), 0.0)
    run = simulate(paper, make_scenario("healthy", duration_s=20.0), seeds=[5], pressure_rate=w[None, :]).run(0)
    d = paper_cal.diagnose(run)
    assert d.first_alarm_s is not None and d.diagnosis == "unknown", d.to_dict()
    assert "explains" in d.reason


def test_two_faults_at_once_the_bank_names_one_of_them(paper_cal):
    """The bank is single-fault: with two at once its best candidate is one of them (or it says unknown)."""
    d = paper_cal.diagnose(
        _run(
            load_preset("paper"),
            [FaultSpec("external-leakage", 3e-8), FaultSpec("pressure-sensor-bias", 3e5, onset_s=8.0)],
        )
    )
    assert d.candidates[0].fault in {"external-leakage", "pressure-sensor-bias"}
    assert d.diagnosis in {"external-leakage", "pressure-sensor-bias", "unknown"}


def test_decision_rule():
    c = lambda f, s, e=0.9, ok=True: {"fault": f, "score": s, "explained": e, "physical": ok}  # noqa: E731
    assert decide([c("a", 500.0), c("b", 100.0)])[0] == "a"
    assert decide([c("a", 500.0), c("b", 497.0)])[0] == "unknown"  # within the relative margin
    assert decide([c("a", 20.0), c("b", 1.0)])[0] == "unknown"  # below the least score
    assert decide([c("a", 500.0, e=0.05)])[0] == "unknown"  # explains too little
    assert decide([c("a", 500.0, ok=False)])[0] == "unknown"  # a non-physical size


def test_cli_diagnose_and_isolability(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, a)], capture_output=True, text=True)  # noqa: E731
    for seed in (1, 2):
        assert run("simulate", "--seed", seed, "--duration", 20, "-o", tmp_path / f"h{seed}.mcap").returncode == 0
    assert (
        run(
            "simulate",
            "--fault",
            "external-leakage",
            "--fault-size",
            "3e-8",
            "--duration",
            20,
            "-o",
            tmp_path / "ext.mcap",
        ).returncode
        == 0
    )
    assert run("calibrate", tmp_path / "h1.mcap", tmp_path / "h2.mcap", "-o", tmp_path / "c.json").returncode == 0
    bank = json.loads((tmp_path / "c.json").read_text())["bank"]  # the bank's threshold, learned too
    assert bank["n_runs"] == 2 and bank["threshold"] >= max(2.0 * bank["healthy_max"], 100.0)
    p = run("diagnose", tmp_path / "ext.mcap", "--calibration", tmp_path / "c.json", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["diagnosis"] == "external-leakage" and doc["first_alarm_s"] > 6.0
    assert {"fault", "size", "size_ci95", "unit", "score"} <= set(doc["candidates"][0])
    api = fdtde.diagnose(tmp_path / "ext.mcap", tmp_path / "c.json")
    assert api.to_dict()["candidates"] == doc["candidates"]
    p = run("isolability", "--json")
    doc = json.loads(p.stdout)
    assert ["internal-leakage", "valve-gain-loss", "only by signature shape"] in doc["pairs"]
    assert ["internal-leakage", "external-leakage", "isolable"] in doc["pairs"]  # the chamber rate
    p = run("isolability", "--preset", "paper", "--json")
    assert ["internal-leakage", "external-leakage", "only by signature shape"] in json.loads(p.stdout)["pairs"]


def test_sweep_faults_measures_the_confusion_matrix(tmp_path):
    out = tmp_path / "d.json"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "sweep",
            "--faults",
            "valve-gain-loss",
            "--seeds",
            "2",
            "--preset",
            "bench",
            "-q",
            "-o",
            out,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert set(doc["confusion"]) == {
        "healthy",
        "healthy, unseen trapezoid",
        "healthy, unseen sine",
        "valve-gain-loss 0.1",
        "valve-gain-loss 0.3",
        "valve-gain-loss 0.5",
    }
    assert sum(doc["confusion"]["valve-gain-loss 0.5"].values()) == 2 and doc["detector"] == "cusum-normalized"
    big = next(c for c in doc["cells"] if c["fault"] == "valve-gain-loss" and c["size"] == 0.5)
    assert big["runs"] == 2 and big["correct"] == 1.0  # measured over 50 runs: 100 %
    bad = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "sweep", "--faults", "rust"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "unknown fault" in bad.stderr


def test_the_diagnosis_window_default_is_written_once():
    import inspect

    import fdtde
    from fdtde.sweeps.faults import DiagnosisDesign
    from fdtde.calibration.result import Calibration
    from fdtde.cli import build_parser
    from fdtde.diagnosis.bank import diagnose
    from fdtde.diagnosis.settings import DiagnosisSettings

    # the callers leave it to the calibration's settings, whose default is the one place
    defaults = [
        inspect.signature(f).parameters["window_s"].default for f in (fdtde.diagnose, diagnose, Calibration.diagnose)
    ]
    args = build_parser(only="diagnose").parse_args(["diagnose", "x.mcap", "--calibration", "c.json"])
    assert defaults + [args.window] == [None] * 4
    assert DiagnosisDesign().window_s == DiagnosisSettings().window_s == 3.0


def test_diagnosis_settings_travel_in_the_calibration_and_are_honoured(tmp_path):
    """The bank's settings are saved with the calibration, loaded back, and what diagnose uses."""
    import dataclasses

    from fdtde.calibration.result import load_calibration
    from fdtde.diagnosis.settings import DiagnosisSettings

    logs = fdtde.sample_logs()
    strict = DiagnosisSettings(min_score=1e12)  # no hypothesis can reach it
    cal = fdtde.calibration.calibrate([logs["healthy-1"], logs["healthy-2"]], detector="leakage", diagnosis=strict)
    cal.save(tmp_path / "c.json")
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["format"] == "fdtde-calibration/2" and doc["diagnosis"]["min_score"] == 1e12
    back = load_calibration(tmp_path / "c.json")
    assert back.diagnosis == strict and back.healthy.n_runs == 2
    assert back.bank is not None and back.bank.n_runs == 2  # fdtde.calibration.calibrate learns the bank
    assert back.estimator.to_dict() == cal.estimator.to_dict() and back.preset.plant == cal.preset.plant
    assert back.to_dict() == cal.to_dict()  # typed records write the file they read
    d = back.diagnose(fdtde.open_log(logs["leak-5e-8"]))
    assert d.diagnosis == "unknown" and "no hypothesis explains" in d.reason
    relaxed = dataclasses.replace(back, diagnosis=DiagnosisSettings())
    assert relaxed.diagnose(fdtde.open_log(logs["leak-5e-8"])).candidate("internal-leakage").size > 0
    # a file of format 1 (no diagnosis settings, counts without n_) loads with the defaults
    old = dict(doc, format="fdtde-calibration/1")
    del old["diagnosis"]
    old["healthy"] = {
        ("runs" if k == "n_runs" else "windows" if k == "n_windows" else k): v for k, v in doc["healthy"].items()
    }
    old["bank"] = {("runs" if k == "n_runs" else k): v for k, v in doc["bank"].items()}
    (tmp_path / "old.json").write_text(json.dumps(old))
    was = load_calibration(tmp_path / "old.json")
    assert was.diagnosis == DiagnosisSettings() and was.healthy == back.healthy and was.bank == back.bank


def test_diagnosis_settings_refuse_nonsense():
    from fdtde._util.errors import UsageError
    from fdtde.diagnosis.settings import DiagnosisSettings

    with pytest.raises(UsageError):
        DiagnosisSettings(window_s=0.0)
    with pytest.raises(UsageError):
        DiagnosisSettings.from_dict({"min_scor": 3.0})


def test_a_diagnosis_is_typed():
    logs = fdtde.sample_logs()
    cal = fdtde.calibrate([logs["healthy-1"], logs["healthy-2"]], detector="leakage")
    d = cal.diagnose(fdtde.open_log(logs["leak-5e-8"]))
    df = d.to_dataframe()
    assert list(df.columns) == ["fault", "size", "ci95_low", "ci95_high", "unit", "score"]
    assert list(df["fault"]) == [c.fault for c in d.candidates] and len(df) == 7
    assert d.best is d.candidate(d.diagnosis)
    assert set(d.to_dict()) == {
        "diagnosis",
        "candidates",
        "first_alarm_s",
        "isolated_at_s",
        "reason",
        "indistinguishable",
        "window_s",
        "detected_by",
        "separation",
        "signal",
        "sensor_faults",
    }
    assert d.sensor_faults == [] and d.signal is None  # a leak is a process fault: no signal check fires


def test_cli_calibrate_takes_diagnosis_settings(tmp_path):
    logs = fdtde.sample_logs()
    run = lambda *a: subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, a)], capture_output=True, text=True)  # noqa: E731
    out = tmp_path / "c.json"
    p = run(
        "calibrate",
        logs["healthy-1"],
        logs["healthy-2"],
        "--diagnosis",
        "min_score=50",
        "--diagnosis",
        "window_s=4",
        "-o",
        out,
    )
    assert p.returncode == 0, p.stderr
    settings = json.loads(out.read_text())["diagnosis"]
    assert settings["min_score"] == 50.0 and settings["window_s"] == 4.0 and settings["ci_z"] == 1.96
    bad = run("calibrate", logs["healthy-1"], "--diagnosis", "min_scor=50", "-o", tmp_path / "bad.json")
    assert bad.returncode == 2 and "min_scor" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad.json").exists()
