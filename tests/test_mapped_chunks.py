"""Logs of other tools are read chunk by chunk: the same samples as the whole read, bit for bit.

An MCAP file through a signal map is read in groups of its chunks, each through the fast path or
the reference decoders, and resampled by an aligner that carries its state from group to group.
Here the groups are made tiny (a few MCAP chunks each) so that every boundary case is crossed —
a signal without a message in a group, a group whose JointStates have too few of one length for
the fast path, the 50 Hz reference between groups — and the chunks joined must equal the log read
as one piece; and the ground truth the foreign logs were written from is recovered.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_ingest import FORMATS, MAPS, _write_ros2

from fdtde._util.errors import InputError
from fdtde._util.shipped import sample_logs
from fdtde.io.foreign import mapped as mapped_chunks
from fdtde.io.reader import open_log
from fdtde.io.reader import load_log
from fdtde.io.mcap.reader import read_run


@pytest.fixture(scope="module")
def original():
    return read_run(sample_logs()["leak-5e-8"])


@pytest.fixture(scope="module")
def logs(tmp_path_factory, original):
    d = tmp_path_factory.mktemp("mapped")
    out = {}
    for fmt in ("ros2", "json", "protobuf"):
        writer, _, ext = FORMATS[fmt]
        out[fmt] = d / f"leak-{fmt}{ext}"
        writer(original, out[fmt])
    # a driver renaming its frame now and then: two JointState lengths, unevenly spread over groups
    out["ros2-two-lengths"] = d / "two.mcap"
    _write_ros2(original, out["ros2-two-lengths"], frame_id=lambda k: "rod" if (k // 1700) % 3 else "rod_link_1")
    return out


def _map(fmt):
    return MAPS / FORMATS[fmt.split("-")[0]][1]


def _counting(monkeypatch):
    calls = {"pieces": 0, "reference": 0}
    pieces, reference = mapped_chunks._pieces, mapped_chunks._reference

    def counted_pieces(*a, **k):
        for p in pieces(*a, **k):
            calls["pieces"] += 1
            yield p

    def counted_reference(*a, **k):
        calls["reference"] += 1
        return reference(*a, **k)

    monkeypatch.setattr(mapped_chunks, "_pieces", counted_pieces)
    monkeypatch.setattr(mapped_chunks, "_reference", counted_reference)
    return calls


@pytest.mark.parametrize("fmt", ["ros2", "json", "protobuf", "ros2-two-lengths"])
def test_groups_of_chunks_equal_the_whole_read(fmt, logs, monkeypatch):
    whole = load_log(logs[fmt], map=_map(fmt))  # one group: the whole file
    monkeypatch.setattr(mapped_chunks, "GROUP_BYTES", 30_000)
    calls = _counting(monkeypatch)
    log = open_log(logs[fmt], map=_map(fmt), samples=997)
    assert log.streamed
    parts = list(log)
    assert calls["pieces"] > 5 and len(parts) > 5
    if fmt == "protobuf":
        assert calls["reference"] == calls["pieces"]  # no fast path for protobuf: every group decoded
    if fmt == "ros2-two-lengths":
        assert 0 < calls["reference"] < calls["pieces"]  # the groups with few of a length fell back
    np.testing.assert_array_equal(np.concatenate([p.time for p in parts]), whole.time)
    for k in whole.signals:
        np.testing.assert_array_equal(np.concatenate([p.signals[k] for p in parts]), whole.signals[k], err_msg=k)
    assert log.report.ingest == whole.report.ingest
    assert log.metadata["sample_period_s"] == whole.metadata["sample_period_s"]


def test_the_ground_truth_is_recovered(logs, original):
    # the JSON log holds the samples at full precision and stamps on the 5 ms grid
    run = open_log(logs["json"], map=_map("json"), samples=1000).read()
    shift = int(round(run.report.ingest["start_s"] / 0.005))
    n = len(run)
    assert n >= len(original) - shift - 2
    for k in ("y", "p1", "p2", "u"):
        np.testing.assert_allclose(
            run[k], original[k][shift : shift + n], rtol=0, atol=1e-9 * max(1.0, np.abs(original[k]).max())
        )


def test_bad_stamps_are_found_across_groups(tmp_path, original, monkeypatch):
    # a repeated sample deep in the log: refused naming it, then dropped with --repair, same as whole
    t = original.time.copy()
    t[2500] = t[2499]
    bad = type(original)(time=t, signals=original.signals, metadata={})
    p = tmp_path / "repeat.mcap"
    FORMATS["json"][0](bad, p)
    monkeypatch.setattr(mapped_chunks, "GROUP_BYTES", 30_000)
    with pytest.raises(InputError, match="timestamps repeat at sample 2500"):
        list(open_log(p, map=_map("json")))
    chunked = open_log(p, map=_map("json"), repair=True, samples=500).read()
    monkeypatch.setattr(mapped_chunks, "GROUP_BYTES", 1 << 30)
    whole = load_log(p, map=_map("json"), repair=True)
    np.testing.assert_array_equal(chunked["y"], whole["y"])
    assert chunked.report.ingest["signals"]["y"]["duplicates"] == 1 == whole.report.ingest["signals"]["y"]["duplicates"]


def test_a_topic_that_never_comes_is_named(logs, tmp_path, monkeypatch):
    text = _map("ros2").read_text().replace("/eha/valve_cmd", "/eha/valve_command")
    m = tmp_path / "wrong.toml"
    m.write_text(text)
    monkeypatch.setattr(mapped_chunks, "GROUP_BYTES", 30_000)
    with pytest.raises(
        InputError, match=r"no message on topic\(s\) /eha/valve_command \(topics in the file: .*/eha/valve_cmd"
    ):
        list(open_log(logs["ros2"], map=m))
