"""Chunked processing is exact: a log cut into chunks anywhere gives what the whole log gives, bit for bit.

The bench plant on a pick-and-place profile (holds, break-aways: the envelope's conditions and
the nuisance regressors carry state across boundaries), with an internal leak so that alarms,
re-arms and Ĉ_t are all exercised; every detector, with the envelope and the leak sizer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdtde import api
from fdtde.detect.detection import LevelHistogram
from fdtde.io.chunks import LogChunks, chunks_of
from fdtde.io.reader import open_log
from fdtde.io.mcap.reader import read_run
from fdtde.io.mcap.writer import write_run

DETECTORS = ("threshold", "cusum", "leakage", "threshold-normalized", "cusum-normalized", "cusum-leak")


@pytest.fixture(scope="module")
def bench_runs():
    kw = dict(preset="bench", profile="pick-and-place", duration_s=24.0)
    healthy = [api.simulate(seed=s, profile_seed=s, **kw) for s in (1, 2)]
    leak = api.simulate(seed=5, profile_seed=5, scenario="leak-incipient", ct0=3e-8, onset_s=12.0, **kw)
    return healthy, leak


@pytest.fixture(scope="module")
def calibrations(bench_runs):
    healthy, _ = bench_runs
    return {d: api.calibrate(healthy, detector=d) for d in DETECTORS}


def _same(a, b):
    assert a.to_dict() == b.to_dict()
    assert a.level(0.95) == b.level(0.95) and a.size_summary() == b.size_summary()
    np.testing.assert_array_equal(a.alarm_outside_calibration, b.alarm_outside_calibration)
    for k in ("time", "statistic", "active", "size", "size_std", "outside_envelope"):
        x, y = getattr(a.series, k), getattr(b.series, k)
        assert (x is None) == (y is None), k
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=k)


@pytest.mark.parametrize("detector", DETECTORS)
def test_any_chunking_gives_the_whole_record(bench_runs, calibrations, detector):
    _, leak = bench_runs
    cal = calibrations[detector]
    whole = cal.evaluate(leak, size=True)
    assert whole.alarm and whole.ct_hat is not None and whole.samples == len(leak)
    for n in (997, 4096, 3):
        if n == 3 and detector != "cusum-normalized":
            continue  # three samples a chunk (the least): slow, once is enough
        chunked = cal.evaluate(LogChunks.of_run(leak, samples=n), size=True)
        _same(whole, chunked)


def test_without_series_the_summary_is_the_same(bench_runs, calibrations):
    _, leak = bench_runs
    cal = calibrations["cusum-normalized"]
    full = cal.evaluate(leak, size=True)
    lean = cal.evaluate(LogChunks.of_run(leak, samples=3000), size=True, keep_series=False)
    assert lean.series is None and lean.alarm_events.active is None
    assert lean.to_dict() == full.to_dict() and lean.size_summary() == full.size_summary()
    with pytest.raises(Exception, match="kept no per-sample series"):
        lean.to_dataframe()


def test_the_residual_in_chunks_is_the_whole_residual(bench_runs):
    from fdtde.estimation.residual import ResidualStream
    from fdtde.estimation.residual import compute_residual, estimator_of, model_of, replay_estimator

    _, leak = bench_runs
    whole = compute_residual(leak)  # the replay: the log's estimator, the bench's [detection] on top
    model = model_of(leak)
    est = replay_estimator(estimator_of(leak, model), model)
    assert est.damping_tc == 30.0  # the damping adaptation's state crosses the cuts too
    rs = ResidualStream(model, est)
    parts = [rs.push(c) for c in chunks_of(leak, 1234)]
    np.testing.assert_array_equal(np.concatenate([p.psi for p in parts]), whole.psi)
    np.testing.assert_array_equal(np.concatenate([p.delta_hat for p in parts]), whole.delta_hat)
    from fdtde.detect.conditions import ConditionState, conditions, conditions_chunk

    at_once = conditions(whole)
    state = ConditionState()
    cut = [conditions_chunk(p.time, p.psi[:, 1], state) for p in parts]
    for c in ("at_rest", "breakaway"):
        np.testing.assert_array_equal(np.concatenate([x[c] for x in cut]), at_once[c])
    assert at_once["at_rest"].any() and at_once["breakaway"].any()  # the profile rests


def test_a_streamed_mcap_log_reads_as_the_whole_file(bench_runs, tmp_path):
    _, leak = bench_runs
    path = tmp_path / "leak.mcap"
    write_run(leak, path)
    whole = read_run(path)
    log = open_log(path, samples=1500)
    assert log.streamed and log.metadata == whole.metadata and log.start_ns == whole.start_ns
    parts = list(log)
    assert len(parts) > 3
    got = log.read()
    np.testing.assert_array_equal(got.time, whole.time)
    assert got.signals.keys() == whole.signals.keys()
    for k in whole.signals:
        np.testing.assert_array_equal(got.signals[k], whole.signals[k])


def test_a_gap_between_chunks_is_refused_with_its_time(bench_runs):
    _, leak = bench_runs
    cut = leak.time.size // 2
    keep = np.ones(leak.time.size, bool)
    keep[cut] = False  # one sample missing, right at a boundary
    holed = type(leak)(
        time=leak.time[keep], signals={k: v[keep] for k, v in leak.signals.items()}, metadata=leak.metadata
    )
    from fdtde.estimation.residual import ResidualStream
    from fdtde.estimation.residual import estimator_of, model_of
    from fdtde._util.errors import InputError

    model = model_of(holed)
    rs = ResidualStream(model, estimator_of(holed, model), path="holed.mcap")
    with pytest.raises(InputError, match=r"holed.mcap.*not uniformly sampled.*t = "):
        for c in chunks_of(holed, cut):
            rs.push(c)


def test_level_histogram_quantiles_are_close_to_exact():
    rng = np.random.default_rng(0)
    x = np.abs(rng.normal(0, 0.3, 200_000))
    h = LevelHistogram()
    h.add(x[:70_000])
    h.add(x[70_000:])
    for q in (0.5, 0.95, 0.999):
        assert h.quantile(q) == pytest.approx(np.quantile(x, q), rel=2e-3)
    assert np.isnan(LevelHistogram().quantile(0.5))


@pytest.mark.parametrize("preset", ["paper", "bench"])
def test_a_run_simulated_in_chunks_is_the_run_simulated_at_once(preset):
    from fdtde.model.presets import load_preset
    from fdtde.sim.scenarios import make_scenario
    from fdtde.sim.simulate import ClosedLoop, simulate

    p = load_preset(preset)
    scen = make_scenario("leak-incipient", duration_s=6.0, onset_s=2.0, profile="pick-and-place", profile_seed=2)
    steps = np.array([[3.0, 50.0], [np.inf, 0.0]])
    whole = simulate(p, scen, seeds=[3, 4], load_steps=steps, days=[1, 2])
    loop = ClosedLoop(p, scen, seeds=[3, 4], load_steps=steps, days=[1, 2])
    parts = []
    for n in (1, 2, 500, 333, 10_000):  # ragged chunks, the last one short
        if not loop.done:
            parts.append(loop.advance(n))
    assert loop.done and sum(b.time.size for b in parts) == whole.time.size
    np.testing.assert_array_equal(np.concatenate([b.time for b in parts]), whole.time)
    np.testing.assert_array_equal(np.concatenate([b.data for b in parts], axis=2), whole.data)
    np.testing.assert_array_equal(np.concatenate([b.controller_states for b in parts], axis=2), whole.controller_states)
    if whole.stamp_offsets is not None:
        np.testing.assert_array_equal(np.concatenate([b.stamp_offsets for b in parts], axis=1), whole.stamp_offsets)
    assert parts[0].metadata == whole.metadata


def test_simulate_to_writes_the_log_write_run_writes(tmp_path):
    kw = dict(preset="bench", scenario="leak-abrupt", duration_s=4.0, seed=2, profile="trapezoid")
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_run(api.simulate(**kw), a)
    summary = api.simulate_to(b, chunk_samples=123, **kw)
    ra, rb = read_run(a), read_run(b)
    assert summary["samples"] == len(ra) and ra.metadata == rb.metadata
    np.testing.assert_array_equal(ra.time, rb.time)
    for k in ra.signals:
        np.testing.assert_array_equal(ra.signals[k], rb.signals[k], err_msg=k)
    from fdtde._util.metrics import tracking_indices

    e, u = tracking_indices(ra["x1"] - ra["y_d"], ra["u"])
    assert summary["rms_error_mm"] == pytest.approx(e, rel=1e-9) and summary["rms_effort_v"] == pytest.approx(
        u, rel=1e-9
    )


def test_a_corrupt_chunk_far_into_a_streamed_log_is_named_by_its_file_offset(bench_runs, tmp_path):
    from fdtde._util.errors import InputError

    _, leak = bench_runs
    path = tmp_path / "leak.mcap"
    write_run(leak, path)
    from fdtde.io.mcap.index import mcap_index

    chunks = mcap_index(path).chunks
    pos, length = chunks[int(len(chunks) * 0.7)][:2]  # a chunk 70 % into the file
    data = bytearray(path.read_bytes())
    data[pos + length // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(InputError) as whole:
        read_run(path)
    with pytest.raises(InputError) as streamed:
        list(open_log(path, samples=500))
    assert str(streamed.value) == str(whole.value) and "at byte" in str(whole.value)


def test_a_series_preview_stays_small_and_keeps_the_peaks():
    from fdtde.detect.stream import SeriesPreview

    rng = np.random.default_rng(2)
    n = 1_000_003
    t = np.arange(n) * 1e-3
    z = np.abs(rng.normal(size=n))
    z[777_777] = 50.0  # one alarm-sized spike
    c = np.linspace(0.0, 1e-8, n)
    pv = SeriesPreview(points=500)
    for a in range(0, n, 65_537):
        sl = slice(a, a + 65_537)
        pv.add({"t": t[sl], "statistic": z[sl], "ct_hat": c[sl], "ct_hat_std": c[sl] * 0.1})
    out = pv.arrays()
    assert 500 <= out["time"].size <= 1000 and np.all(np.diff(out["time"]) > 0)
    assert out["statistic"].max() == 50.0 and out["time"][0] == 0.0
    np.testing.assert_allclose(out["size"][[0, -1]], [c[: pv.width].mean(), c[-1]], rtol=0.01, atol=1e-11)


def test_a_window_of_a_streamed_log_reads_the_same_samples(bench_runs, tmp_path):
    _, leak = bench_runs
    path = tmp_path / "leak.mcap"
    write_run(leak, path)
    streamed, whole = open_log(path, samples=700), LogChunks.of_run(read_run(path), samples=700)
    a, b = streamed.window(7.3, 15.1), whole.window(7.3, 15.1)
    assert a.time[0] >= 7.3 and a.time[-1] <= 15.1 and a.time.size > 1000
    np.testing.assert_array_equal(a.time, b.time)
    for k in b.signals:
        np.testing.assert_array_equal(a.signals[k], b.signals[k])


def test_what_the_fast_reader_cannot_stream_is_read_whole_the_same(tmp_path):
    # big-endian CDR payloads: only the reference reader decodes them; open_log falls back to it
    from mcap.writer import Writer

    from fdtde.io.mcap.logformat import SAMPLE_FIELDS, SAMPLES_SCHEMA, SAMPLES_TOPIC, schema_text

    path = tmp_path / "be.mcap"
    n = 3000
    t = np.arange(n) * 0.005
    cols = np.column_stack([t, 0.01 * np.sin(t), 0.01 * np.sin(t), 8e6 + 0 * t, 7e6 + 0 * t, 0.1 * np.cos(t)])
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema(SAMPLES_SCHEMA, "ros2msg", schema_text(SAMPLE_FIELDS, SAMPLES_SCHEMA).encode())
        cid = w.register_channel(SAMPLES_TOPIC, "cdr", sid)
        for k in range(n):
            w.add_message(
                cid,
                log_time=int(t[k] * 1e9),
                publish_time=int(t[k] * 1e9),
                data=b"\x00\x00\x00\x00" + cols[k].astype(">f8").tobytes(),
            )
        w.finish()
    log = open_log(path)
    assert not log.streamed
    got, whole = log.read(), read_run(path)
    np.testing.assert_array_equal(got.time, whole.time)
    np.testing.assert_array_equal(got.signals["p2"], cols[:, 4])


def test_a_log_too_large_to_read_whole_is_refused_by_the_whole_log_commands(bench_runs, tmp_path, monkeypatch):
    import subprocess
    import sys
    from fdtde._util.errors import InputError
    from fdtde.io.mcap import reader as mcap_reader

    _, leak = bench_runs
    path = tmp_path / "day.mcap"
    write_run(leak, path)
    monkeypatch.setattr(mcap_reader, "available_memory", lambda: 1000)  # as if the log were too large
    with pytest.raises(InputError, match=r"day.mcap.*reading it whole needs about .* GiB.*shorter log"):
        read_run(path)
    assert len(list(open_log(path))) >= 1  # streaming reads it anyway
    cal = Path(__file__).resolve().parents[1] / "pipelines" / "calibration.json"

    def cli(*args):
        code = (
            "import sys\nfrom fdtde.io.mcap import reader as mcap_reader\n"
            f"mcap_reader.available_memory = lambda: 1000\nfrom fdtde.cli import main\nsys.exit(main({list(args)!r}))"
        )
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)

    # a command that reads the log whole refuses it in one line
    p = cli("isolability", "--log", str(path), "--calibration", str(cal))
    assert p.returncode == 3 and len(p.stderr.strip().splitlines()) == 1 and "shorter log" in p.stderr, p.stderr
    # identify reads a stretch of it, chunk by chunk: not refused for its size (this log is a leak's: refused as that)
    p = cli("identify", str(path), "-o", str(tmp_path / "p.toml"))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert f"{path}: its metadata says the run is faulty" in p.stderr and "shorter log" not in p.stderr
    assert not (tmp_path / "p.toml").exists()


def test_core_only_reading_gives_the_same_core_and_detection(tmp_path, bench_runs, calibrations):
    # a simulated log carries its ground truth on /fdtde/extra; detection reads without it
    _, run = bench_runs
    assert set(run.signals) - {"y", "y_d", "p1", "p2", "u"}, "the simulated log should carry extras"
    path = tmp_path / "x.mcap"
    write_run(run, path)
    full = open_log(path, samples=3000).read()
    core = open_log(path, samples=3000, extra=False).read()
    assert set(core.signals) == {"y", "y_d", "p1", "p2", "u"}
    for k in core.signals:
        np.testing.assert_array_equal(core.signals[k], full.signals[k])
    np.testing.assert_array_equal(core.time, full.time)
    for d in ("threshold", "cusum-leak"):
        a = calibrations[d].evaluate(open_log(path, samples=3000), keep_series=False)
        b = calibrations[d].evaluate(open_log(path, samples=3000, extra=False), keep_series=False)
        assert a.to_dict() == b.to_dict() and a.alarms > 0
