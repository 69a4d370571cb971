"""A local file's chunks from its summary equal the record-by-record walk, and a summary that does not
account for the data section is not trusted (fdtde/io/mcap/index.py)."""

from __future__ import annotations

import struct

import pytest
from mcap.writer import CompressionType

from fdtde._util.shipped import sample_logs
from fdtde.io.mcap.format import RECORD_HEAD, Op
from fdtde.io.mcap.index import _index_records, _summary, _walk_gap, local_summary_index, mcap_index


def _same(a, b):
    assert a is not None and b is not None
    assert a.chunks == b.chunks
    assert a.metadata == b.metadata
    assert a.chunk_channels == b.chunk_channels


def test_fdtde_logs_index_from_the_summary_as_walked(log_dir):
    for name in ("h1", "leak5"):
        p = log_dir / f"{name}.mcap"
        summary, walked = local_summary_index(p), _index_records(p)
        _same(summary, walked)
        assert len(summary.chunks) > 10 and summary.metadata
        for sid, rec in walked.schemas.items():  # the summary names every schema the walk found
            assert summary.schemas[sid] == rec
        for cid, rec in walked.channels.items():
            assert summary.channels[cid] == rec


def _foreign(dest, *, compression=CompressionType.ZSTD, summary=True):
    """A ROS 2 log rewritten by the mcap library (schemas and channels before the chunks)."""
    from test_fastmap import _rewrite
    from test_ingest import _write_ros2

    from fdtde.io.mcap.reader import read_run

    run = read_run(sample_logs()["leak-5e-8"])
    short = type(run)(time=run.time[:1500], signals={k: v[:1500] for k, v in run.signals.items()}, metadata={})
    src = dest.with_suffix(".src.mcap")
    _write_ros2(short, src)
    _rewrite(src.read_bytes(), dest, True, compression, summary)
    return dest


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.ZSTD])
def test_a_foreign_log_indexes_from_its_summary_as_walked(tmp_path, compression):
    p = _foreign(tmp_path / "f.mcap", compression=compression)
    _same(local_summary_index(p), _index_records(p))
    _same(mcap_index(p), _index_records(p))


def test_without_chunk_indexes_the_file_is_walked(tmp_path):
    p = _foreign(tmp_path / "f.mcap", summary=False)
    assert local_summary_index(p) is None
    walked = _index_records(p)
    _same(mcap_index(p), walked)


def test_a_summary_that_misplaces_a_chunk_is_not_trusted(log_dir, tmp_path):
    src = log_dir / "h1.mcap"
    data = bytearray(src.read_bytes())
    s = _summary(src)
    assert s is not None and len(s.chunks) > 3
    # the third chunk index's chunk_length one byte short: the records no longer meet end to end
    buf = memoryview(data)
    pos, seen = s.start, 0
    while True:
        op, length = data[pos], struct.unpack_from("<Q", buf, pos + 1)[0]
        if op == Op.CHUNK_INDEX:
            seen += 1
            if seen == 3:
                at = pos + RECORD_HEAD + 24
                struct.pack_into("<Q", buf, at, struct.unpack_from("<Q", buf, at)[0] - 1)
                break
        pos += RECORD_HEAD + length
    p = tmp_path / "bad-summary.mcap"
    p.write_bytes(bytes(data))
    assert local_summary_index(p) is None
    _same(mcap_index(p), _index_records(src))  # walked instead: the file's true chunks


def _record(op: int, body: bytes) -> bytes:
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def _string(s: str) -> bytes:
    return struct.pack("<I", len(s)) + s.encode()


def test_a_gap_is_walked_and_must_hold_no_chunk_or_message():
    schema = _record(Op.SCHEMA, struct.pack("<H", 7) + _string("s") + _string("ros2msg") + _string("x"))
    channel = _record(Op.CHANNEL, struct.pack("<HH", 3, 7) + _string("/t") + _string("cdr") + struct.pack("<I", 0))
    message = _record(Op.MESSAGE, struct.pack("<HIQQ", 3, 0, 1, 1) + b"\0")
    schemas: dict = {}
    channels: dict = {}
    assert _walk_gap(memoryview(schema + channel), schemas, channels, {})
    assert schemas[7][0] == "s" and channels[3][1:] == ("/t", "cdr")
    assert not _walk_gap(memoryview(schema + message), {}, {}, {})  # an unchunked message: walk the file
    assert not _walk_gap(memoryview((schema + channel)[:-1]), {}, {}, {})  # does not end flush


def test_a_summary_that_does_not_parse_or_is_too_large_is_walked_instead(log_dir, tmp_path, monkeypatch):
    from fdtde.io.mcap import index as index_module

    src = log_dir / "h1.mcap"
    walked = _index_records(src)
    data = bytearray(src.read_bytes())
    s = _summary(src)
    assert s is not None
    # the first chunk index's map length made huge: its channel ids run past the record
    pos = s.start
    while data[pos] != Op.CHUNK_INDEX:
        pos += RECORD_HEAD + struct.unpack_from("<Q", data, pos + 1)[0]
    struct.pack_into("<I", data, pos + RECORD_HEAD + 32, 1 << 30)
    p = tmp_path / "odd-summary.mcap"
    p.write_bytes(bytes(data))
    _same(mcap_index(p), walked)
    monkeypatch.setattr(index_module, "MAX_SUMMARY_BYTES", 100)
    assert local_summary_index(src) is None
    _same(mcap_index(src), walked)
