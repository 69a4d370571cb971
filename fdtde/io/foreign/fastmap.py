"""Fast path for mapped MCAP logs of other tools: per-sample JSON and ROS 2 (CDR) messages.

The ``mcap`` library decodes one message at a time in Python (about 5-10 µs of overhead,
plus 10-20 µs for a CDR decode). Here the records are walked by compiled code (top
level and inside each decompressed chunk), and then:

* ``cdr`` channels whose messages all have one length (a bench's JointState, Float64,
  Float64MultiArray with fixed names and sizes): the first message is decoded with the
  reference decoder, the byte offset of each mapped field (and of the header stamp) is
  *learned* by searching its value in the payload, the offset is checked against the
  reference decoding of 64 messages spread over the file, and all values are then read
  with one strided gather; a channel whose messages have a few lengths (up to
  :data:`MAX_LAYOUTS`, each at least :data:`MIN_LAYOUT_MESSAGES` times: a frame_id or a joint
  name that changes) is read so per length and put back in log order;
* ``json`` channels whose messages share one layout of numbers (the usual per-sample
  message): the numbers of all payloads are found by one compiled pass and converted
  exactly by a compiled Eisel–Lemire parser (:mod:`fdtde.io.foreign.floatparse`), and each
  field's column is learned from the first message and checked on 64;
  other ``json`` channels are parsed in one ``orjson`` call and the fields extracted in
  one pass.

Anything else (protobuf, CDR of many lengths, an offset that fails the check) returns
None and the caller uses the reference reader; both give the same arrays
(tests/test_fastmap.py, over chunked and unchunked files, every compression, with and
without indexes).
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np

from fdtde.io.foreign.fieldpath import FieldError, as_seconds, get_path
from fdtde.io.foreign.fastjson import CHECKS, regular_json
from fdtde.io.mcap.format import MAGIC, Fallback, Op, parse_channel, parse_schema, walk_chunk_records
from fdtde.io.mcap.inflate import inflate_all
from fdtde.io.foreign.signalmap import SignalMap, parse_field_path

if TYPE_CHECKING:  # pragma: no cover
    from pathlib import Path

#: most distinct message lengths of one CDR channel read by the fast path (each its own layout) ...
MAX_LAYOUTS = 8
#: ... each with at least this many messages (fewer: the reference decoder reads the channel)
MIN_LAYOUT_MESSAGES = 256


#: offset of a message record's log and publish time (uint64 ns) from the record's start
STAMP_AT = {"log_time": 15, "publish_time": 23}


def _records(raw: bytes | memoryview, path) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """All message records (offsets into one buffer), that buffer, schemas and channels."""
    top = np.frombuffer(raw, dtype=np.uint8)[len(MAGIC) :]
    offs, others, _ = walk_chunk_records(top)
    # the top level's bytes lead the buffer only when messages sit there (unchunked): a chunked
    # file's buffer is its chunks' records alone (no copy of the compressed bytes)
    lead = top if offs.size else top[:0]
    msg = [offs]
    buf_top = memoryview(raw)[len(MAGIC) :]
    schemas: dict[int, tuple] = {}
    channels: dict[int, tuple] = {}
    pending = [(buf_top, others)]
    chunks = [int(o) for o, op in others if op == Op.CHUNK]
    records, starts = inflate_all(buf_top, chunks, path)
    ends = [*starts[1:], records.size]
    for a, b in zip(starts, ends):
        arr = records[a:b]
        co, cother, _ = walk_chunk_records(arr)
        msg.append(co + lead.size + a)
        pending.append((arr.data, cother))
    for buf, oth in pending:
        for o, op in oth:
            if op == Op.SCHEMA:
                sid, name, enc, data = parse_schema(buf, int(o) + 9)
                schemas[sid] = (name, enc, data)
            elif op == Op.CHANNEL:
                cid, sid, topic, enc = parse_channel(buf, int(o) + 9)
                channels[cid] = (sid, topic, enc)
    allbuf = np.concatenate([lead, records]) if lead.size and records.size else records if records.size else lead
    return np.concatenate(msg), allbuf, schemas, channels


@nb.njit(cache=True, nogil=True)
def fields_at(buf: np.ndarray, offs: np.ndarray, ats: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Little-endian unsigned integers of every record, several fields in one pass (compiled).

    A record's fields share its cache lines: one pass reading all of them costs about what one
    field's pass did (a field a pass read each record's line once per field).

    Parameters
    ----------
    buf : ndarray of uint8
    offs : ndarray of int64
        Record offsets.
    ats : ndarray of int64, shape (k,)
        Offset of each field in a record.
    widths : ndarray of int64, shape (k,)
        Bytes of each field (1 to 8).

    Returns
    -------
    ndarray of uint64, shape (k, n)
    """
    k = ats.shape[0]
    out = np.empty((k, offs.shape[0]), np.uint64)
    for i in range(offs.shape[0]):
        for f in range(k):
            o = offs[i] + ats[f]
            if widths[f] == 8:  # the common width, unrolled: the compiler makes it one load
                v = (
                    np.uint64(buf[o])
                    | np.uint64(buf[o + 1]) << np.uint64(8)
                    | np.uint64(buf[o + 2]) << np.uint64(16)
                    | np.uint64(buf[o + 3]) << np.uint64(24)
                    | np.uint64(buf[o + 4]) << np.uint64(32)
                    | np.uint64(buf[o + 5]) << np.uint64(40)
                    | np.uint64(buf[o + 6]) << np.uint64(48)
                    | np.uint64(buf[o + 7]) << np.uint64(56)
                )
            else:
                v = np.uint64(0)
                for b in range(widths[f]):
                    v |= np.uint64(buf[o + b]) << np.uint64(8 * b)
            out[f, i] = v
    return out


def uint_at(buf: np.ndarray, offs: np.ndarray, at: int, width: int) -> np.ndarray:
    """The little-endian unsigned integer of ``width`` bytes at ``offs + at`` of every record.

    Parameters
    ----------
    buf : ndarray of uint8
    offs : ndarray of int64
        Record offsets.
    at : int
        Offset of the field in a record.
    width : int
        Bytes (1 to 8).

    Returns
    -------
    ndarray of uint64
    """
    return fields_at(buf, offs, np.array([at], np.int64), np.array([width], np.int64))[0]


def u64_at(buf: np.ndarray, offs: np.ndarray, at: int) -> np.ndarray:
    """The little-endian uint64 at ``offs + at`` of every record.

    Parameters
    ----------
    buf : ndarray of uint8
    offs : ndarray of int64
    at : int

    Returns
    -------
    ndarray of uint64
    """
    return uint_at(buf, offs, at, 8)


def fast_series(
    raw: bytes | memoryview,
    smap: SignalMap,
    path: str | Path,
    *,
    records: tuple | None = None,
    allow_missing: bool = False,
) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """Series of every mapped signal, or None when the fast path does not apply.

    Parameters
    ----------
    raw : bytes or memoryview
        The MCAP file's content (or, for a file read in pieces, the magic and a stretch of its
        top-level records).
    smap : SignalMap
        The signal map.
    path : str or Path
        Named in errors.
    records : tuple, optional
        :func:`message_records` of ``raw``, when already walked.
    allow_missing : bool
        A signal without a message in ``raw`` gets empty arrays (a piece of a file) instead of None.

    Returns
    -------
    dict or None
        ``{signal: (time, values)}``.
    """
    try:
        return _fast_series(records or _records(raw, path), smap, allow_missing)
    except (Fallback, struct.error, UnicodeDecodeError, ValueError, IndexError, FieldError, TypeError):
        return None


def message_records(raw: bytes | memoryview, path: str | Path, known: tuple[dict, dict] | None = None) -> tuple:
    """Message records of ``raw`` (offsets into one buffer), that buffer, schemas and channels.

    Parameters
    ----------
    raw : bytes or memoryview
        The magic and top-level records.
    path : str or Path
        Named in errors.
    known : tuple of dict, optional
        Schemas and channels defined earlier in the file: updated with those of ``raw``, and used.

    Returns
    -------
    tuple
        ``(offsets, buffer, schemas, channels)``.
    """
    offs, buf, schemas, channels = _records(raw, path)
    if known is not None:
        known[0].update(schemas)
        known[1].update(channels)
        schemas, channels = known
    return offs, buf, schemas, channels


def _fast_series(records: tuple, smap: SignalMap, allow_missing: bool = False):
    offs, buf, schemas, channels = records
    if offs.size == 0 and not allow_missing:
        return None
    head = fields_at(buf, offs, np.array([9, 1], np.int64), np.array([2, 8], np.int64)).astype(np.int64)
    chan_ids, lengths = head[0], head[1]
    by_topic = {topic: (cid, sid, enc) for cid, (sid, topic, enc) in channels.items()}
    out = {}
    cache: dict[str, Any] = {}
    got: dict[str, dict] = {}  # per topic: every mapped field's (time, values), read together
    for name, spec in smap.signals.items():
        sel = offs[chan_ids == by_topic[spec.topic][0]] if spec.topic in by_topic else offs[:0]
        if sel.size == 0:
            if not allow_missing:
                return None  # the reference reader words the error
            out[name] = (np.empty(0), np.empty(0))
            continue
        topic = str(spec.topic)
        cid, sid, enc = by_topic[topic]
        if topic not in cache:
            cache[topic] = _topic_reader(buf, sel, lengths[chan_ids == cid], enc, schemas.get(sid), smap)
        reader = cache[topic]
        if reader is None:
            return None
        if topic not in got:
            fields = list(dict.fromkeys(s.field for s in smap.signals.values() if s.topic == spec.topic))
            many = getattr(reader, "many", None)
            got[topic] = many(fields) if many is not None else {f: reader(f) for f in fields}
        t, v = got[topic][spec.field]
        out[name] = (t, v.astype(float) * spec.scale + spec.offset)
    return out


def _extract(msgs: list, parts: list, text: str) -> list:
    """``[m[parts...] for m in msgs]`` without a per-element function call for short paths."""
    try:
        if len(parts) == 1:
            (a,) = parts
            return [m[a] for m in msgs]
        if len(parts) == 2:
            a, b = parts
            return [m[a][b] for m in msgs]
        if len(parts) == 3:
            a, b, c = parts
            return [m[a][b][c] for m in msgs]
    except (KeyError, IndexError, TypeError):
        pass  # the generic path below names what is missing
    return [get_path(m, parts, text) for m in msgs]


def _times(buf, sel, smap: SignalMap, stamp_of=None):
    if smap.time.source in STAMP_AT:
        return u64_at(buf, sel, STAMP_AT[smap.time.source]).astype(np.int64) * 1e-9
    return stamp_of() if stamp_of is not None else None


def _topic_reader(buf, sel, lens, enc, schema, smap):
    if enc == "json":
        regular = regular_json(buf, sel, lens, smap, lambda: _times(buf, sel, smap))
        if regular is not None:
            return regular
        bb = buf.tobytes()
        payloads = [bb[o + 31 : o + 9 + n] for o, n in zip(sel.tolist(), lens.tolist())]
        import orjson

        msgs = orjson.loads(b"[" + b",".join(payloads) + b"]")
        tpath = None if smap.time.source in ("log_time", "publish_time") else parse_field_path(smap.time.source)

        def stamp():
            try:
                return np.array([as_seconds(get_path(m, tpath, smap.time.source)) for m in msgs])
            except (FieldError, TypeError):
                return u64_at(buf, sel, STAMP_AT["log_time"]).astype(np.int64) * 1e-9

        def read(field):
            parts = parse_field_path(field) if field else []
            vals = np.array(_extract(msgs, parts, field or ""), dtype=float)
            return _times(buf, sel, smap, stamp), vals

        return read
    if enc != "cdr" or schema is None:
        return None
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    name, senc, data = schema
    decode = DecoderFactory().decoder_for("cdr", Schema(id=0, name=name, encoding=senc, data=data))
    if decode is None:
        return None
    sizes, inverse = np.unique(lens, return_inverse=True)
    if sizes.size == 1:
        return _fixed_cdr(buf, sel, int(lens[0]) - 22, decode, smap)
    # messages of a few lengths (a frame_id or joint names that change now and then): each length
    # has a fixed layout of its own; learn and check each, then put the columns back in log order
    groups = [np.flatnonzero(inverse == g) for g in range(sizes.size)]
    if sizes.size > MAX_LAYOUTS or min(g.size for g in groups) < MIN_LAYOUT_MESSAGES:
        return None
    readers = [_fixed_cdr(buf, sel[g], int(sizes[k]) - 22, decode, smap) for k, g in enumerate(groups)]

    def read_many(fields):
        t_out, t_none = np.empty(sel.size), False
        v_out = {f: np.empty(sel.size) for f in fields}
        for g, rd in zip(groups, readers):
            for f, (t, v) in rd.many(fields).items():
                v_out[f][g] = v
                if t is None:
                    t_none = True
                else:
                    t_out[g] = t
        return {f: ((None if t_none else t_out), v_out[f]) for f in fields}

    return _Reader(read_many)


class _Reader:
    """A topic's fields: ``reader(field)`` for one, ``reader.many(fields)`` for several in one pass."""

    def __init__(self, many) -> None:
        self.many = many

    def __call__(self, field):
        return self.many([field])[field]


def _fixed_cdr(buf, sel, size, decode, smap):
    """Reader of CDR messages that all have ``size`` payload bytes (offsets learned, checked)."""
    start = 31
    checks = np.unique(np.linspace(0, sel.size - 1, min(CHECKS, sel.size)).astype(int))
    # only the checked messages are gathered whole; a learned field is then read as one column
    # (an (n, size) gather of every payload cost 2.3 s for 1 M JointStates)
    sample = buf[sel[checks][:, None] + start + np.arange(size)]
    decoded = {i: decode(sample[j].tobytes()) for j, i in enumerate(checks)}

    def offset(getter, dtype, width) -> int:
        """The field's byte offset in a payload, learned on the first message and checked on the others."""
        first = decoded[checks[0]]
        target = np.array([getter(first)], dtype=dtype).view(np.uint8)
        want = np.array([getter(decoded[i]) for i in checks], dtype=dtype)
        for p in range(0, size - width + 1):
            if not np.array_equal(sample[0, p : p + width], target):
                continue
            if not np.array_equal(sample[:, p : p + width].copy().view(dtype).ravel(), want):
                continue
            return start + p
        raise Fallback("no stable offset")

    def many(fields):
        # every field's offset first, then one compiled pass over the records for all of them and the stamp
        cols = []  # (record offset, width, dtype)
        for field in fields:
            parts = parse_field_path(field) if field else []
            cols.append((offset(lambda m, p=parts, f=field: float(get_path(m, p, f or "")), "<f8", 8), 8, "<f8"))
        stamp = "record"
        if smap.time.source in STAMP_AT:
            cols.append((STAMP_AT[smap.time.source], 8, "<i8"))
        else:
            parts = parse_field_path(smap.time.source)
            try:
                cols.append((offset(lambda m: get_path(m, parts + ["sec"], smap.time.source), "<i4", 4), 4, "<i4"))
                cols.append((offset(lambda m: get_path(m, parts + ["nanosec"], smap.time.source), "<u4", 4), 4, "<u4"))
                stamp = "header"
            except FieldError:
                cols.append((STAMP_AT["log_time"], 8, "<i8"))  # no header stamp: the log time
        raw = fields_at(buf, sel, np.array([c[0] for c in cols], np.int64), np.array([c[1] for c in cols], np.int64))
        vals = [raw[j].astype(f"<u{w}").view(dt) for j, (_, w, dt) in enumerate(cols)]
        if stamp == "header":
            t = vals[-2].astype(float) + vals[-1].astype(float) * 1e-9
        else:
            t = vals[-1].astype(np.int64) * 1e-9
        return {f: (t, vals[j]) for j, f in enumerate(fields)}

    return _Reader(many)
