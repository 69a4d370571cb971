"""Logs written by other tools, read through signal maps: ROS 2, protobuf, JSON, CSV, MAT, TDMS."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from mcap.writer import Writer

import fdtde
from fdtde._util.shipped import sample_logs, shipped_dir
from fdtde._util.errors import InputError
from fdtde.io.reader import load_log
from fdtde.io.mcap.reader import read_run
from fdtde.io.foreign.signalmap import load_map

MAPS = shipped_dir("maps")
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
TIME = "int32 sec\nuint32 nanosec\n"
SEP = "=" * 80 + "\n"
JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n" + SEP + "MSG: std_msgs/Header\n" + HEADER + SEP + "MSG: builtin_interfaces/Time\n" + TIME
)
ARRAY = (
    "std_msgs/MultiArrayLayout layout\nfloat64[] data\n" + SEP + "MSG: std_msgs/MultiArrayLayout\n"
    "MultiArrayDimension[] dim\nuint32 data_offset\n" + SEP + "MSG: std_msgs/MultiArrayDimension\n"
    "string label\nuint32 size\nuint32 stride\n"
)


def _write_ros2(run, path, jitter_seed=0, frame_id=lambda k: "rod"):
    from mcap_ros2.writer import Writer as Ros2Writer

    rng = np.random.default_rng(jitter_seed)
    with open(path, "wb") as fh:
        w = Ros2Writer(fh, chunk_size=32768)  # a long bag has many chunks; so does this one
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        f64 = w.register_msgdef("std_msgs/msg/Float64", "float64 data\n")
        arr = w.register_msgdef("std_msgs/msg/Float64MultiArray", ARRAY)
        t0 = 1_700_000_000
        for k, t in enumerate(run.time):
            ns = int(t0 * 1e9 + t * 1e9)
            stamp = ns + int(rng.integers(-200_000, 200_000))  # ±0.2 ms jitter in the stamp
            w.write_message(
                "/eha/joint_states",
                js,
                {
                    "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": frame_id(k)},
                    "name": ["rod"],
                    "position": [run["y"][k]],
                    "velocity": [],
                    "effort": [],
                },
                log_time=ns + 300_000,
                publish_time=ns + 300_000,
            )  # the bag records 0.3 ms later
            w.write_message(
                "/eha/pressures",
                arr,
                {"layout": {"dim": [], "data_offset": 0}, "data": [run["p1"][k] / 1e5, run["p2"][k] / 1e5]},
                log_time=ns,
                publish_time=ns,
            )
            w.write_message("/eha/valve_cmd", f64, {"data": run["u"][k]}, log_time=ns, publish_time=ns)
            if k % 4 == 0:  # the reference at 50 Hz
                w.write_message("/eha/reference", f64, {"data": run["y_d"][k] * 1e3}, log_time=ns, publish_time=ns)
        w.finish()


def _write_csv(run, path):
    cols = np.column_stack(
        [run.time * 1e3, run["y"] * 1e3, run["y_d"] * 1e3, run["p1"] / 1e5, run["p2"] / 1e5, run["u"]]
    )
    np.savetxt(path, cols, delimiter=",", header="t_ms,pos_mm,ref_mm,p1_bar,p2_bar,u_V", comments="", fmt="%.12g")


def _write_protobuf(run, path):
    from google.protobuf.wrappers_pb2 import DoubleValue
    from mcap_protobuf.writer import Writer as PbWriter

    with open(path, "wb") as fh:
        w = PbWriter(fh, chunk_size=32768)  # many chunks, as a long recording has
        for k, t in enumerate(run.time):
            ns = int(1e9 + t * 1e9)
            for topic, v in (
                ("/bench/position_m", run["y"][k]),
                ("/bench/reference_m", run["y_d"][k]),
                ("/bench/p1_pa", run["p1"][k]),
                ("/bench/p2_pa", run["p2"][k]),
                ("/bench/u_v", run["u"][k]),
            ):
                w.write_message(topic, DoubleValue(value=v), log_time=ns, publish_time=ns)
        w.finish()


def _write_json(run, path):
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=32768)
        w.start()
        sid = w.register_schema("bench.State", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/bench/state", "json", sid)
        for k, t in enumerate(run.time):
            ns = int(t * 1e9)
            msg = {
                "actuator": {"position_mm": run["y"][k] * 1e3, "reference_mm": run["y_d"][k] * 1e3},
                "pressure_bar": [run["p1"][k] / 1e5, run["p2"][k] / 1e5],
                "valve": {"command_v": run["u"][k]},
            }
            w.add_message(cid, log_time=ns, data=json.dumps(msg).encode(), publish_time=ns)
        w.finish()


def _write_mat(run, path):
    from scipy.io import savemat

    savemat(path, {"eha": {"t": run.time, "y": run["y"], "yd": run["y_d"], "PL": run["p1"] - run["p2"], "u": run["u"]}})


def _write_mat73(run, path):
    import h5py

    with h5py.File(path, "w", userblock_size=512) as f:  # MATLAB's v7.3: HDF5 behind a 512-byte header
        g = f.create_group("eha")
        for k, v in {
            "t": run.time,
            "y": run["y"],
            "yd": run["y_d"],
            "PL": run["p1"] - run["p2"],
            "u": run["u"],
        }.items():
            g.create_dataset(k, data=v[None, :])
    with open(path, "r+b") as fh:
        fh.write(
            b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM"
        )


def _write_tdms(run, path):
    from nptdms import ChannelObject, TdmsWriter

    with TdmsWriter(str(path)) as w:
        w.write_segment(
            [
                ChannelObject("EHA", "Time", run.time),
                ChannelObject("EHA", "Position", run["y"] * 1e3),
                ChannelObject("EHA", "Reference", run["y_d"] * 1e3),
                ChannelObject("EHA", "P_A", run["p1"] / 1e5),
                ChannelObject("EHA", "P_B", run["p2"] / 1e5),
                ChannelObject("EHA", "Valve", run["u"]),
            ]
        )


FORMATS = {
    "ros2": (_write_ros2, "ros2-bench.toml", ".mcap"),
    "protobuf": (_write_protobuf, "protobuf-bench.toml", ".mcap"),
    "json": (_write_json, "json-bench.toml", ".mcap"),
    "csv": (_write_csv, "csv-bench.toml", ".csv"),
    "mat": (_write_mat, "mat-bench.toml", ".mat"),
    "mat73": (_write_mat73, "mat-bench.toml", ".mat"),
    "tdms": (_write_tdms, "tdms-bench.toml", ".tdms"),
}


@pytest.fixture(scope="module")
def samples():
    return {k: read_run(v) for k, v in sample_logs().items()}


@pytest.fixture(scope="module")
def foreign(tmp_path_factory, samples):
    d = tmp_path_factory.mktemp("foreign")
    files = {}
    for fmt, (writer, _, ext) in FORMATS.items():
        for name, run in samples.items():
            p = d / f"{name}-{fmt}{ext}"
            writer(run, p)
            files[fmt, name] = p
    return files


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_read_through_a_map_matches_the_original(fmt, foreign, samples):
    run = load_log(foreign[fmt, "healthy-1"], map=MAPS / FORMATS[fmt][1])
    report = run.report
    ref = samples["healthy-1"]
    n = min(len(run), len(ref))
    assert n > 0.95 * len(ref)
    shift = int(round(report.ingest["start_s"] / 0.005)) if fmt != "ros2" else 0
    k = slice(10, n - 10)
    # position within the quantum, pressures within 1 Pa (bar round trip) unless P_L-only (mat)
    ok = np.abs(run["y"][k] - ref["y"][shift:][k]) < (5e-6 if fmt == "ros2" else 1e-9)
    assert ok.mean() > 0.98, fmt
    np.testing.assert_allclose(run["u"][k], ref["u"][shift:][k], atol=0.05 if fmt == "ros2" else 1e-9)
    assert abs(run.sample_period - 0.005) < 1e-9


@pytest.mark.parametrize("fmt", ["ros2", "csv", "mat", "protobuf"])
def test_calibrate_and_detect_a_leak_through_maps(fmt, foreign, tmp_path):
    m = str(MAPS / FORMATS[fmt][1])
    cal = fdtde.calibrate([foreign[fmt, "healthy-1"], foreign[fmt, "healthy-2"]], read={"map": m})
    healthy = fdtde.evaluate(foreign[fmt, "healthy-2"], cal, read={"map": m})
    leak = fdtde.evaluate(foreign[fmt, "leak-5e-8"], cal, read={"map": m})
    assert healthy.alarm is False
    assert leak.alarm is True and leak.first_alarm_s > 5.5  # the leak starts at 6 s of the log


def test_map_errors_name_what_exists(tmp_path, foreign):
    bad = tmp_path / "m.toml"
    bad.write_text(open(MAPS / "ros2-bench.toml").read().replace("/eha/valve_cmd", "/eha/valve"))
    with pytest.raises(InputError, match=r"/eha/valve.*topics in the file: .*/eha/valve_cmd"):
        load_log(foreign["ros2", "healthy-1"], map=bad)
    bad.write_text(open(MAPS / "ros2-bench.toml").read().replace("position[0]", "positions[0]"))
    with pytest.raises(InputError, match=r"no field 'positions'.*position"):
        load_log(foreign["ros2", "healthy-1"], map=bad)
    bad.write_text(open(MAPS / "csv-bench.toml").read().replace("pos_mm", "position"))
    with pytest.raises(InputError, match=r"no column 'position'.*pos_mm"):
        load_log(foreign["csv", "healthy-1"], map=bad)
    bad.write_text("[signals.y]\ncolumn = 'a'\nunits = 'mm'\n")
    with pytest.raises(InputError, match="unknown key.*units"):
        load_map(bad)
    bad.write_text("[signals.y]\ncolumn = 'a'\n")
    with pytest.raises(InputError, match="lacks signal"):
        load_map(bad)


def test_extension_and_content_must_agree(tmp_path, foreign):
    p = tmp_path / "really-csv.mcap"
    p.write_bytes(foreign["csv", "healthy-1"].read_bytes())
    with pytest.raises(InputError, match="extension says mcap but the content is csv"):
        load_log(p, map=MAPS / "csv-bench.toml")


def test_unit_mistakes_are_caught_with_the_scale_that_fits(tmp_path, foreign):
    bad = tmp_path / "m.toml"
    bad.write_text(
        open(MAPS / "csv-bench.toml")
        .read()
        .replace('[signals.y]\ncolumn = "pos_mm"\nscale = 0.001', '[signals.y]\ncolumn = "pos_mm"')
    )
    with pytest.raises(InputError, match=r"signal y.*scale = 0.001 \(millimetres"):
        load_log(foreign["csv", "healthy-1"], map=bad)
    bad.write_text(
        open(MAPS / "csv-bench.toml")
        .read()
        .replace('[signals.P1]\ncolumn = "p1_bar"\nscale = 1e5', '[signals.P1]\ncolumn = "p1_bar"')
    )
    with pytest.raises(InputError, match=r"signal p1.*scale = 100000 \(bar"):
        load_log(foreign["csv", "healthy-1"], map=bad)


def test_gaps_duplicates_and_nan_policy(tmp_path, samples):
    run = samples["healthy-1"]
    t = run.time.copy()
    cols = {
        "t_ms": t * 1e3,
        "pos_mm": run["y"] * 1e3,
        "ref_mm": run["y_d"] * 1e3,
        "p1_bar": run["p1"] / 1e5,
        "p2_bar": run["p2"] / 1e5,
        "u_V": run["u"].copy(),
    }
    drop = np.ones(t.size, bool)
    drop[1000:1004] = False  # a 25 ms gap
    cols["u_V"][2000] = np.nan
    p = tmp_path / "damaged.csv"
    keep = np.flatnonzero(drop)
    keep = np.insert(keep, 3000, keep[2999])  # a repeated sample
    with p.open("w") as fh:
        fh.write(",".join(cols) + "\n")
        for i in keep:
            fh.write(",".join(f"{cols[c][i]:.12g}" for c in cols) + "\n")
    m = MAPS / "csv-bench.toml"
    with pytest.raises(InputError, match="signal y: timestamps repeat at sample 3000.*--repair"):
        load_log(p, map=m)
    run2 = load_log(p, map=m, repair=True)
    rep = run2.report
    sig = rep.ingest["signals"]
    assert sig["u"]["non_finite"] == 1 and sig["y"]["duplicates"] == 1 and sig["y"]["gaps_bridged"] == 1
    assert len(run2) == len(run)


def test_cli_with_map_and_salvage(tmp_path, foreign):
    m = MAPS / "ros2-bench.toml"
    out = tmp_path / "cal.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "calibrate",
            foreign["ros2", "healthy-1"],
            foreign["ros2", "healthy-2"],
            "--map",
            m,
            "-o",
            out,
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    raw = foreign["ros2", "leak-5e-8"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: int(len(raw) * 0.7)])
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "detect", cut, "--calibration", out, "--map", m],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 3 and "--salvage" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "detect", cut, "--calibration", out, "--map", m, "--salvage", "--json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 6, proc.stderr
    assert json.loads(proc.stdout)["alarm"] is True
    assert "salvaged" in proc.stderr


def test_a_long_stroke_with_a_right_scale_is_never_told_to_rescale(tmp_path, samples):
    """A cylinder travelling ±60 mm, logged in mm and mapped with scale = 0.001 (right), read with a
    preset of ±25 mm stroke: refused for the preset, never with a wrong unit scale; a preset of the
    actuator's own stroke reads it."""
    import pandas as pd

    from fdtde.model.presets import load_preset

    run = samples["healthy-1"]
    t, travel = run.time, 0.06 * np.sin(2 * np.pi * 0.5 * run.time)  # 60 mm: beyond the paper preset
    cols = {
        "t_ms": t * 1e3,
        "pos_mm": travel * 1e3,
        "ref_mm": travel * 1e3,
        "p1_bar": run["p1"] / 1e5,
        "p2_bar": run["p2"] / 1e5,
        "u_V": run["u"],
    }
    log = tmp_path / "long-stroke.csv"
    pd.DataFrame(cols).to_csv(log, index=False)
    with pytest.raises(InputError) as err:
        load_log(log, map=MAPS / "csv-bench.toml")
    msg = str(err.value)
    assert "would fit" not in msg and "scale = " not in msg, msg
    assert "preset 'paper'" in msg and "--preset" in msg and "the map already scales y" in msg
    plant = {**load_preset("paper").plant.__dict__, "stroke": 0.07}  # the actuator's own stroke
    long = tmp_path / "long.toml"
    long.write_text("[plant]\n" + "".join(f"{k} = {v!r}\n" for k, v in plant.items()))
    got = load_log(log, map=MAPS / "csv-bench.toml", preset=str(long))
    assert np.max(np.abs(got["y"])) == pytest.approx(0.06, rel=1e-3)
