"""MCAP log format: bit-exact round trip, fast path = reference reader, bad files refused."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from fdtde._util.errors import InputError
from fdtde.io.mcap.logformat import SAMPLES_TOPIC
from fdtde.io.mcap.reader import read_run
from fdtde.io.mcap.writer import write_run
from fdtde.io.run import Run


def _synthetic(T=2000, seed=0, **meta):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.005
    sig = {k: rng.standard_normal(T) for k in ("y", "y_d", "p1", "p2", "u")}
    return Run(
        time=t, signals=sig, metadata={"source": "test", "healthy": True, **meta}, start_ns=1_700_000_000_000_000_000
    )


def _same(a: Run, b: Run):
    assert set(a.signals) == set(b.signals)
    for k in a.signals:
        np.testing.assert_array_equal(a.signals[k], b.signals[k])
    np.testing.assert_array_equal(a.time, b.time)
    assert a.metadata == b.metadata
    assert a.start_ns == b.start_ns


def test_round_trip_of_a_simulated_run_is_bit_exact(leak_batch, tmp_path):
    run = leak_batch.run(0)
    write_run(run, tmp_path / "r.mcap")
    back = read_run(tmp_path / "r.mcap")
    run.start_ns = 0
    _same(run, back)
    assert back.metadata["fault"]["ct0"] == 2.5e-8
    assert back.metadata["preset"]["plant"]["g_a"] == 1.5e-7
    assert back.metadata["controller"]["gains"]["varpi"] == 40.0


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_fast_path_equals_reference_reader(compression, tmp_path):
    run = _synthetic(extra_key="x")
    run.signals["delta_hat"] = np.linspace(-1, 1, len(run))
    write_run(run, tmp_path / "s.mcap", compression=compression)
    fast = read_run(tmp_path / "s.mcap", fast=True)
    ref = read_run(tmp_path / "s.mcap", fast=False)
    _same(fast, ref)
    _same(run, fast)


def test_unchunked_file_from_another_writer_falls_back(tmp_path):
    # a writer without chunks: the fast path hands over to the mcap library
    run = _synthetic(T=50)
    buf = io.BytesIO()
    write_run(run, buf)
    src = make_reader(io.BytesIO(buf.getvalue()))
    out = tmp_path / "plain.mcap"
    with out.open("wb") as fh:
        w = Writer(fh, use_chunking=False)
        w.start()
        ids = {}
        for schema, channel, message in src.iter_messages():
            if channel.topic not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = w.register_channel(channel.topic, channel.message_encoding, sid)
            w.add_message(ids[channel.topic], message.log_time, message.data, message.publish_time)
        w.finish()
    back = read_run(out)
    np.testing.assert_array_equal(back["y"], run["y"])


def test_viewers_can_decode_it(tmp_path):
    # Foxglove and PlotJuggler need a registered schema and publish_time = log_time.
    write_run(_synthetic(T=10), tmp_path / "v.mcap")
    with (tmp_path / "v.mcap").open("rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas["fdtde_msgs/msg/EhaSample"].encoding == "ros2msg"
        assert b"float64 y" in schemas["fdtde_msgs/msg/EhaSample"].data
        for _, channel, msg in r.iter_messages():
            assert channel.message_encoding == "cdr"
            assert msg.publish_time == msg.log_time
        assert summary.statistics.message_count == 10


def test_ros2_tooling_decodes_the_messages(tmp_path):
    # The ROS 2 decoder of mcap-ros2-support parses the registered .msg text, as viewers do.
    from mcap_ros2.decoder import DecoderFactory

    run = _synthetic(T=20)
    run.signals["delta_hat"] = np.arange(20.0)
    write_run(run, tmp_path / "d.mcap")
    with (tmp_path / "d.mcap").open("rb") as fh:
        got = {"/eha/samples": [], "/fdtde/extra": []}
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            got[channel.topic].append(msg)
    assert [m.p2 for m in got["/eha/samples"]] == list(run["p2"])
    assert [m.t for m in got["/eha/samples"]] == list(run.time)
    assert [m.delta_hat for m in got["/fdtde/extra"]] == list(range(20))


def test_writer_flushes_every_second_and_at_least_a_thousand_samples(tmp_path):
    from fdtde.io.mcap.writer import MIN_CHUNK_SAMPLES

    write_run(_synthetic(T=5000), tmp_path / "c.mcap")  # 25 s at 5 ms: chunks of 1000 samples (5 s)
    with (tmp_path / "c.mcap").open("rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert MIN_CHUNK_SAMPLES == 1000 and len(chunks) == 5
    assert max(c.message_end_time - c.message_start_time for c in chunks) < 5_000_000_000
    slow = _synthetic(T=5000)
    fast = Run(time=np.arange(5000) * 1e-4, signals=slow.signals, metadata=slow.metadata, start_ns=slow.start_ns)
    write_run(fast, tmp_path / "f.mcap")  # 10 kHz: a chunk a second of signal (10 000 samples): one
    with (tmp_path / "f.mcap").open("rb") as fh:
        assert len(make_reader(fh).get_summary().chunk_indexes) == 1


def test_failed_write_leaves_nothing(tmp_path):
    run = _synthetic(T=10)
    run.metadata["bad"] = float("nan")  # not JSON-serializable with allow_nan=False
    with pytest.raises(ValueError):
        write_run(run, tmp_path / "x.mcap")
    assert list(tmp_path.iterdir()) == []


def _bad(tmp_path, name, data: bytes):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_bad_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_run(tmp_path / "missing.mcap")
    with pytest.raises(InputError, match="empty file"):
        read_run(_bad(tmp_path, "empty.mcap", b""))
    with pytest.raises(InputError, match="not an MCAP file"):
        read_run(_bad(tmp_path, "text.mcap", b"time,y\n0,1\n"))
    good = tmp_path / "good.mcap"
    write_run(_synthetic(T=1000), good)
    raw = good.read_bytes()
    with pytest.raises(InputError, match="truncated"):
        read_run(_bad(tmp_path, "cut.mcap", raw[: len(raw) // 2]))


def test_file_without_the_samples_topic_lists_what_it_has(tmp_path):
    p = tmp_path / "other.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("Foo", "jsonschema", b"{}")
        cid = w.register_channel("/joint_states", "json", sid)
        w.add_message(cid, 1, json.dumps({"a": 1}).encode(), 1)
        w.finish()
    with pytest.raises(InputError, match=r"no /eha/samples topic.*/joint_states"):
        read_run(p)


@pytest.mark.parametrize("case", ["nan", "inf", "backwards", "repeat"])
def test_bad_samples(case, tmp_path):
    run = _synthetic(T=100)
    if case == "nan":
        run.signals["p1"][40] = np.nan
        msg = "non-finite.*p1.*sample 40"
    elif case == "inf":
        run.signals["u"][7] = np.inf
        msg = "non-finite.*u"
    elif case == "backwards":
        run.time[50] = run.time[48]
        msg = "go backwards at sample 50"
    else:
        run.time[50] = run.time[49]
        msg = "repeat at sample 50"
    write_run(run, tmp_path / f"{case}.mcap")
    with pytest.raises(InputError, match=msg):
        read_run(tmp_path / f"{case}.mcap")
    assert SAMPLES_TOPIC == "/eha/samples"


def test_samples_and_extras_in_chunks_of_their_own_and_a_cut_between_them_salvaged(tmp_path):
    from fdtde.io.mcap.index import mcap_index

    run = _synthetic(T=3000)
    run.signals["delta_hat"] = np.arange(3000.0)
    p = tmp_path / "e.mcap"
    write_run(run, p)
    idx = mcap_index(p)
    assert [sorted(c) for c in idx.chunk_channels] == [[1], [2]] * 3  # samples, then their extras
    _same(read_run(p), run)
    pos, length = idx.chunks[2][:2]  # the second samples chunk, without its extras
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(p.read_bytes()[: pos + length + 5])
    got = read_run(cut, salvage=True)
    assert len(got) == 2000 and got.metadata["_salvage"]["extras_missing_from_s"] == pytest.approx(5.0)
    np.testing.assert_array_equal(got["delta_hat"][:1000], np.arange(1000.0))
    assert np.isnan(got["delta_hat"][1000:]).all()
    np.testing.assert_array_equal(got["p2"], run["p2"][:2000])
