"""Chunks decompressed back to back into one array (inflate_all) give what inflate gives chunk by chunk, joined."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from fdtde._util.errors import InputError
from fdtde.io.mcap.format import Fallback
from fdtde.io.mcap.inflate import inflate, inflate_all


def _chunk(records: bytes, compression: str, *, size: int | None = None, crc: int | None = None) -> bytes:
    """One MCAP chunk record holding ``records`` (declared size and CRC overridable)."""
    if compression == "zstd":
        import zstandard

        stored = zstandard.ZstdCompressor().compress(records)
    elif compression == "lz4":
        import lz4.frame

        stored = lz4.frame.compress(records)
    else:
        stored = records
    body = struct.pack(
        "<QQQI", 0, 1, len(records) if size is None else size, zlib.crc32(records) if crc is None else crc
    )
    body += struct.pack("<I", len(compression)) + compression.encode() + struct.pack("<Q", len(stored)) + stored
    return bytes([0x06]) + struct.pack("<Q", len(body)) + body


def _records(n: int, seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 7, n, dtype=np.uint8).tobytes()  # compressible


@pytest.mark.parametrize("compressions", [["zstd"] * 4, ["", "lz4", "zstd", ""], ["lz4", "lz4"]])
def test_back_to_back_equals_the_join(compressions):
    parts = [_records(1000 + 517 * i, i) for i in range(len(compressions))]
    blob = b"pad!" + b"".join(_chunk(p, c) for p, c in zip(parts, compressions))
    positions, at = [], 4
    for p, c in zip(parts, compressions):
        positions.append(at)
        at += len(_chunk(p, c))
    buf = memoryview(blob)
    records, starts = inflate_all(buf, positions, "x.mcap")
    joined = b"".join(bytes(inflate(buf, pos, "x.mcap")) for pos in positions)
    assert records.tobytes() == joined == b"".join(parts)
    assert starts == list(np.cumsum([0] + [len(p) for p in parts[:-1]]))


def test_a_declared_size_larger_than_the_records_is_read_as_inflate_reads_it():
    a, b = _records(3000, 1), _records(2000, 2)
    first = _chunk(a, "zstd", size=4000)  # declares 1000 bytes more than it holds
    blob = first + _chunk(b, "zstd")
    records, starts = inflate_all(memoryview(blob), [0, len(first)], "x.mcap")
    assert records.tobytes() == a + b and starts == [0, 3000]


def test_a_bad_crc_and_an_unknown_compression_are_named_with_their_chunk():
    good = _chunk(_records(500, 3), "zstd")
    bad = _chunk(_records(500, 4), "zstd", crc=12345)
    with pytest.raises(InputError, match=f"chunk at byte {len(good) + 100} fails its CRC"):
        inflate_all(memoryview(good + bad), [0, len(good)], "x.mcap", ats=[100, len(good) + 100])
    odd = _chunk(_records(500, 5), "brotli")
    with pytest.raises(Fallback) as exc:
        inflate_all(memoryview(good + odd), [0, len(good)], "x.mcap")
    assert exc.value.chunk_at == len(good)


def test_an_implausible_size_is_refused_before_anything_is_allocated():
    huge = _chunk(_records(100, 6), "zstd", size=1 << 50)
    with pytest.raises(InputError, match="claims"):
        inflate_all(memoryview(huge), [0], "x.mcap")
