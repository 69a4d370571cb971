"""Where an MCAP file's chunks are: the index the streamed readers decode groups of chunks from.

:func:`mcap_index` gives a file's chunks (offset, length, first and last log time, the channels
each holds), its schemas, channels and fdtde metadata record, or None where the fast readers do
not apply (unchunked messages, a file cut short: the whole-file reader words what is wrong).

* A local file with a summary is indexed from its chunk indexes, and trusted only where they
  account for every byte of the data section: chunk after chunk, each followed by exactly the
  message indexes its chunk index names, the gaps between them walked record by record (the header,
  schemas, channels, metadata). Anything else — a chunk or message the summary does not name, a
  gap that does not end where the next chunk starts, a data section that does not end at the
  summary — and the file is walked whole. A simulated day at 200 Hz (17 280 chunks, 69 k
  top-level records) is indexed in ~0.1 s instead of 0.9 s.
* A file without a summary is walked record by record, reading only the headers (and the schema,
  channel and metadata records).
* An object in a store is indexed from its summary (two or three range requests), and walked like
  a local file only when it has none.

Each gives the same index for a file fdtde wrote (tests/test_mcap_index.py, tests/test_remote.py).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdtde._util.location import Remote, read_range
from fdtde.io.mcap.format import (
    MAGIC,
    RECORD_HEAD,
    Cut,
    Op,
    buffer_reader,
    parse_channel,
    parse_schema,
    read_str,
    read_string_map,
    top_records,
)
from fdtde.io.mcap.logformat import METADATA_NAME

#: bytes of a chunk record's header read to learn its times: opcode, length, start and end times
CHUNK_HEAD = RECORD_HEAD + 16
#: the footer record and the closing magic [bytes]
FOOTER_BYTES = RECORD_HEAD + 20 + len(MAGIC)
#: the data-end record (its body: the data section's CRC) [bytes]
DATA_END_BYTES = RECORD_HEAD + 4
#: a summary section larger than this is not read (a simulated day at 200 Hz has 2.4 MB of it)
MAX_SUMMARY_BYTES = 128 << 20


@dataclass
class LogIndex:
    """Where an MCAP file's chunks are, and what a reader needs before decoding them.

    Attributes
    ----------
    chunks : list of tuple
        Per chunk: offset, record length [bytes], first and last log time [ns], in file order.
    metadata : dict of str to str
        fdtde's metadata record (empty when there is none).
    schemas, channels : dict
        By id: ``(name, encoding, data)`` and ``(schema id, topic, message encoding)``.
    per_chunk : int
        Samples in the first chunk (sizes the groups a reader decodes together).
    chunk_channels : list of frozenset of int
        Per chunk, the channel ids its message indexes name (empty: not known, read it).
    """

    chunks: list[tuple[int, int, int, int]]
    metadata: dict[str, str]
    schemas: dict
    channels: dict
    per_chunk: int = 1
    chunk_channels: list[frozenset[int]] = field(default_factory=list)


def mcap_index(path: Path | Remote) -> LogIndex | None:
    """The chunks of an MCAP file, or None when the fast reader does not handle it (or they do not parse).

    Parameters
    ----------
    path : Path or Remote

    Returns
    -------
    LogIndex or None
    """
    bad = (struct.error, UnicodeDecodeError, ValueError, IndexError)
    try:
        if isinstance(path, Remote):
            index = summary_index(path)
            if index is not None:
                return index
    except bad:
        return None  # load_log's reader words what is wrong
    if not isinstance(path, Remote):
        try:
            index = local_summary_index(path)
        except bad:
            index = None  # a summary that does not parse: walk the file, which does not need it
        if index is not None:
            return index
    try:
        return _index_records(path)
    except bad:
        return None


#: the records an index learns from (the others are skipped)
LEARNED = (Op.SCHEMA, Op.CHANNEL, Op.METADATA)


def _learn(op: int, body: memoryview, schemas: dict, channels: dict, metadata: dict[str, str]) -> None:
    """Keep a schema's or channel's fields (by id), or fdtde's metadata record (the last one holds)."""
    if op == Op.SCHEMA:
        sid, name, enc, data = parse_schema(body, 0)
        schemas[sid] = (name, enc, data)
    elif op == Op.CHANNEL:
        cid, sid, topic, enc = parse_channel(body, 0)
        channels[cid] = (sid, topic, enc)
    elif op == Op.METADATA:
        name, q = read_str(body, 0)
        if name == METADATA_NAME:
            metadata.clear()
            metadata.update(read_string_map(body, q)[0])


@dataclass
class _Summary:
    """What a file's summary section says: its chunk indexes and where the summary starts."""

    start: int  # offset of the summary section
    chunks: list[tuple[int, int, int, int, frozenset[int], int]]  # + channels, message-index bytes
    schemas: dict[int, Any]
    channels: dict[int, Any]
    metadata_at: list[tuple[int, int]]  # fdtde's metadata record(s): offset, length

    def index(self, metadata: dict[str, str], schemas: dict, channels: dict) -> LogIndex:
        """The index these chunks make, with what was learned besides."""
        chunks = self.chunks
        return LogIndex([c[:4] for c in chunks], metadata, schemas, channels, chunk_channels=[c[4] for c in chunks])


def _summary(path: Path | Remote) -> _Summary | None:
    """The summary section of ``path`` (footer, then the summary in one read), or None when there is none."""
    size = path.stat().st_size
    if size < 2 * len(MAGIC) + FOOTER_BYTES:
        return None
    tail = read_range(path, size - FOOTER_BYTES, size)
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != Op.FOOTER:
        return None
    (summary_start,) = struct.unpack_from("<Q", tail, RECORD_HEAD)
    if not len(MAGIC) <= summary_start < size - FOOTER_BYTES:
        return None
    if size - summary_start > MAX_SUMMARY_BYTES:
        return None  # a footer pointing into the data, or chunks so many the walk is as cheap
    buf = memoryview(read_range(path, summary_start, size - len(MAGIC)))
    out = _Summary(int(summary_start), [], {}, {}, [])
    try:
        for rec in top_records(buffer_reader(buf), len(buf), start=0, stop_at=(Op.FOOTER,)):
            body = buf[rec.body : rec.end]
            if rec.op == Op.CHUNK_INDEX:
                t0, t1, offset, length, nmap = struct.unpack_from("<QQQQI", body, 0)
                ids = frozenset(int(c) for (c,) in struct.iter_unpack("<H8x", body[36 : 36 + nmap]))
                (mil,) = struct.unpack_from("<Q", body, 36 + nmap)
                out.chunks.append((int(offset), int(length), int(t0), int(t1), ids, int(mil)))
            elif rec.op in (Op.SCHEMA, Op.CHANNEL):
                _learn(rec.op, body, out.schemas, out.channels, {})
            elif rec.op == Op.METADATA_INDEX:
                offset, length = struct.unpack_from("<QQ", body, 0)
                name, _ = read_str(body, 16)
                if name == METADATA_NAME:
                    out.metadata_at.append((int(offset), int(length)))
    except Cut:
        return None
    if not out.chunks:
        return None
    out.chunks.sort()
    return out


def summary_index(path: Path | Remote) -> LogIndex | None:
    """The index of an MCAP file from its summary section, or None when it has none (or lacks chunk indexes).

    Reads the footer, then the summary in one request, then each metadata record it indexes: what
    a reader of an object in a store needs instead of walking the file's top level (one request a
    record). For a file fdtde wrote it equals the walked index (tests/test_remote.py).

    Parameters
    ----------
    path : Path or Remote

    Returns
    -------
    LogIndex or None
    """
    s = _summary(path)
    if s is None:
        return None
    metadata: dict[str, str] = {}
    for offset, length in s.metadata_at:
        md = memoryview(read_range(path, offset, offset + length))
        _, q = read_str(md, RECORD_HEAD)
        metadata, _ = read_string_map(md, q)
    return s.index(metadata, s.schemas, s.channels)


def local_summary_index(path: Path) -> LogIndex | None:
    """The index of a local file from its summary, where the summary accounts for the whole data section.

    The chunk indexes give each chunk and the bytes of message indexes after it; what lies between
    (the header, schemas, channels, metadata, attachments) is walked record by record. None — walk
    the file instead — when there is no summary, when a gap holds a chunk or a message, or when the
    records do not meet end to end up to the data-end record just before the summary.

    Parameters
    ----------
    path : Path

    Returns
    -------
    LogIndex or None
    """
    s = _summary(path)
    if s is None:
        return None
    data_end = s.start - DATA_END_BYTES
    gaps: list[tuple[int, int]] = []
    at = len(MAGIC)
    for offset, length, *_, mil in s.chunks:
        if offset < at:
            return None  # chunks that overlap, or one inside the header
        if offset > at:
            gaps.append((at, offset))
        at = offset + length + mil
    if at > data_end:
        return None
    if at < data_end:
        gaps.append((at, data_end))
    schemas, channels = dict(s.schemas), dict(s.channels)
    metadata: dict[str, str] = {}
    with path.open("rb") as fh:
        fh.seek(data_end)
        if fh.read(RECORD_HEAD)[:1] != bytes([Op.DATA_END]):
            return None
        for a, b in gaps:
            fh.seek(a)
            buf = memoryview(fh.read(b - a))
            if len(buf) != b - a or not _walk_gap(buf, schemas, channels, metadata):
                return None
    return s.index(metadata, schemas, channels)


def _walk_gap(buf: memoryview, schemas: dict, channels: dict, metadata: dict[str, str]) -> bool:
    """Learn the records of a stretch between chunks; False when it holds a chunk or message, or does not end flush."""
    try:
        for rec in top_records(buffer_reader(buf), len(buf), start=0, stop_at=()):
            if rec.op in (Op.CHUNK, Op.MESSAGE, Op.DATA_END, Op.FOOTER):
                return False
            if rec.op in LEARNED:
                _learn(rec.op, buf[rec.body : rec.end], schemas, channels, metadata)
    except Cut as cut:
        return cut.record is None and cut.offset == len(buf)
    return False  # top_records ends by Cut when there is no stop record


def _index_records(path: Path | Remote) -> LogIndex | None:
    """The index of a file walked record by record from its start (headers only)."""
    size = path.stat().st_size
    chunks: list[tuple[int, int, int, int]] = []
    chunk_channels: list[set[int]] = []
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    metadata: dict[str, str] = {}
    with path.open("rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            return None  # load_log says what is wrong with it

        def read(pos: int, n: int) -> bytes:
            fh.seek(pos)
            return fh.read(max(n, CHUNK_HEAD))  # a chunk's header holds its first and last times

        try:
            for rec in top_records(read, size):
                if rec.op == Op.CHUNK:
                    head = read(rec.pos, CHUNK_HEAD)
                    if len(head) < CHUNK_HEAD:
                        return None
                    t0, t1 = struct.unpack_from("<QQ", head, RECORD_HEAD)
                    chunks.append((rec.pos, RECORD_HEAD + rec.length, int(t0), int(t1)))
                    chunk_channels.append(set())
                elif rec.op == Op.MESSAGE_INDEX and chunks:  # follows its chunk: the channel it indexes
                    (cid,) = struct.unpack_from("<H", read(rec.pos, RECORD_HEAD + 2), RECORD_HEAD)
                    chunk_channels[-1].add(int(cid))
                elif rec.op in LEARNED:
                    fh.seek(rec.body)
                    _learn(rec.op, memoryview(fh.read(rec.length)), schemas, channels, metadata)
                elif rec.op == Op.MESSAGE:
                    return None  # unchunked messages: the reference reader
                elif rec.op in (Op.DATA_END, Op.FOOTER):
                    kinds = [frozenset(c) for c in chunk_channels]
                    return LogIndex(chunks, metadata, schemas, channels, chunk_channels=kinds) if chunks else None
        except Cut:
            return None  # cut off: load_log refuses it (or salvages)
    return None
