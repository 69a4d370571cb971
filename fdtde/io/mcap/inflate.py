"""A chunk's records from its stored bytes: zstd, lz4 or none, one chunk (:func:`inflate`) or many into one
buffer (:func:`inflate_all`), with the chunk's offset named in what its parsing raises."""

from __future__ import annotations

import struct
import threading
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.mcap.format import Fallback, plausible_chunk_size, read_str

if TYPE_CHECKING:  # pragma: no cover
    from fdtde._util.location import Remote


_LOCAL = threading.local()  # one zstd decompressor per thread (they are not thread-safe)


def _zstd() -> Any:
    """This thread's zstd decompressor (one a thread: they are not thread-safe)."""
    import zstandard

    dec = getattr(_LOCAL, "zstd", None)
    if dec is None:
        dec = _LOCAL.zstd = zstandard.ZstdDecompressor()
    return dec


def decompress(compression: str, data: memoryview, size: int, path: "Path | Remote", offset: int) -> bytes | memoryview:
    """A chunk's records from their stored bytes (the declared size checked by the caller, :func:`inflate`).

    Parameters
    ----------
    compression : str
        ``""``, ``"zstd"`` or ``"lz4"`` (another: :class:`Fallback`).
    data : memoryview
        The stored records.
    size : int
        Declared uncompressed size [bytes].
    path : Path
        Named in errors.
    offset : int
        The chunk's offset, named in errors.

    Returns
    -------
    bytes or memoryview

    Raises
    ------
    InputError
        Data that do not decompress.
    Fallback
        A compression fdtde does not read itself.
    """
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        try:
            return _zstd().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise InputError(f"chunk at byte {offset} does not decompress ({exc})", path=path) from None
    if compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.decompress(bytes(data))
        except RuntimeError as exc:
            raise InputError(f"chunk at byte {offset} does not decompress ({exc})", path=path) from None
    raise Fallback(compression)


def _chunk_parts(buf: memoryview, pos: int, path: "Path | Remote", at: int) -> tuple[int, int, str, memoryview]:
    """A chunk record's declared uncompressed size, CRC, compression and stored records (checked)."""
    body = pos + 9
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    size, crc = struct.unpack_from("<QI", buf, body + 16)
    comp, p = read_str(buf, body + 28)
    (rlen,) = struct.unpack_from("<Q", buf, p)
    if p + 8 + rlen > body + length:
        raise InputError(f"chunk at byte {at} is malformed", path=path)
    data = buf[p + 8 : p + 8 + rlen]
    if not plausible_chunk_size(size, len(data)):
        raise InputError(
            f"chunk at byte {at} claims {size} bytes uncompressed from {len(data)}; the file is corrupt", path=path
        )
    return int(size), int(crc), comp, data


def inflate(buf: memoryview, pos: int, path: "Path | Remote", at: int | None = None) -> bytes | memoryview:
    """The records of the chunk record at ``pos``: decompressed and CRC-checked.

    Parameters
    ----------
    buf : memoryview
        The file, or a part of it.
    pos : int
        The chunk record's offset in ``buf``.
    path : Path
        Named in errors.
    at : int, optional
        The record's offset in the file when ``buf`` is a part of it (for the messages).

    Returns
    -------
    bytes or memoryview

    Raises
    ------
    InputError
        A malformed chunk or a failed CRC.
    """
    at = pos if at is None else at
    size, crc, comp, data = _chunk_parts(buf, pos, path, at)
    records = decompress(comp, data, size, path, at)
    if crc and zlib.crc32(records) != crc:
        raise InputError(f"chunk at byte {at} fails its CRC check (corrupt data)", path=path)
    return records


def _zstd_into(data: memoryview, out: memoryview) -> bool:
    """Decompress one zstd frame into ``out``; whether it filled ``out`` exactly (else nothing is promised)."""
    import zstandard

    try:
        with _zstd().stream_reader(data, read_across_frames=False) as reader:
            n = 0
            while n < len(out):
                k = reader.readinto(out[n:])
                if not k:
                    break
                n += k
            return n == len(out) and not reader.read(1)
    except zstandard.ZstdError:
        return False  # inflate's path words what is wrong


def inflate_all(
    buf: memoryview, positions: list[int], path: "Path | Remote", ats: list[int] | None = None
) -> tuple[np.ndarray, list[int]]:
    """The records of several chunk records, decompressed back to back into one new array (CRC-checked).

    What :func:`inflate` gives chunk by chunk, joined, without the copy a join makes: a zstd chunk
    is decompressed straight into its place (another compression, or a chunk whose declared size
    is not what it holds, goes through :func:`inflate` and is copied).

    Parameters
    ----------
    buf : memoryview
        The file, or a part of it.
    positions : list of int
        The chunk records' offsets in ``buf``.
    path : Path
        Named in errors.
    ats : list of int, optional
        Their offsets in the file when ``buf`` is a part of it (for the messages).

    Returns
    -------
    records : ndarray of uint8
        The chunks' records, one after the other.
    starts : list of int
        Where each chunk's records start in ``records``.

    Raises
    ------
    InputError
        A malformed chunk, an implausible size or a failed CRC.
    """
    ats = positions if ats is None else ats
    parts = []
    for pos, at in zip(positions, ats):
        with _naming_chunk(at):
            parts.append(_chunk_parts(buf, pos, path, at))
    out = np.empty(sum(p[0] for p in parts), np.uint8)
    view = out.data
    starts: list[int] = []
    base = 0
    for pos, at, (size, crc, comp, data) in zip(positions, ats, parts):
        starts.append(base)
        slot = view[base : base + size]
        if comp == "zstd" and _zstd_into(data, slot):
            n = size
            if crc and zlib.crc32(slot) != crc:
                raise InputError(f"chunk at byte {at} fails its CRC check (corrupt data)", path=path)
        else:
            with _naming_chunk(at):
                records = inflate(buf, pos, path, at)
            n = len(records)
            if n > size:
                raise InputError(f"chunk at byte {at} holds more than the {size} bytes it declares", path=path)
            slot[:n] = records
        base += n
    return out[:base], starts


@contextmanager
def _naming_chunk(at: int) -> Iterator[None]:
    """Mark what a chunk's parsing raises (struct errors, :class:`Fallback`) with the chunk's offset, ``chunk_at``."""
    try:
        yield
    except (struct.error, UnicodeDecodeError, Fallback) as exc:
        exc.chunk_at = at  # type: ignore[union-attr]
        raise
