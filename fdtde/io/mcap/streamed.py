"""fdtde's MCAP logs read chunk by chunk from the file: bounded memory for logs of any length.

:func:`fdtde.io.mcap.index.mcap_index` says where the file's chunks are; :func:`streamed_log` then
decodes groups of chunks on demand, ahead of the caller on a thread, with the whole-file reader's kernels
(:func:`fdtde.io.mcap.reader.topic_columns`): a streamed log and a whole read give the same arrays
(tests/test_stream.py). What it does not handle (unchunked messages, another compression, a file
cut short) is left to the whole-file reader, which words what is wrong.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.ahead import ahead
from fdtde._util.errors import InputError
from fdtde.io.chunks import LogChunks
from fdtde._util.location import Remote, read_range
from fdtde.io.mcap.format import Fallback
from fdtde.io.mcap.inflate import inflate_all
from fdtde.io.mcap.logformat import EXTRA_TOPIC, SAMPLE_FIELDS, SAMPLES_TOPIC
from fdtde.io.mcap.index import LogIndex
from fdtde.io.mcap.reader import gather_serial, topic_columns
from fdtde.io.run import CORE_SIGNALS, Run

#: groups of chunks decoded ahead of the caller
READ_AHEAD = 2


def streamed_log(
    path: Path | Remote, index: LogIndex, samples: int, report: Any, extra: bool = True
) -> LogChunks | None:
    """An fdtde MCAP log read chunk by chunk from the file, or None where the streamed reader does not apply.

    Parameters
    ----------
    path : Path
        The log.
    index : LogIndex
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
        sub = LogIndex(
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
    """Iterate ``make()`` on a background thread, :data:`READ_AHEAD` items ahead (:func:`fdtde._util.ahead.ahead`).

    Parameters
    ----------
    make : callable
        Returns the iterator to run ahead (called on the thread).

    Yields
    ------
    object
        ``make()``'s items, in order.
    """
    return ahead(make, READ_AHEAD, name="fdtde-read")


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
    raw, at = _read_chunks(path, group)
    try:
        allrec, _ = inflate_all(raw, at, path, ats=[pos for pos, *_ in group])
    except (struct.error, UnicodeDecodeError) as exc:
        where = getattr(exc, "chunk_at", start)
        raise InputError(f"chunk at byte {where} is malformed ({exc})", path=path) from None
    except Fallback as exc:
        if probe:
            raise
        raise InputError(
            f"chunk at byte {exc.chunk_at} uses compression {exc} (the log's first chunk did not)", path=path
        ) from None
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


def _read_chunks(path: Path | Remote, group: list[tuple[int, int, int, int]]) -> tuple[memoryview, list[int]]:
    """The bytes of a group's chunks and where each starts in them.

    From a local file, the chunks themselves, one read each, into one buffer: a simulated log's
    samples are a third of its bytes (each chunk is followed by its message indexes, ~16 kB, and a
    samples chunk by the ground truth's, ~86 kB, which a detection skips), and reading past the rest
    was 1.0 s of a simulated day's 3.4 s of reading. From an object in a store, the
    span from the group's first chunk to the end of its last, in one range request.
    """
    start = group[0][0]
    if isinstance(path, Remote):
        return memoryview(read_range(path, start, group[-1][0] + group[-1][1])), [pos - start for pos, *_ in group]
    buf = memoryview(bytearray(sum(length for _, length, *_ in group)))
    at: list[int] = []
    k = 0
    with io.FileIO(path, "rb") as fh:
        for pos, length, *_ in group:
            fh.seek(pos)
            if fh.readinto(buf[k : k + length]) != length:
                raise InputError(f"chunk at byte {pos} is cut short", path=path)
            at.append(k)
            k += length
    return buf, at


#: threads that read and decompress groups (the caller's processing runs beside them)
READ_THREADS = 2


def _groups(
    path: Path | Remote, index: LogIndex, samples: int, meta: dict, first_ns: int, extra: bool = True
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


def chunk_groups(index: LogIndex, n: int, extra: bool = True) -> list[list[tuple[int, int, int, int]]]:
    """The chunks decoded together: about ``n`` chunks of samples a group, never splitting a time range.

    fdtde writes a log's ``/fdtde/extra`` messages in chunks of their own beside the samples' (a
    reader that needs the core signals skips them, ``extra=False``); a group ends only where the next
    chunk starts after every chunk of the group has ended, so that a group holds the extras of its
    samples. Chunks whose message indexes name no samples channel are left out with ``extra=False``.

    Parameters
    ----------
    index : LogIndex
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
