"""fdtde on the real pump-controlled rig's recorded runs (../shared/data/real-eha/, never copied here).

Skipped, with one line saying where the data belong, when the folder is absent.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import fdtde
from fdtde.model.sensor_faults import with_sensor_fault
from pipelines.real_bench import study as rb
from fdtde.model.presets import load_preset

ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "datasets" / "maps" / "real-eha.toml"
DATA = Path(os.environ.get("FDTDE_REAL_EHA") or ROOT.parent / "shared" / "data" / "real-eha")
FILES = rb.rig_files(DATA)
needs_data = pytest.mark.skipif(not FILES, reason=rb.missing_data_message(DATA))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True)


def _file(level: int, stroke: int) -> Path:
    return next(f for f in FILES if f.stem == f"exp_data_{level}_{stroke}")


def test_the_pipeline_says_where_the_data_belong_when_they_are_absent(tmp_path, monkeypatch):
    monkeypatch.setenv("FDTDE_REAL_EHA", str(tmp_path / "nowhere"))
    p = subprocess.run([sys.executable, "-m", "pipelines.real_bench"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 3
    assert p.stderr.count("\n") == 1 and "../shared/data/real-eha/" in p.stderr and "nowhere" in p.stderr


@needs_data
def test_the_map_reads_a_50_mm_run_with_the_rigs_preset_and_its_units():
    run = fdtde.load_log(_file(4, 4), map=MAP, preset="real-eha")
    assert run.sample_period == pytest.approx(1e-3)
    assert 0.0495 < run["y"].max() < 0.0505  # the 50 mm stroke, in metres
    assert 40e5 < run["p1"].max() < 55e5  # chamber A under load level 4 (README: ~43 bar extending)
    assert abs(run["u"]).max() < 2000 and "aux_speed" in run.signals


@needs_data
def test_calibrate_and_detect_with_the_rigs_preset_report_a_fit_the_paper_preset_is_refused(tmp_path):
    logs = [_file(2, 2), _file(4, 3)]
    cal = tmp_path / "c.json"
    p = _cli("calibrate", *logs, "--map", MAP, "--preset", "real-eha", "-o", cal)
    assert p.returncode == 0, p.stderr
    assert "model fit: preset 'real-eha' explains R^2 = 0.9" in p.stdout
    fit = json.loads(cal.read_text())["model_fit"]
    assert fit["r2"] > 0.85 and fit["windows"] == 118
    p = _cli("detect", _file(3, 3), "--map", MAP, "--calibration", cal, "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["alarms"] == 0 and doc["model_fit"]["r2"] > 0.85 and not doc["model_fit"]["worse_than_calibration"]
    # the paper's valve preset, with the speed read as a ±15 "V" command so that it passes plausibility
    volts = tmp_path / "volts.toml"
    volts.write_text(MAP.read_text().replace('column = "ADC1_Channel_9"', 'column = "ADC1_Channel_9"\nscale = 0.01'))
    p = _cli("calibrate", _file(1, 1), _file(2, 1), "--map", volts, "--preset", "paper", "-o", tmp_path / "x.json")
    assert p.returncode == 4 and "preset 'paper' does not describe these logs" in p.stderr
    assert "fdtde identify" in p.stderr and p.stderr.count("\n") == 1
    assert not (tmp_path / "x.json").exists()


@needs_data
def test_identify_refuses_with_exit_10_never_a_usage_error(tmp_path):
    volts = tmp_path / "volts.toml"
    volts.write_text(MAP.read_text().replace('column = "ADC1_Channel_9"', 'column = "ADC1_Channel_9"\nscale = 0.01'))
    p = _cli("identify", _file(1, 1), "--map", volts, "--preset", "paper", "-o", tmp_path / "id.toml")
    assert p.returncode == 10, p.stderr
    assert "non-physical" in p.stderr and not (tmp_path / "id.toml").exists()


@needs_data
def test_the_pump_identification_of_the_rig_matches_the_shipped_preset(tmp_path):
    files = [_file(lvl, s) for lvl in (2, 3) for s in (1, 2, 3, 4)]
    out = tmp_path / "rig.toml"
    p = _cli("identify", *files, "--groups", "2,2,2,2,3,3,3,3", "--map", MAP, "--preset", "real-eha", "-o", out, "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    shipped = load_preset("real-eha")
    # the displacement over the piston area (the speed per rpm) is what these runs pin down
    ratio = doc["estimates"]["h_a"] / doc["estimates"]["h_c"]
    assert ratio == pytest.approx(shipped.plant.h_a / shipped.plant.h_c, rel=0.1)
    assert doc["input"] == "u" and doc["held_out_r2"]["model_fit"] > 0.8
    assert load_preset(out).plant.kind == "pump"


@needs_data
def test_a_pressure_bias_added_to_a_recording_is_exact_and_only_where_it_was_added():
    r = rb.load_rig([_file(3, 2)], load_preset("real-eha"), MAP)[0]
    onset = rb.phase_times(r.run)["hold"]
    f = with_sensor_fault(r.run, "p2", "bias", onset_s=onset, size=2e5, alpha=None)
    t = r.run.time - r.run.time[0]
    d = f["p2"] - r.run["p2"]
    assert (d[t < onset] == 0).all() and d[t >= onset] == pytest.approx(2e5)
    assert (f["p1"] == r.run["p1"]).all() and f.metadata["sensor_fault"]["fault"] == "bias"


@needs_data
def test_auto_grouped_by_load_level_on_the_real_rig_picks_a_detector_whose_folds_stay_silent():
    """**Real** data, 20 runs: each load level held out of a calibration on the others. cusum-leak raises
    alarms on a level it did not see (a new load moves its residual along the leak's direction), so `auto`
    passes it and cusum-normalized and takes threshold-normalized, whose held-out levels stay silent."""
    from fdtde.calibration.from_logs import calibrate

    preset = load_preset("real-eha")
    runs = rb.load_rig(FILES, preset, MAP)
    cal = calibrate([r.run for r in runs], detector="auto", preset=preset, group_by=[f"L{r.level}" for r in runs])
    v = cal.validation
    alarms = {c["detector"]: c["alarms"] for c in v["candidates"]}
    assert cal.detector.name == "threshold-normalized" and alarms["threshold-normalized"] == 0, v["selection"]
    assert alarms["cusum-leak"] > 0 and v["groups"] == 5
