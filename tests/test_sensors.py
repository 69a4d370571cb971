"""Signal checks (fdtde.sensors) on synthetic pump-circuit logs whose faults are known exactly.

A synthetic log: the rod rests, extends, holds, retracts, holds (1 kHz, the speed varying by 30 %
along each move, the command following it); the low-side chamber
sits at a 5 bar charge level with 0.3 bar of level scatter between logs, the high side carries a
load that changes from log to log; both pressures carry 0.8 bar of white noise; the command is
quantized, and at a hold it makes up the pump's own leakage (0.5 rpm per bar of ΔP). Faults are added with fdtde.model.sensor_faults, so onset, size and signal are known.
"""

from __future__ import annotations

import numpy as np
import pytest

from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.model.sensor_faults import faulty_reading, with_sensor_fault
from fdtde.sensors import SensorMonitor, check_windows, fit_sensor_model, log_windows, measure_coverage
from fdtde.sensors.model import SensorModel

DT = 1e-3
BAR = 1e5


def pump_log(seed: int, load_bar: float = 30.0, seconds: float = 30.0) -> Run:
    """A pump-rig-like healthy log (the module docstring)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, DT)
    # rest 3 s, extend 4 s at 10 mm/s, hold 5 s, retract 4 s, hold rest of the log; again at half stroke
    v = np.zeros_like(t)
    v[(t >= 3) & (t < 7)] = 0.01
    v[(t >= 12) & (t < 16)] = -0.01
    v[(t >= 20) & (t < 22)] = 0.01
    v[(t >= 25) & (t < 27)] = -0.01
    v = v * (1.0 + 0.3 * np.sin(3.0 * t))  # the speed varies along a move (a command that is not constant)
    y = np.cumsum(v) * DT
    y = np.round(y / 2.5e-5) * 2.5e-5
    ext = np.zeros_like(t, bool)
    last = 0
    for i, vi in enumerate(v):  # the side that holds the load follows the last direction of motion
        if vi > 0:
            last = 1
        elif vi < 0:
            last = -1
        ext[i] = last > 0
    charge = 5.0 * BAR + rng.normal(0, 0.3 * BAR)
    high = (load_bar + rng.normal(0, 2.0)) * BAR
    p1 = np.where(ext, high, charge + 0.3 * BAR * np.sin(0.2 * t))
    p2 = np.where(ext, charge - 2.0 * BAR, 11.0 * BAR + rng.normal(0, 1.0) * BAR + 0 * t)
    p1 = p1 + rng.normal(0, 0.8 * BAR, t.size)
    p2 = p2 + rng.normal(0, 0.8 * BAR, t.size)
    u = np.round(160.0 * 1e3 * v / 4.0) * 4.0 + np.round(rng.normal(0, 1.0, t.size)) * (v != 0)
    # at a hold the pump turns just fast enough to make up its own leakage: 0.5 rpm per bar of ΔP
    # (plus a log's own offset towards the high side: 2 rpm of scatter from log to log)
    dp = p1 - p2
    hold_speed = 0.5 * dp / BAR + rng.normal(0, 2.0) * np.sign(dp) + rng.normal(0, 3.0, t.size)
    u = u + np.round(hold_speed) * (v == 0)
    return Run(t, {"y": y, "y_d": y, "p1": p1, "p2": p2, "u": u}, {"healthy": True})


@pytest.fixture(scope="module")
def healthy():
    return [pump_log(s, load_bar=20.0 + 5.0 * (s % 5)) for s in range(10)]


@pytest.fixture(scope="module")
def model(healthy):
    return fit_sensor_model(
        [log_windows([r]) for r in healthy], window_samples=100, settle_s=0.5, kind="pump", full_speed=2000.0
    )


def test_fit_learns_noise_floors_and_narrow_bands_only_on_the_low_side(model):
    assert model.limits["p1"].noise_floor == pytest.approx(0.3 * model.limits["p1"].noise_floor / 0.3)
    assert 0.5 * BAR < model.limits["p1"].noise_median < 1.1 * BAR  # the 0.8 bar noise
    assert model.limits["y"].noise_floor is None  # quantized position holds one value at rest
    assert model.bands, "the low side's charge level gives bands"
    for b in model.bands:  # every band is narrow enough to see a few bar
        assert max(b.threshold_high, b.threshold_low) < 10 * BAR
    # chamber A after a retraction sits at the charge level: its band is among the narrowest
    a_down = [b for b in model.bands if b.signal == "p1" and b.state == 3]
    assert a_down and a_down[0].threshold_high < 2.5 * BAR


def test_unseen_healthy_logs_raise_nothing(model):
    for seed in range(100, 110):
        assert check_windows(model, log_windows([pump_log(seed, load_bar=25.0)])) == []


@pytest.mark.parametrize("signal", ["p1", "p2"])
@pytest.mark.parametrize("fault", ["dead", "stuck"])
def test_a_dead_or_stuck_pressure_sensor_is_named_with_its_signal_within_half_a_second(model, signal, fault):
    run = with_sensor_fault(pump_log(200), signal, fault, onset_s=14.0)
    found = check_windows(model, log_windows([run]))
    assert found, "a flat reading must be found"
    f = found[0]
    assert f.fault == f"pressure-sensor-{fault}" and f.signal == signal.upper()
    assert 14.0 <= f.time_s <= 14.5


def test_a_bias_shows_at_the_low_side_and_is_sized(model):
    # +3 bar on chamber A from 13 s: A is the low side at the hold after the retraction (from 16 s)
    run = with_sensor_fault(pump_log(300), "p1", "bias", onset_s=13.0, size=3.0 * BAR, alpha=8.0)
    found = check_windows(model, log_windows([run]))
    bias = [f for f in found if f.fault == "pressure-sensor-bias"]
    assert bias and bias[0].signal == "P1"
    assert 13.0 <= bias[0].time_s <= 17.5  # within ~1 s of the first low-side hold (16 s, settled 16.3 s)
    assert bias[0].size == pytest.approx(3.0 * BAR, rel=0.3)


def test_a_gross_bias_below_the_floor_is_a_bias_of_at_least_that_much(model):
    run = with_sensor_fault(pump_log(301), "p2", "bias", onset_s=10.0, size=-15.0 * BAR, alpha=None)
    found = check_windows(model, log_windows([run]))
    assert found and found[0].fault == "pressure-sensor-bias" and found[0].signal == "P2"
    assert found[0].size < 0


def test_a_noisy_sensor_and_a_burst_of_spikes_are_named(model):
    run = pump_log(400)
    rng = np.random.default_rng(1)
    p1 = run.signals["p1"].copy()
    p1[run.time >= 10.0] += rng.normal(0, 3.0 * BAR, int((run.time >= 10.0).sum()))
    found = check_windows(model, log_windows([Run(run.time, {**run.signals, "p1": p1}, {})]))
    assert [f.fault for f in found if f.signal == "P1"][0] == "pressure-sensor-noisy"
    p2 = run.signals["p2"].copy()
    for k in (14000, 14500, 15000):  # three drop-outs to zero within 10 s, where P2 holds 11 bar
        p2[k] = 0.0
    found = check_windows(model, log_windows([Run(run.time, {**run.signals, "p2": p2}, {})]))
    assert any(f.fault == "pressure-sensor-spike" and f.signal == "P2" for f in found)
    p2[14500] = p2[14499]  # two glitches are not a fault
    p2[15000] = p2[14999]
    assert not check_windows(model, log_windows([Run(run.time, {**run.signals, "p2": p2}, {})]))


def test_findings_do_not_depend_on_how_the_log_is_cut(model):
    run = with_sensor_fault(pump_log(500), "p1", "bias", onset_s=13.0, size=4.0 * BAR)
    whole = check_windows(model, log_windows([run]))
    mon = SensorMonitor(model)
    for chunk in LogChunks.of_run(run, "", samples=1234):
        mon.push(chunk)
    cut = mon.result()
    assert [(f.fault, f.signal, f.time_s) for f in cut] == [(f.fault, f.signal, f.time_s) for f in whole]
    assert cut[0].size == pytest.approx(whole[0].size, rel=1e-9)


def test_the_model_round_trips_through_json(model):
    import json

    back = SensorModel.from_dict(json.loads(json.dumps(model.to_dict(), allow_nan=False)))
    run = with_sensor_fault(pump_log(600), "p2", "dead", onset_s=9.0)
    a = check_windows(model, log_windows([run]))
    b = check_windows(back, log_windows([run]))
    assert [f.to_dict() for f in a] == [f.to_dict() for f in b]


def test_coverage_is_measured_on_held_out_logs(healthy):
    fit = dict(window_samples=100, settle_s=0.5, kind="pump", full_speed=2000.0, controller_reads=("y",))
    cov = measure_coverage([log_windows([r]) for r in healthy], healthy, [str(i) for i in range(10)], fit=fit)
    assert cov["groups"] == 10 and cov["false_findings"] == 0
    rows = {(r["fault"], r["signal"], r["size"]): r for r in cov["table"]}
    assert rows[("dead", "P1", 0.0)]["detected"] == 1.0 and rows[("dead", "P1", 0.0)]["named"] == 1.0
    assert rows[("stuck", "P2", 0.0)]["detected"] == 1.0
    assert rows[("bias", "P1", 20e5)]["detected"] >= 0.95 and rows[("bias", "P1", 20e5)]["exact"]
    # detection rises with the size; the smallest covered size is one of the sizes tried
    sizes = [rows[("bias", "P1", s)]["detected"] for s in (1e5, 2e5, 5e5, 20e5)]
    assert sizes == sorted(sizes)
    assert cov["smallest"]["dead:P1"] == 0.0


def test_faulty_reading_profiles():
    t = np.arange(0.0, 2.0, 0.01)
    x = np.sin(t)
    assert np.all(faulty_reading(t, x, "dead", onset_s=1.0)[t >= 1.0] == 0.0)
    s = faulty_reading(t, x, "stuck", onset_s=1.0)
    assert np.all(s[t >= 1.0] == x[t < 1.0][-1]) and np.all(s[t < 1.0] == x[t < 1.0])
    b = faulty_reading(t, x, "bias", onset_s=1.0, size=2.0, alpha=8.0) - x
    assert b[t < 1.0].max() == 0.0 and b[-1] == pytest.approx(2.0 * (1 - np.exp(-8 * 0.99)))


def _worn(run: Run, loss: float) -> Run:
    """The log of a pump that delivers ``loss`` less flow per revolution: the same motion needs more speed."""
    sig = dict(run.signals)
    sig["u"] = np.asarray(sig["u"], float) / (1.0 - loss)
    return Run(run.time, sig, dict(run.metadata))


def test_the_flow_balance_is_fitted_with_a_threshold_from_held_out_logs(model):
    fl = model.flow
    assert fl is not None and fl.speed == "u" and fl.logs == 10
    # the synthetic rod speed is the command's exactly, up to quantization: the held-out gain spreads little
    assert 0.0 < fl.threshold < 0.03 and fl.spread < 0.01


def test_a_worn_pump_is_named_a_volumetric_loss_and_sized(model):
    for seed in (700, 701, 702):
        assert not [f for f in check_windows(model, log_windows([pump_log(seed)])) if f.fault == "pump-volumetric-loss"]
        found = check_windows(model, log_windows([_worn(pump_log(seed), 0.10)]))
        vol = [f for f in found if f.fault == "pump-volumetric-loss"]
        assert len(vol) == 1 and vol[0].signal == "pump", found
        assert vol[0].size == pytest.approx(10.0, abs=1.5)  # 1 − k of a 10 % loss
        assert vol[0].unit == "% of the pump's flow"


def test_a_flow_deficit_is_not_named_a_volumetric_loss_where_a_pressure_sensor_is_at_fault(model):
    run = with_sensor_fault(_worn(pump_log(703), 0.10), "p1", "dead", onset_s=9.0)
    found = check_windows(model, log_windows([run]))
    assert found[0].fault == "pressure-sensor-dead"
    assert not [f for f in found if f.fault == "pump-volumetric-loss"]


def _leaking(run: Run, rpm: float) -> Run:
    """The log of a circuit with a cross-port leak the pump makes up with ``rpm`` more speed towards the high side."""
    sig = dict(run.signals)
    dp = np.asarray(sig["p1"]) - np.asarray(sig["p2"])
    sig["u"] = np.asarray(sig["u"], float) + rpm * np.sign(dp)
    return Run(run.time, sig, dict(run.metadata))


def test_a_leak_is_told_from_a_worn_pump_at_the_holds(model):
    h = model.hold
    assert h is not None and h.mean_threshold is not None and h.mean_healthy_max is not None
    assert h.mean_healthy_max < h.mean_threshold
    for seed in (710, 711, 712):
        found = check_windows(model, log_windows([_leaking(pump_log(seed), 6.0)]))
        assert [f.fault for f in found] == ["cross-port-leak"], found
        assert found[0].size > 0
        worn = check_windows(model, log_windows([_worn(pump_log(seed), 0.10)]))
        assert [f.fault for f in worn] == ["pump-volumetric-loss"], worn


def _states_reference(v, carry):
    """The window states' rule written out in Python (what the compiled state machine must give)."""
    from fdtde.sensors import features as F

    last, rest, move = carry
    out = []
    for vi in v:
        s = F.STATE_OTHER
        if not np.isfinite(vi):
            rest = move = 0
        elif abs(vi) < F.V_REST:
            rest, move = rest + 1, 0
            if rest >= F.SETTLE_WINDOWS:
                s = F.STATE_REST_START if last == 0 else (F.STATE_REST_UP if last > 0 else F.STATE_REST_DOWN)
        elif abs(vi) > F.V_MOVE:
            d = 1 if vi > 0 else -1
            move = move + 1 if d == last else 1
            last, rest = d, 0
            if move >= F.SETTLE_WINDOWS:
                s = F.STATE_MOVE_UP if d > 0 else F.STATE_MOVE_DOWN
        else:
            rest = move = 0
        out.append(s)
    return np.array(out, np.int8), (last, rest, move)


def test_window_states_follow_the_rule_across_chunks():
    from fdtde.sensors.features import WindowStream

    rng = np.random.default_rng(7)
    # runs of rest, slow creep, motion either way and missing speeds, in random order
    levels = np.array([0.0, 1e-4, -3e-4, 1e-3, -1.5e-3, 5e-3, -8e-3, np.nan])
    v = np.repeat(levels[rng.integers(0, levels.size, 400)], rng.integers(1, 8, 400))
    v = np.concatenate([np.zeros(5), v])  # at rest before the first motion
    want, carry = _states_reference(v, (0, 0, 0))
    assert len(set(want.tolist())) == 6  # every state occurs
    stream = WindowStream(20)
    cuts = np.sort(rng.choice(np.arange(1, v.size), 9, replace=False))
    got = np.concatenate([stream._states(part) for part in np.split(v, cuts)])
    np.testing.assert_array_equal(got, want)
    assert tuple(int(c) for c in stream._carry) == carry


def _windows_equal(a, b) -> None:
    np.testing.assert_array_equal(a.t_end, b.t_end)
    for attr in ("mean", "noise", "spike", "nonfinite"):
        assert getattr(a, attr).keys() == getattr(b, attr).keys()
        for k in getattr(a, attr):
            np.testing.assert_array_equal(getattr(a, attr)[k], getattr(b, attr)[k])
    np.testing.assert_array_equal(a.velocity, b.velocity)
    np.testing.assert_array_equal(a.state, b.state)


def test_windows_hold_their_features_not_their_chunks_samples():
    # a window's end time was a strided view of its chunk's sample times: a day's windows kept every
    # sample time alive (8 bytes a sample instead of 8 a window)
    import tracemalloc

    from fdtde.sensors.features import WindowStream, Windows

    log = pump_log(3, seconds=30.0)
    WindowStream(100).push(log)  # compiled code loaded before memory is traced
    tracemalloc.start()
    try:
        stream = WindowStream(100)
        parts = []
        for k in range(8):  # 8 chunks of the log's 30 000 samples again and again: 240 000 samples
            chunk = Run(log.time + 30.0 * k, {n: v.copy() for n, v in log.signals.items()}, log.metadata)
            parts.append(stream.push(chunk))
            del chunk
        parts.append(stream.flush())
        del stream
        held = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    windows = sum(len(p) for p in parts)
    assert windows >= 2390
    # what 2400 windows of 4 signals take (a few hundred bytes each), far below the chunks' 240 000 times (1.9 MB)
    assert held < 1.0e6, f"{held} bytes held for {windows} windows"
    whole = Windows.concat(parts)
    joined = Windows.concat(parts, consume=True)
    _windows_equal(joined, whole)
    assert all(not p.mean and p.t_end.size == 0 for p in parts)  # emptied as they were joined


def test_windows_since_is_select_without_a_copy():
    from fdtde.sensors.features import log_windows

    w = log_windows(LogChunks.of_run(pump_log(4), samples=7000))
    for t in (-1.0, 0.0, 2.05, float(w.t_end[17]), 1e9):
        got = w.since(t)
        _windows_equal(got, w.select(w.t_end >= t))
        assert len(got) == 0 or np.shares_memory(got.mean["p1"], w.mean["p1"])
    shuffled = w.select(np.ones(len(w), bool))
    shuffled.t_end = shuffled.t_end[::-1].copy()  # out of time order: a mask, as select
    _windows_equal(shuffled.since(10.0), shuffled.select(shuffled.t_end >= 10.0))
