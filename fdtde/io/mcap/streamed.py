"""fdtde's MCAP logs read chunk by chunk from the file: bounded memory for logs of any length.

:func:`mcap_index` walks the file's top level reading only the record headers (and the schema,
channel and metadata records); :func:`streamed_log` then decodes groups of chunks on demand, ahead
of the caller on a thread, with the whole-file reader's kernels
(:func:`fdtde.io.mcap.reader.topic_columns`): a streamed log and a whole read give the same arrays
(tests/test_stream.py). What it does not handle (unchunked messages, another compression, a file
cut short) is left to the whole-file reader, which words what is wrong.
"""

from __future__ import annotations

import queue
import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.chunks import LogChunks
from fdtde._util.location import Remote, read_range
from fdtde.io.mcap.format import (
    MAGIC,
    RECORD_HEAD,
    Cut,
    Fallback,
    Op,
    buffer_reader,
    inflate,
    parse_channel,
    parse_schema,
    read_str,
    read_string_map,
    top_records,
)
from fdtde.io.mcap.logformat import EXTRA_TOPIC, METADATA_NAME, SAMPLE_FIELDS, SAMPLES_TOPIC
from fdtde.io.mcap.reader import gather_serial, topic_columns
from fdtde.io.run import CORE_SIGNALS, Run

#: bytes of a chunk record's header read to learn its times: opcode, length, start and end times
CHUNK_HEAD = RECORD_HEAD + 16
#: groups of chunks decoded ahead of the caller
READ_AHEAD = 2


@dataclass
class _Index:
    chunks: list[tuple[int, int, int, int]]  # offset, record length, first and last log time [ns] per chunk
    metadata: dict[str, str]
    schemas: dict
    channels: dict
    per_chunk: int = 1  # samples in the first chunk (sizes the groups)
    #: per chunk, the channel ids its message indexes name (empty: not known, read it)
    chunk_channels: list[frozenset[int]] = field(default_factory=list)


def mcap_index(path: Path | Remote) -> _Index | None:
    """The top-level records of an MCAP file, or None when the fast reader does not handle it (or they do not parse).

    A local file's top level is walked record by record (its headers only); an object in a store is
    indexed from the file's summary (its chunk, schema, channel and metadata indexes: two or three
    range requests), and walked like a local file only when it has no summary.
    """
    try:
        if isinstance(path, Remote):
            index = summary_index(path)
            if index is not None:
                return index
        return _index_records(path)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError):
        return None  # load_log's reader words what is wrong


def _learn(op: int, body: memoryview, schemas: dict, channels: dict) -> None:
    """Keep a schema or channel record's fields (by id)."""
    if op == Op.SCHEMA:
        sid, name, enc, data = parse_schema(body, 0)
        schemas[sid] = (name, enc, data)
    else:
        cid, sid, topic, enc = parse_channel(body, 0)
        channels[cid] = (sid, topic, enc)


#: the footer record and the closing magic [bytes]
FOOTER_BYTES = RECORD_HEAD + 20 + len(MAGIC)


def summary_index(path: Path | Remote) -> _Index | None:
    """The index of an MCAP file from its summary section, or None when it has none (or lacks chunk indexes).

    Reads the footer, then the summary in one request, then each metadata record it indexes: what
    a reader of an object in a store needs instead of walking the file's top level (one request a
    record). For a file fdtde wrote it equals the walked index (tests/test_remote.py).

    Parameters
    ----------
    path : Path or Remote

    Returns
    -------
    _Index or None
    """
    size = path.stat().st_size
    if size < 2 * len(MAGIC) + FOOTER_BYTES:
        return None
    tail = read_range(path, size - FOOTER_BYTES, size)
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != Op.FOOTER:
        return None
    (summary_start,) = struct.unpack_from("<Q", tail, RECORD_HEAD)
    if not len(MAGIC) <= summary_start < size - FOOTER_BYTES:
        return None
    buf = memoryview(read_range(path, summary_start, size - len(MAGIC)))
    chunks: list[tuple[int, int, int, int, frozenset[int]]] = []
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    metadata: dict[str, str] = {}
    try:
        for rec in top_records(buffer_reader(buf), len(buf), start=0, stop_at=(Op.FOOTER,)):
            body = buf[rec.body : rec.end]
            if rec.op == Op.CHUNK_INDEX:
                t0, t1, offset, length, nmap = struct.unpack_from("<QQQQI", body, 0)
                ids = frozenset(int(c) for (c,) in struct.iter_unpack("<H8x", body[36 : 36 + nmap]))
                chunks.append((int(offset), int(length), int(t0), int(t1), ids))
            elif rec.op in (Op.SCHEMA, Op.CHANNEL):
                _learn(rec.op, body, schemas, channels)
            elif rec.op == Op.METADATA_INDEX:
                offset, length = struct.unpack_from("<QQ", body, 0)
                name, _ = read_str(body, 16)
                if name == METADATA_NAME:
                    md = memoryview(read_range(path, int(offset), int(offset) + int(length)))
                    _, q = read_str(md, RECORD_HEAD)
                    metadata, _ = read_string_map(md, q)
    except Cut:
        return None
    if not chunks:
        return None
    chunks.sort()
    return _Index([c[:4] for c in chunks], metadata, schemas, channels, chunk_channels=[c[4] for c in chunks])


def _index_records(path: Path | Remote) -> _Index | None:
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
                elif rec.op in (Op.SCHEMA, Op.CHANNEL, Op.METADATA):
                    fh.seek(rec.body)
                    body = memoryview(fh.read(rec.length))
                    if rec.op in (Op.SCHEMA, Op.CHANNEL):
                        _learn(rec.op, body, schemas, channels)
                    else:
                        name, q = read_str(body, 0)
                        if name == METADATA_NAME:
                            metadata, _ = read_string_map(body, q)
                elif rec.op == Op.MESSAGE:
                    return None  # unchunked messages: the reference reader
                elif rec.op in (Op.DATA_END, Op.FOOTER):
                    kinds = [frozenset(c) for c in chunk_channels]
                    return _Index(chunks, metadata, schemas, channels, chunk_channels=kinds) if chunks else None
        except Cut:
            return None  # cut off: load_log refuses it (or salvages)
    return None


def streamed_log(path: Path | Remote, index: _Index, samples: int, report: Any, extra: bool = True) -> LogChunks | None:
    """An fdtde MCAP log read chunk by chunk from the file, or None where the streamed reader does not apply.

    Parameters
    ----------
    path : Path
        The log.
    index : _Index
        :func:`mcap_index` of it.
    samples : int
        About this many samples per chunk.
    report : LoadReport
        Carried by the log.
    extra : bool
        Read the non-core signals (``/fdtde/extra``); False skips gathering them (a detector needs
        only the core signals).

    Returns
    -------
    LogChunks or None
        None when the first chunk does not decode on the fast path (the whole-file reader then
        reads it and words what is wrong).
    """
    import json

    meta: dict = {}
    if "json" in index.metadata:
        try:
            meta = json.loads(index.metadata["json"])
        except json.JSONDecodeError:
            raise InputError("the fdtde metadata record holds invalid JSON", path=path) from None

    try:  # what the fast path cannot read is read whole by load_log (its reference reader)
        probe = _decode(path, index.chunks[:1], index.schemas, index.channels, probe=True)
    except (Fallback, InputError):
        return None
    index.per_chunk = max(1, probe.ns.size)  # the probe also learned the channels the first chunk defines
    first = index.chunks[0][2]  # the first chunk's message_start_time
    span = (max(c[3] for c in index.chunks) - first) / 1e9
    log = LogChunks(path=path, metadata=meta, start_ns=first, report=report, streamed=True, span_s=span)
    log._chunks = lambda: read_ahead(lambda: _groups(path, index, samples, meta, first, extra))

    def between(t0: float, t1: float) -> Iterator[Run]:
        lo, hi = first + int(t0 * 1e9) - 1, first + int(t1 * 1e9) + 1
        keep = [i for i, c in enumerate(index.chunks) if i == 0 or (c[3] >= lo and c[2] <= hi)]
        sub = _Index(
            [index.chunks[i] for i in keep],
            index.metadata,
            index.schemas,
            index.channels,
            index.per_chunk,
            [index.chunk_channels[i] for i in keep] if index.chunk_channels else [],
        )
        return _groups(path, sub, samples, meta, first, extra)

    log._between = between
    return log


def read_ahead(make: Callable[[], Iterator[Any]]) -> Iterator[Any]:
    """Iterate ``make()`` on a background thread, :data:`READ_AHEAD` items ahead.

    What the thread does without the GIL (reading, zstd, CRC, compiled ``nogil`` kernels) overlaps
    what the consumer does with the items; its exceptions are raised in the consumer.

    Parameters
    ----------
    make : callable
        Returns the iterator to run ahead (called on the thread).

    Yields
    ------
    object
        ``make()``'s items, in order.
    """
    q: queue.Queue = queue.Queue(READ_AHEAD)
    done = object()
    stop = threading.Event()

    def work() -> None:
        try:
            for item in make():
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as exc:  # re-raised in the consumer
            q.put(exc)

    th = threading.Thread(target=work, name="fdtde-read", daemon=True)
    th.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()


@dataclass
class _Group:
    ns: np.ndarray
    block: np.ndarray
    fields: list[str]
    extra: tuple[np.ndarray, np.ndarray, list[str]] | None
    start: int


def _decode(
    path: Path | Remote,
    group: list[tuple[int, int, int, int]],
    schemas: dict,
    channels: dict,
    probe: bool = False,
    extra: bool = True,
) -> _Group:
    """Read, decompress and gather one group of MCAP chunks (learns schemas and channels it holds).

    ``probe``: raise ``Fallback`` for what only the reference reader handles (another
    compression, another payload layout such as big-endian CDR), so the log is read whole by it.
    ``extra``: gather ``/fdtde/extra`` too (else the core signals only).
    """

    start = group[0][0]
    end = group[-1][0] + group[-1][1]
    raw = memoryview(read_range(path, start, end))
    blobs = []
    for pos, *_ in group:
        try:
            blobs.append(inflate(raw, pos - start, path, at=pos))
        except (struct.error, UnicodeDecodeError) as exc:
            raise InputError(f"chunk at byte {pos} is malformed ({exc})", path=path) from None
        except Fallback as exc:
            if probe:
                raise
            raise InputError(
                f"chunk at byte {pos} uses compression {exc} (the log's first chunk did not)", path=path
            ) from None
    allrec = np.frombuffer(b"".join(blobs) if len(blobs) > 1 else blobs[0], dtype=np.uint8)
    try:
        topics = (SAMPLES_TOPIC, EXTRA_TOPIC) if extra else (SAMPLES_TOPIC,)
        cols = topic_columns(allrec, schemas, channels, path, gather_serial, topics)
    except Fallback as exc:
        if probe:
            raise
        raise InputError(
            f"the chunks from byte {start} hold messages of another {exc} than the log's first", path=path
        ) from None
    if SAMPLES_TOPIC not in cols:
        have = ", ".join(sorted({t for _, t, _ in channels.values()})) or "none"
        raise InputError(f"no {SAMPLES_TOPIC} topic, so not an fdtde log (topics in the file: {have})", path=path)
    ns, block, fields = cols[SAMPLES_TOPIC]
    missing = [f for f in SAMPLE_FIELDS if f not in fields]
    if missing:
        raise InputError(f"{SAMPLES_TOPIC} lacks field(s) {', '.join(missing)}", path=path)
    return _Group(ns=ns, block=block, fields=list(fields), extra=cols.get(EXTRA_TOPIC), start=start)


#: threads that read and decompress groups (the caller's processing runs beside them)
READ_THREADS = 2


def _groups(
    path: Path | Remote, index: _Index, samples: int, meta: dict, first_ns: int, extra: bool = True
) -> Iterator[Run]:
    from concurrent.futures import ThreadPoolExecutor

    schemas, channels = index.schemas, index.channels
    groups = chunk_groups(index, max(1, samples // index.per_chunk), extra)
    last_ns, k0 = None, 0
    with ThreadPoolExecutor(READ_THREADS, thread_name_prefix="fdtde-inflate") as ex:
        pending = [
            ex.submit(_decode, path, g, dict(schemas), dict(channels), False, extra) for g in groups[: READ_AHEAD + 1]
        ]
        nxt = len(pending)

        def results() -> Iterator[_Group]:
            nonlocal nxt
            while pending:
                g = pending.pop(0).result()
                if nxt < len(groups):
                    pending.append(ex.submit(_decode, path, groups[nxt], dict(schemas), dict(channels), False, extra))
                    nxt += 1
                yield g

        try:
            for g in results():
                if not g.ns.size:
                    continue
                _check_times(path, g.ns, last_ns, k0, first_ns)
                yield _chunk_run(path, g, meta, first_ns, k0)
                last_ns = int(g.ns[-1])
                k0 += g.ns.size
        finally:
            for f in pending:
                f.cancel()
    if k0 == 0:
        raise InputError(f"topic {SAMPLES_TOPIC} has no messages", path=path)


def chunk_groups(index: _Index, n: int, extra: bool = True) -> list[list[tuple[int, int, int, int]]]:
    """The chunks decoded together: about ``n`` chunks of samples a group, never splitting a time range.

    fdtde writes a log's ``/fdtde/extra`` messages in chunks of their own beside the samples' (a
    reader that needs the core signals skips them, ``extra=False``); a group ends only where the next
    chunk starts after every chunk of the group has ended, so that a group holds the extras of its
    samples. Chunks whose message indexes name no samples channel are left out with ``extra=False``.

    Parameters
    ----------
    index : _Index
        The file's chunks and the channels each indexes.
    n : int
        Chunks of samples a group.
    extra : bool
        Keep the chunks that hold only other channels.

    Returns
    -------
    list of list
    """
    samples_ids = {cid for cid, (_, topic, _) in index.channels.items() if topic == SAMPLES_TOPIC}
    kinds = index.chunk_channels or [frozenset()] * len(index.chunks)
    groups: list[list[tuple[int, int, int, int]]] = []
    cur: list[tuple[int, int, int, int]] = []
    count, end = 0, -1
    for c, ids in zip(index.chunks, kinds):
        has_samples = not ids or bool(ids & samples_ids)
        if not has_samples and not extra:
            continue
        if cur and count >= n and c[2] > end:
            groups.append(cur)
            cur, count, end = [], 0, -1
        cur.append(c)
        count += has_samples
        end = max(end, c[3])
    if cur:
        groups.append(cur)
    return groups


def _chunk_run(path: Path | Remote, g: _Group, meta: dict, first_ns: int, k0: int) -> Run:
    fields, block, ns = g.fields, g.block, g.ns
    signals = {f: np.ascontiguousarray(block[:, fields.index(f)]) for f in CORE_SIGNALS}
    if g.extra is not None:
        xns, xblock, xfields = g.extra
        if xns.shape == ns.shape and (xns == ns).all():
            for j, f in enumerate(xfields):
                signals[f] = np.ascontiguousarray(xblock[:, j])
    for name in CORE_SIGNALS:
        bad = ~np.isfinite(signals[name])
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(
                f"{int(bad.sum())} non-finite sample(s) (NaN or infinite) in {name} in the samples "
                f"from {k0}, first at sample {k0 + k} (t = {(ns[k] - first_ns) / 1e9:.6f} s)",
                path=path,
            )
    time = np.ascontiguousarray(block[:, fields.index("t")])
    if not np.isfinite(time).all():
        raise InputError("non-finite time field t", path=path)
    return Run(time=time, signals=signals, metadata=meta, start_ns=first_ns)


def _check_times(path: Path | Remote, ns: np.ndarray, last_ns: int | None, k0: int, first_ns: int) -> None:
    d = np.diff(ns if last_ns is None else np.concatenate([[last_ns], ns]))
    if (d <= 0).any():
        j = int(np.argmax(d <= 0))
        k = j + 1 if last_ns is None else j
        what = "repeat" if d[j] == 0 else "go backwards"
        raise InputError(f"timestamps {what} at sample {k0 + k} (t = {(ns[k] - first_ns) / 1e9:.6f} s)", path=path)
