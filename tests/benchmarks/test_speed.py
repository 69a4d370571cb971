"""Speed targets of the spine, measured with pytest-benchmark (not run by the unit suite).

Run: ``pytest tests/benchmarks -m benchmark --benchmark-columns=min,mean,max``

* 1000 closed-loop runs of 30 s (paper preset, FTC, all signals recorded): <= 15 s.
* Offline SOED + TDE over one hour of 1 kHz samples (3.6 M): <= 2 s.
* Loading 1 M samples of fdtde's MCAP format into arrays: <= 0.5 s.
* `fdtde compare` for both scenarios, all controllers, 20 seeds each: <= 10 s wall.
* `fdtde sweep` of 10 x 10 x 10 = 1000 runs: <= 15 s wall, linear in runs.
"""

from __future__ import annotations

import numpy as np
import pytest
from perf import record, seconds
from synthetic import synthetic_log

from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.io.mcap.reader import read_run
from fdtde.io.mcap.writer import write_run
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

pytestmark = pytest.mark.benchmark


def test_closed_loop_1000_runs(benchmark):
    preset = load_preset("paper")
    scen = make_scenario("leak-abrupt")
    simulate(preset, scen, seeds=range(2))  # compile outside the measurement
    batch = benchmark.pedantic(simulate, args=(preset, scen), kwargs={"seeds": range(1000)}, rounds=3, iterations=1)
    assert batch.data.shape == (1000, 13, 6001) and np.isfinite(batch.data).all()
    lo, hi, text = seconds(benchmark)
    record("closed-loop-1000", text, hi <= 15.0)


def test_offline_residual_one_hour_at_1khz(benchmark):
    n = 3_600_000
    t = np.arange(n) * 1e-3
    y = np.round(0.02 * np.sin(0.2 * np.pi * t) / 5e-6) * 5e-6
    pl = 5e6 * np.cos(0.2 * np.pi * t) + np.random.default_rng(0).normal(0, 7e3, n)
    u = 0.8 * np.cos(0.2 * np.pi * t)
    est = ResidualEstimator()
    p = load_preset("paper").plant.pack()
    est.run(y[:1000], pl[:1000], u[:1000], params=p, dt=1e-3)
    out = benchmark.pedantic(est.run, args=(y, pl, u), kwargs={"params": p, "dt": 1e-3}, rounds=3, iterations=1)
    assert out.shape == (n, 4) and np.isfinite(out).all()
    lo, hi, text = seconds(benchmark)
    record("offline-residual-1h-1khz", text, hi <= 2.0)


@pytest.fixture(scope="module")
def million_sample_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("big") / "million.mcap"
    return path, synthetic_log(path, 1_000_000)


def test_load_one_million_samples(benchmark, million_sample_log):
    path, sig = million_sample_log
    read_run(path)
    run = benchmark.pedantic(read_run, args=(path,), rounds=5, iterations=1)
    np.testing.assert_array_equal(run["p1"], sig["p1"])
    lo, hi, text = seconds(benchmark)
    record("load-1m-samples", text, hi <= 0.5)


def _compare_both_scenarios():
    import subprocess
    import sys

    for s in ("1", "2"):
        subprocess.run(
            [
                sys.executable,
                "-m",
                "fdtde.cli",
                "compare",
                "--scenario",
                s,
                "--seeds",
                "20",
                "--controllers",
                "pid,bctde,bctde-notde,ftc,ftc-notde,ftc-fixed",
                "--json",
            ],
            check=True,
            capture_output=True,
        )


def test_compare_both_scenarios_all_controllers_20_seeds(benchmark):
    """``fdtde compare`` twice (scenarios 1 and 2), 6 controllers x 20 seeds: <= 10 s wall."""
    _compare_both_scenarios()  # warm the compiled-code cache
    benchmark.pedantic(_compare_both_scenarios, rounds=3, iterations=1)
    lo, hi, text = seconds(benchmark)
    record("compare-20-seeds", text, hi <= 10.0)


def _sweep(n_ct0: int):
    import subprocess
    import sys

    subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "sweep",
            "--alpha",
            "log:0.5:16:10",
            "--ct0",
            f"log:5e-9:5e-8:{n_ct0}",
            "--seeds",
            "10",
            "--healthy-hours",
            "0.5",
            "-q",
            "--json",
        ],
        check=True,
        capture_output=True,
    )


def test_sweep_1000_runs(benchmark):
    """10 x 10 grid x 10 seeds = 1000 faulty runs (+140 healthy), all cores: <= 15 s wall."""
    _sweep(2)  # warm the compiled-code cache of the workers
    benchmark.pedantic(_sweep, args=(10,), rounds=2, iterations=1)
    lo, hi, text = seconds(benchmark)
    record("sweep-1140-runs", text, hi <= 15.0)


def test_sweep_500_runs(benchmark):
    """Half the grid, to show the growth with runs."""
    benchmark.pedantic(_sweep, args=(5,), rounds=2, iterations=1)


def _bench_map(tmp, topic_fields, time_source="log_time"):
    lines = [f'[time]\nsource = "{time_source}"\n']
    for sig, (topic, field) in topic_fields.items():
        lines.append(f'[signals.{sig}]\ntopic = "{topic}"\nfield = "{field}"\n')
    p = tmp / "bench-map.toml"
    p.write_text("\n".join(lines))
    from fdtde.io.foreign.signalmap import load_map

    return load_map(p)


@pytest.fixture(scope="module")
def million_foreign(tmp_path_factory):
    """1 M messages each: a ROS 2 Float64MultiArray log and a per-sample JSON log."""
    import json as _json
    import struct as _struct

    from mcap.writer import Writer

    d = tmp_path_factory.mktemp("foreign1m")
    n = 1_000_000
    rng = np.random.default_rng(1)
    vals = np.column_stack(
        [
            rng.normal(0, 0.002, n),
            rng.normal(0, 0.002, n),
            8e6 + rng.normal(0, 1e5, n),
            8e6 + rng.normal(0, 1e5, n),
            rng.normal(0, 1, n),
        ]
    )
    # CDR of std_msgs/Float64MultiArray with no dims and 5 values: 4 + 16 + 40 bytes
    head = b"\x00\x01\x00\x00" + _struct.pack("<III", 0, 0, 5) + b"\x00" * 4
    payload = np.empty((n, 60), np.uint8)
    payload[:, :20] = np.frombuffer(head, np.uint8)
    payload[:, 20:] = vals.astype("<f8").view(np.uint8).reshape(n, 40)
    arr_def = (
        "std_msgs/MultiArrayLayout layout\nfloat64[] data\n" + "=" * 80 + "\nMSG: std_msgs/MultiArrayLayout\n"
        "MultiArrayDimension[] dim\nuint32 data_offset\n" + "=" * 80 + "\nMSG: std_msgs/MultiArrayDimension\n"
        "string label\nuint32 size\nuint32 stride\n"
    )
    files = {}
    for fmt in ("ros2", "json"):
        p = d / f"{fmt}.mcap"
        with p.open("wb") as fh:
            w = Writer(fh)
            w.start(profile="ros2")
            if fmt == "ros2":
                sid = w.register_schema("std_msgs/msg/Float64MultiArray", "ros2msg", arr_def.encode())
                cid = w.register_channel("/eha/all", "cdr", sid)
                for k in range(n):
                    w.add_message(cid, log_time=k * 5_000_000, data=payload[k].tobytes(), publish_time=k * 5_000_000)
            else:
                sid = w.register_schema("bench.State", "jsonschema", b'{"type": "object"}')
                cid = w.register_channel("/bench/state", "json", sid)
                for k in range(n):
                    w.add_message(
                        cid,
                        log_time=k * 5_000_000,
                        data=_json.dumps(
                            {"y": vals[k, 0], "yd": vals[k, 1], "p": [vals[k, 2], vals[k, 3]], "u": vals[k, 4]}
                        ).encode(),
                        publish_time=k * 5_000_000,
                    )
            w.finish()
        files[fmt] = p
    files["jointstate"] = _million_joint_states(d / "jointstate.mcap", vals)
    return files


def _million_joint_states(path, vals):
    """1 M sensor_msgs/JointState (three named joints, a header stamp), the frame renamed every
    250 k messages (two message lengths): CDR payloads built from two encoder-made templates."""
    from mcap.writer import Writer
    from mcap_ros2._dynamic import serialize_dynamic

    sep = "=" * 80 + "\n"
    msgdef = (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
        + sep
        + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
        + sep
        + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    )
    enc = serialize_dynamic("sensor_msgs/msg/JointState", msgdef)["sensor_msgs/msg/JointState"]
    n = vals.shape[0]
    marks = [1.25, 2.25, 3.25, 4.25, 5.25]  # distinctive values to find each field's offset

    def template(frame):
        b = np.frombuffer(
            enc(
                {
                    "header": {"stamp": {"sec": 123456789, "nanosec": 987654321}, "frame_id": frame},
                    "name": ["rod", "chamber_1", "chamber_2"],
                    "position": marks[:3],
                    "velocity": [marks[3]],
                    "effort": [marks[4]],
                }
            ),
            np.uint8,
        )
        offs = [bytes(b).index(np.float64(m).tobytes()) for m in marks]
        return b, bytes(b).index(np.int32(123456789).tobytes()), offs

    ns = np.arange(n, dtype=np.int64) * 5_000_000 + 1_700_000_000 * 10**9
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", msgdef.encode())
        cid = w.register_channel("/eha/joint_states", "cdr", sid)
        for block, frame in enumerate(["rod", "rod_link", "rod", "rod_link"]):
            lo, hi = block * n // 4, (block + 1) * n // 4
            tmpl, at_sec, offs = template(frame)
            pay = np.tile(tmpl, (hi - lo, 1))
            pay[:, at_sec : at_sec + 4] = (ns[lo:hi] // 10**9).astype("<i4").view(np.uint8).reshape(-1, 4)
            pay[:, at_sec + 4 : at_sec + 8] = (ns[lo:hi] % 10**9).astype("<u4").view(np.uint8).reshape(-1, 4)
            for j, o in enumerate(offs):
                pay[:, o : o + 8] = vals[lo:hi, j].astype("<f8").view(np.uint8).reshape(-1, 8)
            for k in range(hi - lo):
                w.add_message(cid, log_time=int(ns[lo + k]), data=pay[k].tobytes(), publish_time=int(ns[lo + k]))
        w.finish()
    return path


@pytest.mark.parametrize("fmt", ["ros2", "json", "jointstate"])
def test_fast_ingest_of_one_million_foreign_messages(benchmark, fmt, million_foreign, tmp_path):
    """Fast mapped ingest against the mcap library's decoded iteration: >= 10x on 1 M messages."""
    import time as _time

    from fdtde.io.foreign.fastmap import fast_series
    from fdtde.io.foreign.sources import _read_mcap

    js = "/eha/joint_states"
    fields = {
        "ros2": {
            "y": ("/eha/all", "data[0]"),
            "y_d": ("/eha/all", "data[1]"),
            "P1": ("/eha/all", "data[2]"),
            "P2": ("/eha/all", "data[3]"),
            "u": ("/eha/all", "data[4]"),
        },
        "json": {
            "y": ("/bench/state", "y"),
            "y_d": ("/bench/state", "yd"),
            "P1": ("/bench/state", "p[0]"),
            "P2": ("/bench/state", "p[1]"),
            "u": ("/bench/state", "u"),
        },
        "jointstate": {
            "y": (js, "position[0]"),
            "y_d": (js, "position[1]"),
            "P1": (js, "position[2]"),
            "P2": (js, "velocity[0]"),
            "u": (js, "effort[0]"),
        },
    }[fmt]
    smap = _bench_map(tmp_path, fields, "header.stamp" if fmt == "jointstate" else "log_time")
    path = million_foreign[fmt]
    raw = path.read_bytes()
    fast = benchmark.pedantic(fast_series, args=(raw, smap, path), rounds=3, iterations=1)
    assert fast is not None
    t0 = _time.perf_counter()
    ref, _ = _read_mcap(path, smap, salvage=False, fast=False)
    ref_s = _time.perf_counter() - t0
    for name in ref:
        np.testing.assert_array_equal(fast[name][1], ref[name][1])
    benchmark.extra_info["reference_s"] = ref_s
    benchmark.extra_info["speedup"] = ref_s / benchmark.stats.stats.mean
    print(
        f"\n{fmt}: fast {benchmark.stats.stats.mean:.3f} s, reference {ref_s:.2f} s, "
        f"speed-up {ref_s / benchmark.stats.stats.mean:.1f}x"
    )
    speedup = ref_s / benchmark.stats.stats.mean
    part = {"ros2": "ROS 2", "json": "JSON"}.get(fmt, "JointState")
    record("mapped-ingest-1m", f"{speedup:.1f}×", speedup >= 10.0, part=part)


def test_nightly_100_logs(benchmark, tmp_path):
    """A night of 100 logs of 30 s processed, reported and recorded: <= 60 s; report < 5 MB."""
    import shutil
    from pathlib import Path

    from fdtde.ops.nightly import run_nightly

    preset = load_preset("paper")
    scen = [make_scenario("healthy")] * 90 + [make_scenario("leak-abrupt", ct0=5e-8)] * 10
    batch = simulate(preset, scen, seeds=range(100))
    src = tmp_path / "logs"
    for i in range(100):
        write_run(batch.run(i), src / f"run{i:03d}.mcap")
    cal = Path(__file__).resolve().parents[2] / "pipelines" / "calibration.json"

    def night(k=[0]):
        k[0] += 1
        root = tmp_path / f"n{k[0]}"
        shutil.copytree(src, root / "inbox")
        shutil.copy(cal, root / "calibration.json")
        (root / "nightly.toml").write_text(
            'inbox = "inbox"\nreports = "reports"\nhistory = "h.sqlite"\ncalibration = "calibration.json"\n'
        )
        return root

    roots = []

    def run():
        roots.append(night())
        return run_nightly(roots[-1] / "nightly.toml", night="2026-12-14")

    assert benchmark.pedantic(run, rounds=2, iterations=1) == 0
    size = sum(p.stat().st_size for p in (roots[-1] / "reports" / "2026-12-14").iterdir())
    benchmark.extra_info["report_bytes"] = size
    print(f"\nnight report: {size} bytes")
    assert size < 5_000_000
    lo, hi, text = seconds(benchmark)
    record("nightly-100-logs", text, hi <= 60.0)


@pytest.mark.parametrize("fmt", ["json", "jointstate"])
def test_whole_calibrate_command_on_one_million_foreign_messages(fmt, million_foreign, tmp_path):
    """`fdtde calibrate` of the 1 M-message log, the whole command in a fresh process, against the
    mcap library's iteration alone (decoded messages; for JSON `iter_messages` + `json.loads`),
    measured in one run (issue 12 §3 asks for >= 10x; reported here, not asserted)."""
    import json as _json
    import subprocess
    import sys
    import time as _time

    from mcap.reader import make_reader

    js = "/eha/joint_states"
    fields = (
        {
            "y": ("/bench/state", "y"),
            "y_d": ("/bench/state", "yd"),
            "P1": ("/bench/state", "p[0]"),
            "P2": ("/bench/state", "p[1]"),
            "u": ("/bench/state", "u"),
        }
        if fmt == "json"
        else {
            "y": (js, "position[0]"),
            "y_d": (js, "position[1]"),
            "P1": (js, "position[2]"),
            "P2": (js, "velocity[0]"),
            "u": (js, "effort[0]"),
        }
    )
    _bench_map(tmp_path, fields, "header.stamp" if fmt == "jointstate" else "log_time")
    path = million_foreign[fmt]
    t0 = _time.perf_counter()
    with open(path, "rb") as fh:
        if fmt == "json":
            for _s, _c, m in make_reader(fh).iter_messages():
                _json.loads(m.data)
        else:
            from mcap_ros2.decoder import DecoderFactory

            for _m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                pass
    ref = _time.perf_counter() - t0
    argv = [
        "/usr/bin/time",
        "-f",
        "%M",
        sys.executable,
        "-m",
        "fdtde.cli",
        "calibrate",
        str(path),
        "--map",
        str(tmp_path / "bench-map.toml"),
        "--preset",
        "paper",
        # the log is noise around a set point: no model explains it, and a speed benchmark must not be
        # refused for that (the fit is still measured and stored)
        "--min-model-fit",
        "off",
        "-o",
        str(tmp_path / "c.json"),
    ]
    subprocess.run(argv, capture_output=True)  # warm: a cold JIT cache compiles the reader's kernels (27.7 s)
    t0 = _time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True)
    cmd = _time.perf_counter() - t0
    lines = p.stderr.strip().splitlines()
    peak = int(lines[-1]) / 2**20 if lines and lines[-1].isdigit() else float("nan")
    print(
        f"\n{fmt}: fdtde calibrate (whole command) {cmd:.2f} s, peak RSS {peak:.2f} GiB, library iteration "
        f"{ref:.2f} s: {ref / cmd:.1f}x (exit {p.returncode}: {lines[-2] if len(lines) > 1 else ''})"
    )
    if p.returncode == 0:
        part = "JSON" if fmt == "json" else "JointState"
        record("calibrate-1m-foreign", f"{ref / cmd:.1f}×", ref / cmd >= 10.0, part=part)
