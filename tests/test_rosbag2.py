"""ROS 2 bags as ROS 2 writes them: a directory, metadata.yaml, split MCAP or SQLite storage files.

The bags are written with ``rosbags`` (the rosbag2 format exactly, in both storage plugins)
from the shipped sample logs: position in a JointState (with a header stamp), pressures in bar
in a Float64MultiArray, the reference in mm at 50 Hz, the command in V; read through the
example map ``datasets/maps/ros2-bench.toml``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fdtde._util.errors import InputError
from fdtde._util.shipped import sample_logs
from fdtde.io.reader import load_log
from fdtde.io.mcap.reader import read_run

MAP = Path(__file__).resolve().parents[1] / "datasets" / "maps" / "ros2-bench.toml"
T0 = 1_700_000_000 * 10**9


def _write_one(run, path: Path, storage: str, rows: range) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        c = {
            topic: w.add_connection(topic, typ, typestore=ts)
            for topic, typ in (
                ("/eha/joint_states", "sensor_msgs/msg/JointState"),
                ("/eha/pressures", "std_msgs/msg/Float64MultiArray"),
                ("/eha/valve_cmd", "std_msgs/msg/Float64"),
                ("/eha/reference", "std_msgs/msg/Float64"),
            )
        }
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k in rows:
            ns = T0 + int(round(run.time[k] * 1e9))
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            js = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="rod"),
                name=["rod"],
                position=np.array([run["y"][k]]),
                velocity=np.array([], float),
                effort=np.array([], float),
            )
            w.write(c["/eha/joint_states"], ns + 300_000, ts.serialize_cdr(js, js.__msgtype__))
            arr = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.array([run["p1"][k], run["p2"][k]]) / 1e5)
            w.write(c["/eha/pressures"], ns, ts.serialize_cdr(arr, arr.__msgtype__))
            u = T["std_msgs/msg/Float64"](data=float(run["u"][k]))
            w.write(c["/eha/valve_cmd"], ns, ts.serialize_cdr(u, u.__msgtype__))
            if k % 4 == 0:
                r = T["std_msgs/msg/Float64"](data=float(run["y_d"][k] * 1e3))
                w.write(c["/eha/reference"], ns, ts.serialize_cdr(r, r.__msgtype__))


def write_bag(run, path: Path, storage: str, splits: int = 1) -> Path:
    """A bag of ``run`` in ``splits`` storage files (``<name>_0``, ``<name>_1``…), as ``ros2 bag record`` splits."""
    from ruamel.yaml import YAML

    n = len(run)
    bounds = np.linspace(0, n, splits + 1).astype(int)
    parts = []
    for i in range(splits):
        part = path.with_name(f"{path.name}.part{i}")
        _write_one(run, part, storage, range(bounds[i], bounds[i + 1]))
        parts.append(part)
    yaml = YAML(typ="safe")
    metas = [yaml.load((p / "metadata.yaml").read_text())["rosbag2_bagfile_information"] for p in parts]
    path.mkdir()
    ext = ".mcap" if storage == "mcap" else ".db3"
    names = [f"{path.name}_{i}{ext}" for i in range(splits)]
    for p, m, name in zip(parts, metas, names):
        shutil.move(str(p / m["relative_file_paths"][0]), path / name)
        shutil.rmtree(p)
    info = metas[0]
    info["relative_file_paths"] = names
    info["files"] = [dict(m["files"][0], path=name) for m, name in zip(metas, names)]
    info["message_count"] = sum(m["message_count"] for m in metas)
    end = max(m["starting_time"]["nanoseconds_since_epoch"] + m["duration"]["nanoseconds"] for m in metas)
    info["duration"] = {"nanoseconds": end - info["starting_time"]["nanoseconds_since_epoch"]}
    for t in info["topics_with_message_count"]:
        t["message_count"] = sum(
            next(
                x["message_count"]
                for x in m["topics_with_message_count"]
                if x["topic_metadata"]["name"] == t["topic_metadata"]["name"]
            )
            for m in metas
        )
    out = YAML()
    out.default_flow_style = False
    with (path / "metadata.yaml").open("w") as fh:
        out.dump({"rosbag2_bagfile_information": info}, fh)
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    runs = {k: read_run(v) for k, v in sample_logs().items()}
    out = {}
    for storage in ("mcap", "sqlite3"):
        for name in ("healthy-1", "healthy-2", "leak-5e-8"):
            out[storage, name, 2] = write_bag(runs[name], d / f"{name}-{storage}", storage, splits=2)
        out[storage, "healthy-1", 1] = write_bag(runs["healthy-1"], d / f"healthy-1-{storage}-one", storage)
    return out, runs


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_split_bag_reads_as_the_recording(storage, bags):
    files, runs = bags
    split = load_log(files[storage, "healthy-1", 2], map=MAP)
    whole = load_log(files[storage, "healthy-1", 1], map=MAP)
    assert split.report.ingest == whole.report.ingest
    for k in ("y", "y_d", "p1", "p2", "u"):
        np.testing.assert_array_equal(split[k], whole[k])
    ref = runs["healthy-1"]
    n = min(len(split), len(ref))
    assert n > 0.99 * len(ref)
    # epoch stamps as float seconds resolve 0.24 µs: interpolation moves y by ~1e-9 m (the quantum is
    # 5e-6 m) and the noisy pressures by a few Pa (their noise is 5 kPa)
    np.testing.assert_allclose(split["y"][10 : n - 10], ref["y"][10 : n - 10], rtol=0, atol=1e-8)
    np.testing.assert_allclose(split["p1"][10 : n - 10], ref["p1"][10 : n - 10], rtol=0, atol=10.0)  # noise 5 kPa
    np.testing.assert_allclose(split["u"][10 : n - 10], ref["u"][10 : n - 10], rtol=0, atol=1e-12)


def test_mcap_and_sqlite_storage_give_the_same_run(bags):
    files, _ = bags
    a, b = load_log(files["mcap", "healthy-1", 2], map=MAP), load_log(files["sqlite3", "healthy-1", 2], map=MAP)
    for k in ("y", "y_d", "p1", "p2", "u"):
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_calibrate_and_detect_on_bag_directories(storage, bags, tmp_path):
    files, _ = bags
    cal = tmp_path / "cal.json"
    cli = [sys.executable, "-m", "fdtde.cli"]
    proc = subprocess.run(
        cli
        + [
            "calibrate",
            files[storage, "healthy-1", 2],
            files[storage, "healthy-2", 2],
            "--map",
            MAP,
            "--detector",
            "leakage",
            "-o",
            cal,
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    for name, alarm in (("healthy-1", "no alarm"), ("leak-5e-8", "ALARM")):
        proc = subprocess.run(
            cli + ["detect", files[storage, name, 2], "--map", MAP, "--calibration", cal],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0 and alarm in proc.stdout, proc.stdout + proc.stderr


def test_a_directory_that_is_not_a_bag_says_what_is_missing(tmp_path, bags):
    d = tmp_path / "notabag"
    d.mkdir()
    (d / "notes.txt").write_text("x")
    proc = subprocess.run(
        [sys.executable, "-m", "fdtde.cli", "residual", d, "--map", MAP, "-o", tmp_path / "r.csv"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 3 and proc.stderr.count("\n") == 1
    assert "no metadata.yaml" in proc.stderr and "notes.txt" in proc.stderr and "Traceback" not in proc.stderr


def test_a_bag_missing_a_storage_file_names_it(tmp_path, bags):
    files, _ = bags
    d = tmp_path / "cut"
    shutil.copytree(files["mcap", "healthy-1", 2], d)
    (d / "healthy-1-mcap_1.mcap").unlink()
    with pytest.raises(InputError, match="lacks: healthy-1-mcap_1.mcap"):
        load_log(d, map=MAP)


def test_a_bag_without_a_map_is_refused_with_the_way_out(bags):
    files, _ = bags
    with pytest.raises(InputError, match="pass --map"):
        load_log(files["sqlite3", "healthy-1", 1])


def test_an_mcap_bag_is_streamed_split_after_split(bags, monkeypatch):
    # the MCAP splits are read group by group of chunks, the resampler carried across files: the
    # same samples as the SQLite bag, which rosbags reads whole
    from fdtde.io.foreign import mapped as mapped_chunks
    from fdtde.io.reader import open_log

    files, _ = bags
    monkeypatch.setattr(mapped_chunks, "GROUP_BYTES", 20_000)
    log = open_log(files["mcap", "leak-5e-8", 2], map=MAP, samples=777)
    assert log.streamed and log.metadata["source"].startswith("rosbag2 (mcap, 2 files)")
    parts = list(log)
    assert len(parts) > 3
    whole = load_log(files["sqlite3", "leak-5e-8", 2], map=MAP)
    assert not open_log(files["sqlite3", "leak-5e-8", 2], map=MAP).streamed
    for k in ("y", "y_d", "p1", "p2", "u"):
        np.testing.assert_array_equal(np.concatenate([p[k] for p in parts]), whole[k])
