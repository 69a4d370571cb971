"""A log read chunk by chunk: what every command processes, so that a day-long log fits in memory.

:func:`open_log` returns a :class:`LogChunks`: the log's metadata at once, then its samples as
consecutive :class:`~fdtde.io.run.Run` chunks. An fdtde MCAP log is streamed: its top-level
records are indexed first (so a cut-off file is refused before any work), then groups of its
MCAP chunks are read, decompressed and gathered on a background thread while the caller
processes the previous group; memory holds a few groups, whatever the log's length. A log of
another tool through a signal map is read by :mod:`fdtde.io.mapped_chunks` (an MCAP file or a
bag of MCAP splits group by group of its chunks, resampled as it comes). Other logs (a salvaged
file; an MCAP layout the fast reader does not know; CSV, MAT, TDMS, SQLite bags) are read whole
and then cut into chunks, so the processing after reading is the same for every log.
"""

from __future__ import annotations

import queue
import struct
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.logformat import EXTRA_TOPIC, SAMPLE_FIELDS, SAMPLES_TOPIC
from fdtde.io.run import CORE_SIGNALS, Run

#: samples per chunk (a group of MCAP chunks is read until it holds at least this many records)
CHUNK_SAMPLES = 1 << 18
#: groups read ahead of the one being processed
READ_AHEAD = 2


@dataclass
class LogChunks:
    """A log as consecutive chunks of samples.

    Attributes
    ----------
    path : Path
        The log.
    metadata : dict
        The log's metadata (as :attr:`Run.metadata`).
    start_ns : int
        Absolute time of the first sample [ns].
    report : LoadReport, optional
        How the log was read.
    streamed : bool
        True when the log is read chunk by chunk from the file (bounded memory); False when it
        was read whole and is cut into chunks in memory.
    """

    path: Path
    metadata: dict[str, Any]
    start_ns: int
    report: Any = None
    streamed: bool = False
    _chunks: Callable[[], Iterator[Run]] | None = field(default=None, repr=False)

    def __iter__(self) -> Iterator[Run]:
        return self._chunks()

    @classmethod
    def of_run(cls, run: Run, path: str | Path = "", samples: int = CHUNK_SAMPLES) -> "LogChunks":
        """A run already in memory, cut into chunks of ``samples``.

        Parameters
        ----------
        run : Run
            The log.
        path : str or Path
            Its file.
        samples : int
            Chunk length.

        Returns
        -------
        LogChunks
        """
        return cls(
            path=Path(path),
            metadata=run.metadata,
            start_ns=run.start_ns,
            report=run.report,
            streamed=False,
            _chunks=lambda: iter(chunks_of(run, samples)),
            _run=run,
        )

    _between: Callable[[float, float], Iterator[Run]] | None = field(default=None, repr=False)
    _run: Run | None = field(default=None, repr=False)

    def read(self) -> Run:
        """The whole log as one :class:`Run` (for the commands that need it whole: identify, replay)."""
        if self._run is not None:  # a run in memory is itself, not a copy
            return self._run
        return self._join(list(self))

    def window(self, t0: float, t1: float) -> Run:
        """The samples with ``t0 <= time <= t1`` as one :class:`Run`.

        A streamed log reads only the MCAP chunks that hold them (and its first, which may hold
        the channel definitions).

        Parameters
        ----------
        t0, t1 : float
            Log time [s].

        Returns
        -------
        Run
        """
        parts = []
        for chunk in self._between(t0, t1) if self._between is not None else iter(self):
            keep = (chunk.time >= t0) & (chunk.time <= t1)
            if keep.any():
                parts.append(
                    Run(
                        time=chunk.time[keep],
                        signals={k: v[keep] for k, v in chunk.signals.items()},
                        metadata=chunk.metadata,
                        start_ns=chunk.start_ns,
                    )
                )
            if chunk.time.size and chunk.time[-1] > t1:
                break
        if not parts:
            raise InputError(f"no samples between t = {t0:g} s and {t1:g} s", path=self.path)
        return self._join(parts)

    def stretches(self, samples: int) -> Iterator[Run]:
        """The log as consecutive runs of exactly ``samples`` samples (the last one shorter).

        The cut does not depend on how the log is read in chunks.

        Parameters
        ----------
        samples : int
            Samples per stretch.

        Yields
        ------
        Run
        """
        parts: list[Run] = []
        held = 0
        for chunk in self:
            while len(chunk):
                take = min(samples - held, len(chunk))
                parts.append(
                    Run(
                        time=chunk.time[:take],
                        signals={k: v[:take] for k, v in chunk.signals.items()},
                        metadata=chunk.metadata,
                        start_ns=chunk.start_ns,
                    )
                )
                chunk = Run(
                    time=chunk.time[take:],
                    signals={k: v[take:] for k, v in chunk.signals.items()},
                    metadata=chunk.metadata,
                    start_ns=chunk.start_ns,
                )
                held += take
                if held == samples:
                    yield self._join(parts)
                    parts, held = [], 0
        if parts:
            yield self._join(parts)

    def _join(self, parts: list[Run]) -> Run:
        keys = parts[0].signals.keys()
        return Run(
            time=np.concatenate([p.time for p in parts]),
            signals={k: np.concatenate([p.signals[k] for p in parts]) for k in keys},
            metadata=self.metadata,
            start_ns=self.start_ns,
            report=self.report,
        )


def chunks_of(run: Run, samples: int = CHUNK_SAMPLES) -> Iterable[Run]:
    """A run cut into consecutive runs of at most ``samples`` samples (views, no copies).

    Parameters
    ----------
    run : Run
        A record.
    samples : int
        Chunk length.

    Yields
    ------
    Run
        Chunks with the run's metadata and report; ``time`` stays the record's time.
    """
    n = len(run)
    for a in range(0, max(n, 1), samples):
        b = min(n, a + samples)
        yield Run(
            time=run.time[a:b],
            signals={k: v[a:b] for k, v in run.signals.items()},
            metadata=run.metadata,
            start_ns=run.start_ns,
            report=run.report,
        )


@dataclass
class _Index:
    chunks: list[tuple[int, int, int, int]]  # offset, record length, first and last log time [ns] per chunk
    metadata: dict[str, str]
    schemas: dict
    channels: dict
    per_chunk: int = 1  # samples in the first chunk (sizes the groups)


def mcap_index(path: Path) -> _Index | None:
    """The top-level records of an MCAP file, or None when the fast reader does not handle it (or they do not parse)."""
    try:
        return _index_records(path)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError):
        return None  # load_log's reader words what is wrong


def _index_records(path: Path) -> _Index | None:
    from fdtde.io.mcap_reader import (
        MAGIC,
        OP_CHANNEL,
        OP_CHUNK,
        OP_DATA_END,
        OP_FOOTER,
        OP_MESSAGE,
        OP_METADATA,
        OP_SCHEMA,
        _parse_channel,
        _parse_schema,
        _str,
        _string_map,
    )
    from fdtde.io.logformat import METADATA_NAME

    size = path.stat().st_size
    chunks: list[tuple[int, int, int, int]] = []
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    metadata: dict[str, str] = {}
    with path.open("rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            return None  # load_log says what is wrong with it
        pos = len(MAGIC)
        while pos + 9 <= size:
            fh.seek(pos)
            head = fh.read(25)
            op = head[0]
            (length,) = struct.unpack_from("<Q", head, 1)
            if pos + 9 + length > size:
                return None  # cut off: load_log refuses it (or salvages)
            if op == OP_CHUNK:
                if len(head) < 25:
                    return None
                t0, t1 = struct.unpack_from("<QQ", head, 9)
                chunks.append((pos, 9 + length, int(t0), int(t1)))
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                fh.seek(pos + 9)
                body = memoryview(fh.read(length))
                if op == OP_SCHEMA:
                    sid, name, enc, data = _parse_schema(body, 0)
                    schemas[sid] = (name, enc, data)
                elif op == OP_CHANNEL:
                    cid, sid, topic, enc = _parse_channel(body, 0)
                    channels[cid] = (sid, topic, enc)
                else:
                    name, q = _str(body, 0)
                    if name == METADATA_NAME:
                        metadata, _ = _string_map(body, q)
            elif op == OP_MESSAGE:
                return None  # unchunked messages: the reference reader
            elif op in (OP_DATA_END, OP_FOOTER):
                return _Index(chunks, metadata, schemas, channels) if chunks else None
            pos += 9 + length
    return None


def streamed_log(path: Path, index: _Index, samples: int, report: Any) -> LogChunks | None:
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
    from fdtde.io.mcap_reader import _Fallback

    try:  # what the fast path cannot read is read whole by load_log (its reference reader)
        probe = _decode(path, index.chunks[:1], index.schemas, index.channels, probe=True)
    except (_Fallback, InputError):
        return None
    index.per_chunk = max(1, probe.ns.size)  # the probe also learned the channels the first chunk defines
    first = index.chunks[0][2]  # the first chunk's message_start_time
    log = LogChunks(path=path, metadata=meta, start_ns=first, report=report, streamed=True)
    log._chunks = lambda: _read_ahead(lambda: _groups(path, index, samples, meta, first))

    def between(t0: float, t1: float) -> Iterator[Run]:
        lo, hi = first + int(t0 * 1e9) - 1, first + int(t1 * 1e9) + 1
        some = [c for i, c in enumerate(index.chunks) if i == 0 or (c[3] >= lo and c[2] <= hi)]
        sub = _Index(some, index.metadata, index.schemas, index.channels, index.per_chunk)
        return _groups(path, sub, samples, meta, first)

    log._between = between
    return log


def _read_ahead(make: Callable[[], Iterator[Run]]) -> Iterator[Run]:
    """Iterate ``make()`` on a background thread, :data:`READ_AHEAD` items ahead."""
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
    path: Path, group: list[tuple[int, int, int, int]], schemas: dict, channels: dict, probe: bool = False
) -> _Group:
    """Read, decompress and gather one group of MCAP chunks (learns schemas and channels it holds).

    ``probe``: raise ``_Fallback`` for what only the reference reader handles (another
    compression, another payload layout such as big-endian CDR), so the log is read whole by it.
    """
    from fdtde.io.mcap_reader import _Fallback, _gather_serial, _inflate, topic_columns

    start = group[0][0]
    end = group[-1][0] + group[-1][1]
    with path.open("rb") as fh:
        fh.seek(start)
        raw = memoryview(fh.read(end - start))
    blobs = []
    for pos, *_ in group:
        try:
            blobs.append(_inflate(raw, pos - start, path, at=pos))
        except (struct.error, UnicodeDecodeError) as exc:
            raise InputError(f"chunk at byte {pos} is malformed ({exc})", path=path) from None
        except _Fallback as exc:
            if probe:
                raise
            raise InputError(
                f"chunk at byte {pos} uses compression {exc} (the log's first chunk did not)", path=path
            ) from None
    allrec = np.frombuffer(b"".join(blobs) if len(blobs) > 1 else blobs[0], dtype=np.uint8)
    try:
        cols = topic_columns(allrec, schemas, channels, path, _gather_serial)
    except _Fallback as exc:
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


def _groups(path: Path, index: _Index, samples: int, meta: dict, first_ns: int) -> Iterator[Run]:
    from concurrent.futures import ThreadPoolExecutor

    schemas, channels = index.schemas, index.channels
    todo = list(index.chunks)
    n = max(1, samples // index.per_chunk)
    groups = [todo[a : a + n] for a in range(0, len(todo), n)]
    last_ns, k0 = None, 0
    with ThreadPoolExecutor(READ_THREADS, thread_name_prefix="fdtde-inflate") as ex:
        pending = [ex.submit(_decode, path, g, dict(schemas), dict(channels)) for g in groups[: READ_AHEAD + 1]]
        nxt = len(pending)

        def results() -> Iterator[_Group]:
            nonlocal nxt
            while pending:
                g = pending.pop(0).result()
                if nxt < len(groups):
                    pending.append(ex.submit(_decode, path, groups[nxt], dict(schemas), dict(channels)))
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


def _chunk_run(path: Path, g: _Group, meta: dict, first_ns: int, k0: int) -> Run:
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


def _check_times(path: Path, ns: np.ndarray, last_ns: int | None, k0: int, first_ns: int) -> None:
    d = np.diff(ns if last_ns is None else np.concatenate([[last_ns], ns]))
    if (d <= 0).any():
        j = int(np.argmax(d <= 0))
        k = j + 1 if last_ns is None else j
        what = "repeat" if d[j] == 0 else "go backwards"
        raise InputError(f"timestamps {what} at sample {k0 + k} (t = {(ns[k] - first_ns) / 1e9:.6f} s)", path=path)
