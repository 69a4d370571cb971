"""Signal checks on the real pump rig's recordings (../shared/data/real-eha/, never copied here).

The rig's loop reads the position and the motor speed only, so a pressure-sensor fault added to a
recording is exact: the recording is what the rig would have logged with that sensor faulty.
Calibrated on the shared day's levels 1, 2, 4 and 5 (16 runs); judged on level 3, which the
calibration never saw. Skipped, with one line saying where the data belong, without the folder.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import fdtde
from pipelines.real_bench import study as rb
from fdtde.model.sensor_faults import with_sensor_fault

ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "datasets" / "maps" / "real-eha.toml"
DATA = Path(os.environ.get("FDTDE_REAL_EHA") or ROOT.parent / "shared" / "data" / "real-eha")
FILES = rb.rig_files(DATA)
pytestmark = pytest.mark.skipif(not FILES, reason=rb.missing_data_message(DATA))
BAR = 1e5


def _level(f: Path) -> int:
    return int(f.stem.split("_")[2])


@pytest.fixture(scope="module")
def cal():
    train = [f for f in FILES if _level(f) != 3]
    return fdtde.calibrate(train, read={"map": MAP}, preset="real-eha", detector="threshold-normalized")


@pytest.fixture(scope="module")
def held_out():
    return {f.stem: fdtde.load_log(f, map=MAP, preset="real-eha") for f in FILES if _level(f) == 3}


def test_the_calibration_stores_checks_bands_and_a_coverage_table(cal):
    s = cal.sensors
    assert s is not None and s.kind == "pump" and s.controller_reads == ("y", "aux_speed")
    assert {"p1", "p2"} <= set(s.limits) and s.hold is not None
    assert any(b.signal == "p1" and b.state == 3 for b in s.bands)  # A after a retraction: the low side
    # the flow balance on the measured motor speed: the held-out runs' gain spreads little (measured 1.1 %
    # on these 16 runs, 0.7 % on all 20; threshold 4.7 %), so a pump that lost 6 % of its flow is seen
    assert s.flow is not None and s.flow.speed == "aux_speed" and s.flow.logs == 16
    assert s.flow.spread < 0.015 and s.flow.threshold < 0.06
    cov = cal.sensor_coverage
    assert cov["groups"] == 16 and cov["false_findings"] == 0
    rows = {(r["fault"], r["signal"], r["size"]): r for r in cov["table"]}
    for sig in ("P1", "P2"):
        assert rows[("dead", sig, 0.0)]["detected"] == 1.0 and rows[("dead", sig, 0.0)]["exact"]
        assert rows[("stuck", sig, 0.0)]["detected"] == 1.0
    a2, a20 = rows[("bias", "P1", 2e5)], rows[("bias", "P1", 20e5)]
    assert a20["detected"] >= 0.95 and a20["named"] >= 0.95
    # chamber A is the low side at the holds after a retraction: a 2 bar bias is named within 1 s of one
    assert a2["named_within_1s_of_low_side_rest"] >= 0.9 and a2["size_within_25pct"] >= 0.85
    # chamber B is the low side only after an extension, and its level there spreads more (measured 71 %
    # for 20 bar over all onsets, 47 % for 2 bar at its low-side rests): held here so it cannot fall
    assert rows[("bias", "P2", 20e5)]["detected"] >= 0.65


def test_the_dead_sensor_example_is_a_named_sensor_fault(cal, held_out):
    # exp_data_3_4 with chamber A's sensor dead from 15 s (the example: it read HEALTHY)
    run = with_sensor_fault(held_out["exp_data_3_4"], "p1", "dead", onset_s=15.0)
    d = cal.diagnose(run)
    assert d.diagnosis == "pressure-sensor-dead" and d.signal == "P1" and d.detected_by == "signal-checks"
    assert 15.0 <= d.isolated_at_s <= 15.5
    doc = d.to_dict()
    assert doc["sensor_faults"][0]["signal"] == "P1"


def test_held_out_healthy_runs_raise_nothing_and_a_healthy_answer_says_what_it_sees(cal, held_out):
    for name, run in held_out.items():
        det = cal.evaluate(run, keep_series=False)
        assert det.sensor_faults == () and not det.alarm, name
        cov = det.coverage
        assert any("dead or stuck P1" in s for s in cov["sees"]) and cov["cannot_see"]


@pytest.mark.parametrize("sig", ["p1", "p2"])
def test_dead_and_stuck_sensors_are_named_within_their_targets(cal, held_out, sig):
    hits = {"dead": [], "stuck": []}
    for run in held_out.values():
        for onset in (8.0, 15.0, 22.0):
            for fault, limit in (("dead", 0.5), ("stuck", 1.0)):
                found = cal.evaluate(with_sensor_fault(run, sig, fault, onset_s=onset), keep_series=False).sensor_faults
                first = found[0] if found else None
                hits[fault].append(
                    first is not None
                    and first.fault == f"pressure-sensor-{fault}"
                    and first.signal == sig.upper()
                    and first.time_s - onset <= limit
                )
    assert np.mean(hits["dead"]) >= 0.95 and np.mean(hits["stuck"]) >= 0.90


@pytest.mark.parametrize("sig", ["p1", "p2"])
def test_a_20_bar_bias_is_named_with_its_signal(cal, held_out, sig):
    named = []
    for run in held_out.values():
        for onset in (8.0, 15.0, 22.0):
            found = cal.evaluate(
                with_sensor_fault(run, sig, "bias", onset_s=onset, size=20 * BAR), keep_series=False
            ).sensor_faults
            named.append(bool(found) and found[0].fault == "pressure-sensor-bias" and found[0].signal == sig.upper())
            if named[-1]:
                assert found[0].size == pytest.approx(20 * BAR, rel=0.3)
    assert np.mean(named) >= 0.9


def test_a_2_bar_bias_on_chamber_a_is_named_and_sized_on_the_held_out_level(cal, held_out):
    found, sized = [], []
    for run in held_out.values():
        for onset in (8.0, 15.0, 22.0):
            f = cal.evaluate(with_sensor_fault(run, "p1", "bias", onset_s=onset, size=2 * BAR), keep_series=False)
            f = f.sensor_faults
            ok = bool(f) and f[0].signal == "P1" and f[0].fault == "pressure-sensor-bias"
            found.append(ok)
            if ok:
                sized.append(abs(f[0].size / (2 * BAR) - 1.0) <= 0.25)
    assert np.mean(found) >= 0.9 and np.mean(sized) >= 0.8
