"""The fast ingest path returns the reference reader's data over a matrix of writer settings."""

from __future__ import annotations

import io
import itertools

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from fdtde._util.shipped import sample_logs, shipped_dir
from fdtde.io.foreign.fastmap import fast_series
from fdtde.io.mcap.reader import read_run
from fdtde.io.foreign.signalmap import load_map
from fdtde.io.foreign.sources import _read_mcap

from test_ingest import _write_json, _write_ros2  # noqa: E402  (the same foreign writers)

MAPS = shipped_dir("maps")
SETTINGS = list(
    itertools.product([True, False], [CompressionType.NONE, CompressionType.LZ4, CompressionType.ZSTD], [True, False])
)


def _rewrite(src: bytes, dest, chunked: bool, compression, indexed: bool):
    reader = make_reader(io.BytesIO(src))
    with open(dest, "wb") as fh:
        w = Writer(
            fh,
            chunk_size=16384,
            compression=compression,
            use_chunking=chunked,
            index_types=IndexType.ALL if indexed else IndexType.NONE,
            use_summary_offsets=indexed,
            use_statistics=indexed,
        )
        w.start(profile="ros2")
        ids: dict = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = w.register_channel(channel.topic, channel.message_encoding, sid)
            w.add_message(ids[channel.topic], message.log_time, message.data, message.publish_time, message.sequence)
        w.finish()


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    d = tmp_path_factory.mktemp("fast")
    run = read_run(sample_logs()["leak-5e-8"])
    short = type(run)(time=run.time[:1200], signals={k: v[:1200] for k, v in run.signals.items()}, metadata={})
    out = {}
    for fmt, writer in (("ros2", _write_ros2), ("json", _write_json)):
        p = d / f"{fmt}.mcap"
        writer(short, p)
        out[fmt] = p.read_bytes()
    return out


@pytest.mark.parametrize("fmt,map_name", [("ros2", "ros2-bench.toml"), ("json", "json-bench.toml")])
@pytest.mark.parametrize("chunked,compression,indexed", SETTINGS)
def test_fast_path_equals_reference(fmt, map_name, chunked, compression, indexed, originals, tmp_path):
    p = tmp_path / "f.mcap"
    _rewrite(originals[fmt], p, chunked, compression, indexed)
    smap = load_map(MAPS / map_name)
    fast = fast_series(p.read_bytes(), smap, p)
    assert fast is not None, "the fast path fell back"
    ref, _ = _read_mcap(p, smap, salvage=False, fast=False)
    for name in ref:
        np.testing.assert_array_equal(fast[name][0], ref[name][0])
        np.testing.assert_array_equal(fast[name][1], ref[name][1])


def test_unknown_layouts_fall_back(originals, tmp_path):
    # a protobuf log is not for the fast path: None, and the reader still works
    from test_ingest import _write_protobuf

    run = read_run(sample_logs()["healthy-1"])
    p = tmp_path / "pb.mcap"
    _write_protobuf(type(run)(time=run.time[:300], signals={k: v[:300] for k, v in run.signals.items()}), p)
    assert fast_series(p.read_bytes(), load_map(MAPS / "protobuf-bench.toml"), p) is None


def test_joint_states_of_a_few_lengths_stay_on_the_fast_path(tmp_path):
    """A driver that renames its frame now and then writes JointStates of two lengths: each length
    gets its own learned layout, checked, and the columns are put back in log order."""
    run = read_run(sample_logs()["leak-5e-8"])
    short = type(run)(time=run.time[:1200], signals={k: v[:1200] for k, v in run.signals.items()}, metadata={})
    p = tmp_path / "two.mcap"
    _write_ros2(short, p, frame_id=lambda k: "rod" if (k // 300) % 2 == 0 else "rod_link_1")
    smap = load_map(MAPS / "ros2-bench.toml")
    fast = fast_series(p.read_bytes(), smap, p)
    assert fast is not None, "the fast path fell back"
    ref, _ = _read_mcap(p, smap, salvage=False, fast=False)
    for name in ref:
        np.testing.assert_array_equal(fast[name][0], ref[name][0])
        np.testing.assert_array_equal(fast[name][1], ref[name][1])
    # a frame_id that changes every message (many lengths): the reference reader takes the channel
    q = tmp_path / "many.mcap"
    _write_ros2(short, q, frame_id=lambda k: "r" * (1 + k % 40))
    assert fast_series(q.read_bytes(), smap, q) is None
