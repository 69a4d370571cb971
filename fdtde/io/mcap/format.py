"""The MCAP format as fdtde reads and writes it: magic, opcodes, record walkers, decompression.

Every reader of MCAP files in fdtde — the whole-file reader of fdtde's logs
(:mod:`fdtde.io.mcap.reader`), the chunked one (:mod:`fdtde.io.mcap.streamed`), the fast path for
other tools' logs (:mod:`fdtde.io.foreign.fastmap`) and the input checks
(:mod:`fdtde.io.foreign.sources`) — walks records with :func:`top_records` (the file's top level)
and :func:`walk_chunk_records` (the records inside a decompressed chunk, compiled), and opens
chunks with :func:`fdtde.io.mcap.inflate.inflate`. The writer (:mod:`fdtde.io.mcap.records`) takes its opcodes from
:class:`Op`. See https://mcap.dev/spec for the format.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

import numba as nb
import numpy as np


if TYPE_CHECKING:  # pragma: no cover
    pass

MAGIC = b"\x89MCAP0\r\n"


class Op(IntEnum):
    """Record opcodes of the MCAP specification."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


# plain integers for the compiled walker (Numba freezes module globals as constants)
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = int(Op.SCHEMA), int(Op.CHANNEL), int(Op.MESSAGE), int(Op.CHUNK)
#: a record's opcode (1 byte) and body length (8 bytes)
RECORD_HEAD = 9

#: refuse chunks claiming to decompress to more than this (hostile length fields) ...
MAX_CHUNK_BYTES = 1 << 30
#: ... or to more than this many times their compressed size (plus 1 MiB)
MAX_RATIO = 200


def plausible_chunk_size(uncompressed: int, compressed: int) -> bool:
    """Whether a chunk's declared uncompressed size is one fdtde will allocate.

    Parameters
    ----------
    uncompressed : int
        Declared size [bytes].
    compressed : int
        Stored size [bytes].

    Returns
    -------
    bool
    """
    return uncompressed <= min(MAX_CHUNK_BYTES, MAX_RATIO * compressed + (1 << 20))


class Fallback(Exception):
    """The fast path met something it does not handle; use the reference reader.

    Attributes
    ----------
    chunk_at : int or None
        The offending chunk's offset in the file, when :func:`inflate_all` met it.
    """

    chunk_at: int | None = None


def read_str(buf: memoryview, pos: int) -> tuple[str, int]:
    """A length-prefixed UTF-8 string at ``pos``; returns it and the offset after it.

    Parameters
    ----------
    buf : memoryview
    pos : int

    Returns
    -------
    tuple of (str, int)
    """
    (n,) = struct.unpack_from("<I", buf, pos)
    return bytes(buf[pos + 4 : pos + 4 + n]).decode("utf-8"), pos + 4 + n


def read_string_map(buf: memoryview, pos: int) -> tuple[dict[str, str], int]:
    """A length-prefixed map of strings at ``pos``; returns it and the offset after it.

    Parameters
    ----------
    buf : memoryview
    pos : int

    Returns
    -------
    tuple of (dict, int)
    """
    (size,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + size
    pos += 4
    out = {}
    while pos < end:
        k, pos = read_str(buf, pos)
        v, pos = read_str(buf, pos)
        out[k] = v
    return out, end


@nb.njit(cache=True, nogil=True)
def walk_chunk_records(buf: np.ndarray):
    """Offsets of the records inside a decompressed chunk (compiled).

    Parameters
    ----------
    buf : ndarray of uint8
        A concatenation of chunk record areas.

    Returns
    -------
    msg_off : ndarray of int64
        Offsets of the message records.
    other : ndarray of int64, shape (n, 2)
        Offset and opcode of the schema, channel and nested chunk records.
    end : int
        Where the walk stopped (at the first record that does not fit).
    """
    # Offsets of the records in a concatenation of chunk record areas: messages (op 5) and the
    # schema, channel and message-index-free records (ops 3, 4, 6), and where the walk stopped (at
    # the first record that does not fit). Two passes over the record headers (count, then fill)
    # rather than growing arrays: the growing version took Numba 7 s to compile, this one 0.2 s.
    n = buf.shape[0]
    nm = 0
    no = 0
    pos = 0
    while pos + 9 <= n:
        length = np.int64(0)
        for b in range(8):
            length |= np.int64(buf[pos + 1 + b]) << (8 * b)
        if length < 0 or pos + 9 + length > n:
            break
        op = buf[pos]
        if op == _OP_MESSAGE:
            nm += 1
        elif op == _OP_SCHEMA or op == _OP_CHANNEL or op == _OP_CHUNK:
            no += 1
        pos += 9 + length  # type: ignore[assignment]  # int64 in Numba
    end = pos
    msg_off = np.empty(nm, np.int64)
    other = np.empty((no, 2), np.int64)
    nm = 0
    no = 0
    pos = 0
    while pos < end:
        length = np.int64(0)
        for b in range(8):
            length |= np.int64(buf[pos + 1 + b]) << (8 * b)
        op = buf[pos]
        if op == _OP_MESSAGE:
            msg_off[nm] = pos
            nm += 1
        elif op == _OP_SCHEMA or op == _OP_CHANNEL or op == _OP_CHUNK:
            other[no, 0] = pos
            other[no, 1] = op
            no += 1
        pos += 9 + length  # type: ignore[assignment]  # int64 in Numba
    return msg_off, other, end


def parse_schema(buf: memoryview, pos: int) -> tuple[int, str, str, bytes]:
    """A schema record's body at ``pos``: ``(id, name, encoding, data)``.

    Parameters
    ----------
    buf : memoryview
    pos : int

    Returns
    -------
    tuple
    """
    (sid,) = struct.unpack_from("<H", buf, pos)
    name, p = read_str(buf, pos + 2)
    enc, p = read_str(buf, p)
    (n,) = struct.unpack_from("<I", buf, p)
    return sid, name, enc, bytes(buf[p + 4 : p + 4 + n])


def parse_channel(buf: memoryview, pos: int) -> tuple[int, int, str, str]:
    """A channel record's body at ``pos``: ``(id, schema id, topic, message encoding)``.

    Parameters
    ----------
    buf : memoryview
    pos : int

    Returns
    -------
    tuple
    """
    cid, sid = struct.unpack_from("<HH", buf, pos)
    topic, p = read_str(buf, pos + 4)
    enc, p = read_str(buf, p)
    return cid, sid, topic, enc


@dataclass(frozen=True)
class Record:
    """A top-level record: where its opcode is, the opcode and its body's length [bytes]."""

    pos: int
    op: int
    length: int

    @property
    def body(self) -> int:
        """Offset of the body."""
        return self.pos + RECORD_HEAD

    @property
    def end(self) -> int:
        """Offset just past the record."""
        return self.pos + RECORD_HEAD + self.length


class Cut(Exception):
    """The top level ends at ``offset`` before its last record: cut short, or a length past the end.

    Attributes
    ----------
    offset : int
        Where the record that does not fit starts (or the end of the data).
    record : Record or None
        That record when its header was complete.
    """

    def __init__(self, offset: int, record: Record | None = None) -> None:
        super().__init__(offset)
        self.offset, self.record = offset, record


def top_records(
    read: Callable[[int, int], bytes | memoryview],
    size: int,
    *,
    start: int = len(MAGIC),
    stop_at: tuple[int, ...] = (Op.DATA_END, Op.FOOTER),
) -> Iterator[Record]:
    """The top-level records from ``start``, up to and including the first of ``stop_at``.

    The one walker of a file's top level: the whole-file reader walks a buffer, the chunked reader
    a file it reads only the headers of.

    Parameters
    ----------
    read : callable
        ``read(offset, n)``: at least the record header's bytes at ``offset`` (fewer at the end).
    size : int
        Bytes in the data.
    start : int
        Offset of the first record (after the magic).
    stop_at : tuple of int
        Opcodes that end the walk (yielded).

    Yields
    ------
    Record

    Raises
    ------
    Cut
        A record that does not fit in ``size``, or the data ends before a record of ``stop_at``.
    """
    pos = start
    while pos + RECORD_HEAD <= size:
        head = read(pos, RECORD_HEAD)
        op = head[0]
        (length,) = struct.unpack_from("<Q", head, 1)
        rec = Record(pos, op, int(length))
        if rec.end > size:
            raise Cut(pos, rec)
        yield rec
        if op in stop_at:
            return
        pos = rec.end
    raise Cut(pos)


def buffer_reader(buf: bytes | memoryview) -> Callable[[int, int], bytes | memoryview]:
    """What :func:`top_records` reads from a buffer in memory.

    Parameters
    ----------
    buf : bytes or memoryview

    Returns
    -------
    callable
    """
    view = memoryview(buf)
    return lambda pos, n: view[pos : pos + n]
