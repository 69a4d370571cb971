"""MCAP records, encoded: the file layout fdtde writes its logs in (https://mcap.dev/spec).

:class:`ChunkedFile` writes a complete MCAP file — header, schemas, channels, metadata, chunks
each followed by its message indexes, data end, a summary (schemas, channels, statistics, chunk
and metadata indexes, summary offsets) and the footer — with the messages of a chunk built as
one NumPy record array instead of one Python call per message (the ``mcap`` library's writer
spends about 4 µs a message; a day at 1 kHz has 173 M). The ``mcap`` library's reader is the
reference it is tested against (tests/test_mcap_io.py).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from typing import IO, Any
from collections.abc import Sequence

import numpy as np

from fdtde.io.mcap.format import MAGIC, Op


def _s(text: str) -> bytes:
    b = text.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def _map(d: dict[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def record(op: int, body: bytes) -> bytes:
    """One record: opcode, length, body.

    Parameters
    ----------
    op : int
        Opcode.
    body : bytes
        Encoded fields.

    Returns
    -------
    bytes
    """
    return struct.pack("<BQ", op, len(body)) + body


def message_block(
    channels: Sequence[int], payloads: Sequence[np.ndarray], log_ns: np.ndarray, seq0: int
) -> tuple[bytes, list[np.ndarray]]:
    """The message records of ``m`` samples, one message per channel per sample, interleaved by sample.

    Parameters
    ----------
    channels : sequence of int
        Channel ids.
    payloads : sequence of ndarray, shape (m, L_c) of uint8
        Each channel's message data.
    log_ns : ndarray of int64, shape (m,)
        Log (and publish) time of each sample [ns].
    seq0 : int
        Sequence number of the first sample.

    Returns
    -------
    tuple
        The records' bytes, and per channel the offset of each of its messages in them.
    """
    m = log_ns.shape[0]
    fields = []
    for j, p in enumerate(payloads):
        fields += [
            (f"op{j}", "u1"),
            (f"len{j}", "<u8"),
            (f"ch{j}", "<u2"),
            (f"seq{j}", "<u4"),
            (f"log{j}", "<u8"),
            (f"pub{j}", "<u8"),
            (f"data{j}", "u1", (p.shape[1],)),
        ]
    rec = np.empty(m, dtype=np.dtype(fields))
    seq = (seq0 + np.arange(m)).astype(np.uint32)
    offsets, base = [], 0
    for j, (c, p) in enumerate(zip(channels, payloads)):
        rec[f"op{j}"] = Op.MESSAGE
        rec[f"len{j}"] = 22 + p.shape[1]
        rec[f"ch{j}"] = c
        rec[f"seq{j}"] = seq
        rec[f"log{j}"] = log_ns
        rec[f"pub{j}"] = log_ns
        rec[f"data{j}"] = p
        offsets.append(base + np.arange(m, dtype=np.uint64) * rec.dtype.itemsize)
        base += 31 + p.shape[1]
    return rec.tobytes(), offsets


class ChunkedFile:
    """An MCAP file written chunk by chunk (see the module docstring).

    Parameters
    ----------
    fh : binary file
        Open for writing, positioned at its start.
    profile, library : str
        The header's fields.
    compression : {"zstd", "lz4", ""}
        Chunk compression.
    """

    def __init__(self, fh: IO[bytes], *, profile: str, library: str, compression: str = "zstd") -> None:
        self.fh, self.compression = fh, compression
        self._compress: Callable[[Any], Any]
        if compression == "zstd":
            import zstandard

            self._compress = zstandard.ZstdCompressor(level=3).compress
        elif compression == "lz4":
            import lz4.frame

            self._compress = lz4.frame.compress
        else:
            self._compress = lambda b: b
        self._pos = 0
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_index: list[bytes] = []
        self._metadata_index: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._t0: int | None = None
        self._t1 = 0
        self._write(MAGIC + record(Op.HEADER, _s(profile) + _s(library)))

    def _write(self, b: bytes) -> None:
        self.fh.write(b)
        self._pos += len(b)

    def schema(self, sid: int, name: str, encoding: str, data: bytes) -> None:
        """Write a schema record (and keep it for the summary).

        Parameters
        ----------
        sid : int
            Schema id.
        name, encoding : str
            Schema name and encoding (``ros2msg``).
        data : bytes
            The schema text.
        """
        r = record(Op.SCHEMA, struct.pack("<H", sid) + _s(name) + _s(encoding) + struct.pack("<I", len(data)) + data)
        self._schemas.append(r)
        self._write(r)

    def channel(self, cid: int, sid: int, topic: str, encoding: str) -> None:
        """Write a channel record (and keep it for the summary).

        Parameters
        ----------
        cid, sid : int
            Channel id and its schema's id.
        topic, encoding : str
            Topic and message encoding (``cdr``).
        """
        r = record(Op.CHANNEL, struct.pack("<HH", cid, sid) + _s(topic) + _s(encoding) + _map({}))
        self._channels.append(r)
        self._counts[cid] = 0
        self._write(r)

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """Write a metadata record (indexed in the summary).

        Parameters
        ----------
        name : str
            Record name.
        values : dict of str to str
            Its string map.
        """
        r = record(Op.METADATA, _s(name) + _map(values))
        self._metadata_index.append(record(Op.METADATA_INDEX, struct.pack("<QQ", self._pos, len(r)) + _s(name)))
        self._write(r)

    def chunk(self, channels: Sequence[int], payloads: Sequence[np.ndarray], log_ns: np.ndarray, seq0: int) -> None:
        """Write one chunk of ``len(log_ns)`` samples and its message indexes.

        Parameters
        ----------
        channels, payloads, log_ns, seq0
            As :func:`message_block`.
        """
        m = int(log_ns.shape[0])
        if m == 0:
            return
        records, offsets = message_block(channels, payloads, log_ns, seq0)
        data = self._compress(records)
        t0, t1 = int(log_ns[0]), int(log_ns[-1])
        body = (
            struct.pack("<QQQI", t0, t1, len(records), zlib.crc32(records))
            + _s(self.compression)
            + struct.pack("<Q", len(data))
            + data
        )
        start = self._pos
        rec = record(Op.CHUNK, body)
        self._write(rec)
        index_start = self._pos
        index_offsets = []
        ts = log_ns.astype(np.uint64)
        for c, off in zip(channels, offsets):
            entries = np.empty((m, 2), dtype="<u8")
            entries[:, 0] = ts
            entries[:, 1] = off
            eb = entries.tobytes()
            index_offsets.append((c, self._pos))
            self._write(record(Op.MESSAGE_INDEX, struct.pack("<HI", c, len(eb)) + eb))
            self._counts[c] += m
        idx_map = b"".join(struct.pack("<HQ", c, o) for c, o in index_offsets)
        self._chunk_index.append(
            record(
                Op.CHUNK_INDEX,
                struct.pack("<QQQQ", t0, t1, start, len(rec))
                + struct.pack("<I", len(idx_map))
                + idx_map
                + struct.pack("<Q", self._pos - index_start)
                + _s(self.compression)
                + struct.pack("<QQ", len(data), len(records)),
            )
        )
        self._t0 = t0 if self._t0 is None else self._t0
        self._t1 = t1
        self.fh.flush()

    def close(self) -> None:
        """Write data end, the summary and the footer."""
        self._write(record(Op.DATA_END, struct.pack("<I", 0)))
        summary_start = self._pos
        offsets = []
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items())
        groups = [
            (Op.SCHEMA, self._schemas),
            (Op.CHANNEL, self._channels),
            (
                Op.STATISTICS,
                [
                    record(
                        Op.STATISTICS,
                        struct.pack(
                            "<QHIIIIQQ",
                            sum(self._counts.values()),
                            len(self._schemas),
                            len(self._channels),
                            0,
                            len(self._metadata_index),
                            len(self._chunk_index),
                            self._t0 or 0,
                            self._t1,
                        )
                        + struct.pack("<I", len(counts))
                        + counts,
                    )
                ],
            ),
            (Op.CHUNK_INDEX, self._chunk_index),
            (Op.METADATA_INDEX, self._metadata_index),
        ]
        for op, recs in groups:
            if recs:
                start = self._pos
                for r in recs:
                    self._write(r)
                offsets.append((op, start, self._pos - start))
        offset_start = self._pos
        for op, start, length in offsets:
            self._write(record(Op.SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length)))
        self._write(record(Op.FOOTER, struct.pack("<QQI", summary_start, offset_start, 0)) + MAGIC)
        self.fh.flush()
