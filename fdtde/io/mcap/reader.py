"""Read fdtde MCAP logs into a :class:`~fdtde.io.run.Run`, fast, with clear errors.

The fast path walks the file's records itself: top-level records in Python (a
few per second of signal), the records inside each decompressed chunk with a
compiled loop, and the fixed-size CDR payloads are copied into float64 columns
in one pass. Anything it does not recognise (another compression, a payload of
another size, big-endian CDR) falls back to the ``mcap`` library's reader. Both
paths return the same arrays (tests/test_mcap_io.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import json
import struct
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

from fdtde._util.twin import renamed
from fdtde._util.errors import InputError
from fdtde.io.mcap.format import (
    MAGIC,
    Cut,
    Fallback,
    Op,
    buffer_reader,
    parse_channel,
    parse_schema,
    read_str,
    read_string_map,
    top_records,
    walk_chunk_records,
)
from fdtde.io.mcap.inflate import inflate
from fdtde.io.mcap.logformat import EXTRA_TOPIC, METADATA_NAME, SAMPLE_FIELDS, SAMPLES_TOPIC, parse_schema_fields
from fdtde.io.run import CORE_SIGNALS, Run

if TYPE_CHECKING:  # pragma: no cover
    from fdtde._util.location import Remote
    from collections.abc import Callable

_MSG_HEAD = 9 + 22  # opcode + length, then channel u16, sequence u32, log_time, publish_time


@nb.njit(cache=True, parallel=True, nogil=True)
def _gather(buf: np.ndarray, offs: np.ndarray, chans: np.ndarray, want: int, size: int):
    """The payload words and log times of channel ``want``'s messages of ``size`` bytes (compiled).

    Parameters
    ----------
    buf : ndarray of uint8
        The records.
    offs : ndarray of int64
        Offsets of the message records.
    chans : ndarray
        Channel id of each message.
    want : int
        The channel.
    size : int
        Payload length [bytes] of its messages.

    Returns
    -------
    tuple of ndarray
        The words (viewed as float64 by the caller), the log times and the count of bad messages.
    """
    # Little-endian words of the payloads (after the 4-byte CDR header) and the log
    # times of channel `want`; the caller views the words as float64. Messages of another
    # length or without a little-endian CDR header are counted as bad and left out.
    nf = (size - 4) // 8
    m = offs.shape[0]
    slot = np.empty(m, np.int64)
    cnt = 0
    for i in range(m):
        if chans[i] == want:
            slot[i] = cnt
            cnt += 1
        else:
            slot[i] = -1
    data = np.empty((cnt, nf), np.uint64)
    times = np.empty(cnt, np.int64)
    good = np.ones(cnt, np.bool_)
    for i in nb.prange(m):
        j = slot[i]
        if j < 0:
            continue
        o = offs[i]
        length = np.int64(0)
        for b in range(8):
            length |= np.int64(buf[o + 1 + b]) << (8 * b)
        if length - 22 != size or buf[o + _MSG_HEAD] != 0 or buf[o + _MSG_HEAD + 1] != 1:
            good[j] = False
            continue
        t = np.int64(0)
        for b in range(8):
            t |= np.int64(buf[o + 15 + b]) << (8 * b)
        times[j] = t
        src = o + _MSG_HEAD + 4
        for f in range(nf):
            w = np.uint64(0)
            base = src + 8 * f
            for b in range(8):
                w |= np.uint64(buf[base + b]) << np.uint64(8 * b)
            data[j, f] = w
    n_good = 0
    for j in range(cnt):
        if good[j]:
            n_good += 1
    bad = cnt - n_good
    if bad == 0:
        return data, times, 0
    return data[good], times[good], bad


#: the same gather on the calling thread only (the streaming reader runs several at once, and Numba's
#: parallel regions must not be entered from two threads)
gather_serial = nb.njit(cache=True, nogil=True)(renamed(_gather.py_func, "gather_serial"))


def topic_columns(
    allrec: np.ndarray,
    schemas: dict,
    channels: dict,
    path: "Path | Remote",
    gather: Callable[..., Any] | None = None,
    topics: tuple[str, ...] = (SAMPLES_TOPIC, EXTRA_TOPIC),
) -> dict:
    """The fdtde topics' columns in a concatenation of chunk record areas (both readers' shared step).

    Walks the records, learns the schema and channel records among them (``schemas`` and
    ``channels`` are updated in place) and gathers the float64 fields of ``/eha/samples`` and
    ``/fdtde/extra``.

    Parameters
    ----------
    allrec : ndarray of uint8
        Decompressed chunk records.
    schemas, channels : dict
        Known so far (the top-level records); updated.
    path : Path
        Named in errors.
    gather : callable, optional
        ``_gather`` (parallel, default) or ``gather_serial`` (for a caller on several threads).
    topics : tuple of str
        The topics gathered (a caller that needs only the core signals skips ``/fdtde/extra``).

    Returns
    -------
    dict
        ``topic -> (log times ns, columns (n, fields), field names)``.

    Raises
    ------
    InputError
        A malformed record, an unknown schema.
    Fallback
        What only the reference reader decodes: another encoding, another payload layout.
    """
    gather = gather or _gather
    offs, others, stop = walk_chunk_records(allrec)
    if stop != allrec.shape[0]:
        raise InputError("a chunk holds a malformed record", path=path)
    inner = memoryview(allrec)  # type: ignore[arg-type]  # ndarray has the buffer protocol
    for o, op in others:
        if op == Op.SCHEMA:
            sid, name, enc, data = parse_schema(inner, int(o) + 9)
            schemas[sid] = (name, enc, data)
        elif op == Op.CHANNEL:
            cid, sid, topic, enc = parse_channel(inner, int(o) + 9)
            channels[cid] = (sid, topic, enc)
    chan_ids = (
        (allrec[offs + 9].astype(np.int64) | (allrec[offs + 10].astype(np.int64) << 8))
        if offs.size
        else np.empty(0, np.int64)
    )
    columns = {}
    for cid, (sid, topic, enc) in list(channels.items()):
        if topic not in topics:
            continue
        if enc != "cdr" or sid not in schemas:
            raise Fallback("encoding")
        fields = parse_schema_fields(schemas[sid][2].decode("utf-8", "replace"))
        if fields is None:
            raise InputError(f"topic {topic} has a schema fdtde does not know", path=path)
        data, times, bad = gather(allrec, offs, chan_ids, cid, 4 + 8 * len(fields))
        if bad:
            raise Fallback("payload layout")
        columns[topic] = (times, data.view(np.float64) if data.size else np.empty((0, len(fields))), fields)
    return columns


def _inflate_some(buf: memoryview, positions: list[int], path: Path) -> list:
    out: list = []
    for pos in positions:
        try:
            out.append(inflate(buf, pos, path))
        except (InputError, struct.error, UnicodeDecodeError) as exc:
            out.append(exc)
    return out


#: files with fewer chunks are inflated on one thread (thread start-up would cost more)
PARALLEL_CHUNKS = 64


def _inflate_all(buf: memoryview, positions: list[int], path: Path) -> list:
    """Every chunk's records (or the error it raised), in order; zstd and crc32 release the GIL."""
    if len(positions) < PARALLEL_CHUNKS:
        return _inflate_some(buf, positions, path)
    from concurrent.futures import ThreadPoolExecutor

    half = len(positions) // 2
    with ThreadPoolExecutor(2) as ex:
        parts = list(ex.map(lambda ps: _inflate_some(buf, ps, path), (positions[:half], positions[half:])))
    return parts[0] + parts[1]


def _fast(path: Path, raw: bytes, salvage: bool = False):
    buf = memoryview(raw)
    lost: dict = {}
    end = len(raw)
    schemas: dict[int, tuple[str, str, bytes]] = {}
    channels: dict[int, tuple[int, str, str]] = {}
    metadata: dict[str, str] = {}
    pending: list[int] = []  # chunk offsets, inflated after the walk (on two threads)
    complete = False
    try:
        for rec in top_records(buffer_reader(buf), end):
            op, body = rec.op, rec.body
            if op == Op.CHUNK:
                pending.append(rec.pos)
            elif op == Op.SCHEMA:
                sid, name, enc, data = parse_schema(buf, body)
                schemas[sid] = (name, enc, data)
            elif op == Op.CHANNEL:
                cid, sid, topic, enc = parse_channel(buf, body)
                channels[cid] = (sid, topic, enc)
            elif op == Op.MESSAGE:
                raise Fallback("unchunked messages")
            elif op == Op.METADATA:
                name, q = read_str(buf, body)
                if name == METADATA_NAME:
                    metadata, _ = read_string_map(buf, q)
            elif op in (Op.DATA_END, Op.FOOTER):
                complete = True
        pos = end
    except Cut as cut:
        pos = cut.offset
        part = cut.record
        if part is not None and part.op == Op.CHUNK and part.body + 16 <= end:
            t0, t1 = struct.unpack_from("<QQ", buf, part.body)
            lost["partial_chunk_ns"] = [int(t0), int(t1)]
    if not complete:
        if not salvage:
            raise InputError(
                f"truncated at byte {pos} of {end}: the recording was cut off before "
                "its end (no data-end record); --salvage (salvage=True in Python) recovers the complete chunks",
                path=path,
            )
        lost["cut_at_byte"] = pos
        lost["file_bytes"] = end
    blobs: list[bytes] = []
    for pos, records in zip(pending, _inflate_all(buf, pending, path)):
        if isinstance(records, Exception):
            if not salvage:
                if isinstance(records, InputError):
                    raise records
                raise InputError(f"chunk at byte {pos} is malformed ({records})", path=path) from None
            lost.setdefault("corrupt_chunks_at_byte", []).append(pos)
        else:
            blobs.append(records)
    if lost:
        lost["lossy"] = True
    allrec = np.frombuffer(b"".join(blobs), dtype=np.uint8)
    columns = topic_columns(allrec, schemas, channels, path, _gather)
    topics = {topic: cid for cid, (_, topic, _) in channels.items()}
    if lost:
        metadata = {**metadata, "_salvage": lost}  # type: ignore[dict-item]  # the salvage report rides along
    return columns, topics, metadata


def _reference(path: Path):
    from mcap.reader import make_reader

    columns: dict[str, list] = {}
    topics: dict[str, int] = {}
    metadata: dict[str, str] = {}
    try:
        with path.open("rb") as fh:
            reader = make_reader(fh)
            for md in reader.iter_metadata():
                if md.name == METADATA_NAME:
                    metadata = dict(md.metadata)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                topics[channel.topic] = channel.id
                if channel.topic not in (SAMPLES_TOPIC, EXTRA_TOPIC):
                    continue
                fields = parse_schema_fields(schema.data.decode("utf-8", "replace")) if schema else None
                if fields is None:
                    raise InputError(f"topic {channel.topic} has a schema fdtde does not know", path=path)
                d = message.data
                if len(d) != 4 + 8 * len(fields) or d[:2] not in (b"\x00\x01", b"\x00\x00"):
                    raise InputError(
                        f"topic {channel.topic}: a message of {len(d)} bytes does not "
                        f"match its schema ({4 + 8 * len(fields)} bytes)",
                        path=path,
                    )
                dtype = "<f8" if d[:2] == b"\x00\x01" else ">f8"
                entry = columns.setdefault(channel.topic, [[], [], fields])
                entry[0].append(message.log_time)
                entry[1].append(np.frombuffer(d, dtype=dtype, offset=4))
    except InputError:
        raise
    except Exception as exc:  # the reference reader raises many unrelated types
        raise InputError(f"not a readable MCAP file ({type(exc).__name__}: {exc})", path=path) from None
    out = {}
    for topic, (t, rows, fields) in columns.items():
        out[topic] = (np.asarray(t, np.int64), np.asarray(rows, float).reshape(-1, len(fields)), fields)
    return out, topics, metadata


#: peak memory of reading a log whole, per byte of file (measured: 1.2 GB for a 238 MB log at 1 kHz)
WHOLE_READ_FACTOR = 5.5


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None when unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_memory(path: Path, size: int) -> None:
    """Refuse to read a file of ``size`` bytes whole when that needs more than the memory available.

    Parameters
    ----------
    path : Path
        Named in the error.
    size : int
        The file's size [bytes] (:data:`WHOLE_READ_FACTOR` times it is needed).

    Raises
    ------
    InputError
        Too large; the message says to use the chunked commands.
    """
    avail = available_memory()
    need = size * WHOLE_READ_FACTOR
    if avail is not None and need > avail:
        raise InputError(
            f"{size / 2**30:.2f} GiB: reading it whole needs about {need / 2**30:.1f} GiB, more than "
            f"the {avail / 2**30:.1f} GiB available; calibrate, detect, diagnose, residual, simulate "
            "and nightly stream a log in bounded memory, but this command reads it whole: give it a shorter log",
            path=path,
        )


def _validate_times(path: Path, ns: np.ndarray) -> None:
    d = np.diff(ns)
    if (d <= 0).any():
        k = int(np.argmax(d <= 0)) + 1
        what = "repeat" if d[k - 1] == 0 else "go backwards"
        raise InputError(f"timestamps {what} at sample {k} (t = {(ns[k] - ns[0]) / 1e9:.6f} s)", path=path)


def read_run(path: str | Path, *, fast: bool = True, salvage: bool = False) -> Run:
    """Read an fdtde MCAP log.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.
    fast : bool
        Use the fast path (falls back to the reference reader by itself when needed).
    salvage : bool
        Recover the complete chunks of a cut-short or partly corrupt file; what was lost is
        put in ``run.metadata["_salvage"]`` (``lossy``, ``cut_at_byte``, ``lost_s``, ...).

    Returns
    -------
    Run

    Raises
    ------
    InputError
        Missing, empty, non-MCAP or truncated file; missing topics (the message lists
        the topics present); non-finite samples; timestamps that repeat or go backwards;
        a file too large to read whole in the memory available (:data:`WHOLE_READ_FACTOR`).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", path=path)
    check_memory(path, path.stat().st_size)
    raw = path.read_bytes()
    if not raw:
        raise InputError("empty file (0 bytes), not an MCAP log", path=path)
    if not raw.startswith(MAGIC):
        raise InputError("not an MCAP file (it does not start with the MCAP magic bytes)", path=path)
    try:
        columns, topics, metadata = _fast(path, raw, salvage) if fast else _reference(path)
    except Fallback:
        columns, topics, metadata = _reference(path)
    except (struct.error, UnicodeDecodeError, IndexError, ValueError) as exc:
        raise InputError(f"malformed MCAP record ({exc})", path=path) from None
    if SAMPLES_TOPIC not in columns:
        have = ", ".join(sorted(topics)) or "none"
        raise InputError(f"no {SAMPLES_TOPIC} topic, so not an fdtde log (topics in the file: {have})", path=path)
    ns, cols, fields = columns[SAMPLES_TOPIC]
    if ns.shape[0] == 0:
        raise InputError(f"topic {SAMPLES_TOPIC} has no messages", path=path)
    missing = [f for f in SAMPLE_FIELDS if f not in fields]
    if missing:
        raise InputError(f"{SAMPLES_TOPIC} lacks field(s) {', '.join(missing)}", path=path)
    _validate_times(path, ns)
    signals = {f: np.ascontiguousarray(cols[:, fields.index(f)]) for f in CORE_SIGNALS}
    if EXTRA_TOPIC in columns:
        xns, xcols, xfields = columns[EXTRA_TOPIC]
        if xns.shape == ns.shape and (xns == ns).all():
            for j, f in enumerate(xfields):
                signals[f] = np.ascontiguousarray(xcols[:, j])
        elif salvage and 0 < xns.size < ns.size and (xns == ns[: xns.size]).all():
            # a file cut between a chunk of samples and the chunk of their extras: the extras of
            # the last samples were not written (NaN), the samples were
            for j, f in enumerate(xfields):
                col = np.full(ns.size, np.nan)
                col[: xns.size] = xcols[:, j]
                signals[f] = col
            metadata.setdefault("_salvage", {})["extras_missing_from_s"] = float((ns[xns.size] - ns[0]) / 1e9)
    for name in CORE_SIGNALS:
        bad = ~np.isfinite(signals[name])
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(
                f"{int(bad.sum())} non-finite sample(s) (NaN or infinite) in {name}, "
                f"first at sample {k} (t = {(ns[k] - ns[0]) / 1e9:.6f} s)",
                path=path,
            )
    meta: dict = {}
    salvaged = metadata.get("_salvage") if isinstance(metadata, dict) else None
    if "json" in metadata:
        try:
            meta = json.loads(metadata["json"])
        except json.JSONDecodeError:
            raise InputError("the fdtde metadata record holds invalid JSON", path=path) from None
    # The float64 `t` field is the exact time written; log_time (ns) is its rounded copy.
    time = np.ascontiguousarray(cols[:, fields.index("t")])
    if not np.isfinite(time).all():
        raise InputError("non-finite time field t", path=path)
    if salvaged:
        salvaged["recovered_until_s"] = float(time[-1])
        if "partial_chunk_ns" in salvaged:
            salvaged["lost_s_at_least"] = max(0.0, (salvaged["partial_chunk_ns"][1] - ns[-1]) / 1e9)
        if "duration_s" in meta:
            salvaged["lost_s"] = max(0.0, float(meta["duration_s"]) - float(time[-1]))
        meta["_salvage"] = salvaged
    return Run(time=time, signals=signals, metadata=meta, start_ns=int(ns[0]))
