"""Write a :class:`~fdtde.io.run.Run` as an fdtde MCAP log."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO

import numpy as np

from fdtde._util.version import __version__
from fdtde._util.errors import UsageError
from fdtde._util.atomic import atomic_output
from fdtde.io.mcap.logformat import (
    CDR_LE_HEADER,
    EXTRA_SCHEMA,
    EXTRA_TOPIC,
    FORMAT,
    FORMAT_VERSION,
    METADATA_NAME,
    SAMPLE_FIELDS,
    SAMPLES_SCHEMA,
    SAMPLES_TOPIC,
    schema_text,
)
from fdtde.io.mcap.records import ChunkedFile
from fdtde.io.run import CORE_SIGNALS, Run

#: a chunk is closed and flushed to disk after this much signal time ...
FLUSH_EVERY_S = 1.0
#: ... and at least this many samples: a reader pays per chunk (a day at 200 Hz in 1 s chunks is 86 400
#: of them; 5 s chunks read that log 1.3x faster, tests/benchmarks/test_long_log.py)
MIN_CHUNK_SAMPLES = 1000


def _payloads(columns: list[np.ndarray]) -> np.ndarray:
    # (T, 4 + 8·len(columns)) bytes: CDR little-endian header then float64 fields.
    T = columns[0].shape[0]
    block = np.empty((T, len(columns)), dtype="<f8")
    for j, c in enumerate(columns):
        block[:, j] = c
    header = np.broadcast_to(np.frombuffer(CDR_LE_HEADER, dtype=np.uint8), (T, 4))
    return np.concatenate([header, block.view(np.uint8).reshape(T, -1)], axis=1)


def _metadata_record(md: dict, period: float, start_ns: int) -> dict[str, str]:
    healthy = md.get("healthy")
    rec = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "software_version": str(md.get("software_version", __version__)),
        "start_ns": str(start_ns),
        "sample_period_s": repr(period),
        "healthy": {True: "true", False: "false", None: "unknown"}[None if healthy is None else bool(healthy)],
        "source": str(md.get("source", "unknown")),
    }
    for key in ("scenario", "seed"):
        if key in md:
            rec[key] = str(md[key])
    if isinstance(md.get("preset"), dict):
        rec["preset"] = str(md["preset"].get("name", ""))
    if isinstance(md.get("controller"), dict):
        rec["controller"] = str(md["controller"].get("name", ""))
    if isinstance(md.get("fault"), dict):
        for k, v in md["fault"].items():
            rec[f"fault_{k}"] = repr(v)
    rec["json"] = json.dumps(md, sort_keys=True, allow_nan=False)
    return rec


def write_run(
    run: Run, dest: str | Path | IO[bytes], *, extra: tuple[str, ...] | None = None, compression: str = "zstd"
) -> None:
    """Write ``run`` to an MCAP file.

    Parameters
    ----------
    run : Run
        Must hold every signal of :data:`~fdtde.io.run.CORE_SIGNALS`.
    dest : path or binary file
        A path is written atomically (temporary file, then rename); an open file is
        written as is (a recorder that must survive a crash passes its file).
    extra : tuple of str, optional
        Further signals to write on ``/fdtde/extra``; default every non-core signal.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.

    Notes
    -----
    A chunk is closed and flushed every :data:`FLUSH_EVERY_S` of signal and at least
    :data:`MIN_CHUNK_SAMPLES` samples (5 s at 200 Hz, 1 s at 1 kHz), so a crash while writing loses at
    most that much. A log too long for memory is written
    chunk by chunk with :class:`RunWriter` (``write_run`` is one chunk of it).
    """
    missing = [s for s in CORE_SIGNALS if s not in run.signals]
    if missing:
        raise UsageError(f"run lacks core signal(s) {', '.join(missing)}")
    if isinstance(dest, (str, Path)):
        with atomic_output(dest) as fh:
            _one(run, fh, extra, compression)
    else:
        _one(run, dest, extra, compression)


def _one(run: Run, fh: IO[bytes], extra, compression: str) -> None:
    w = RunWriter(
        fh,
        metadata=run.metadata,
        start_ns=run.start_ns,
        period=run.sample_period,
        extra=extra if extra is not None else tuple(k for k in run.signals if k not in CORE_SIGNALS),
        compression=compression,
    )
    w.write(run)
    w.close()


class RunWriter:
    """An fdtde MCAP log written chunk by chunk: memory holds one chunk, whatever the log's length.

    The MCAP records are built by :class:`~fdtde.io.mcap.records.ChunkedFile` (one NumPy record
    array a chunk); an MCAP chunk is closed every :data:`FLUSH_EVERY_S` of signal, and at least
    every :data:`MIN_CHUNK_SAMPLES` samples. The samples and the extra signals of the same samples go in
    chunks of their own, side by side (a reader of the core signals skips the extras' chunks).

    Parameters
    ----------
    fh : binary file
        Open for writing (:func:`~fdtde._util.atomic.atomic_output` for a path).
    metadata : dict
        The log's metadata (written first, so that a reader knows it before the samples).
    start_ns : int
        Absolute time of the first sample [ns].
    period : float
        Sample period [s] (recorded in the metadata).
    extra : tuple of str
        Non-core signals every chunk carries, on ``/fdtde/extra``.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    """

    def __init__(
        self,
        fh: IO[bytes],
        *,
        metadata: dict,
        start_ns: int = 0,
        period: float = float("nan"),
        extra: tuple[str, ...] = (),
        compression: str = "zstd",
    ) -> None:
        comp = {"zstd": "zstd", "lz4": "lz4", "none": ""}.get(compression)
        if comp is None:
            raise UsageError(f"unknown compression {compression!r} (zstd, lz4, none)")
        self.start_ns, self.extra, self.period = int(start_ns), tuple(extra), float(period)
        self._f = ChunkedFile(fh, profile="ros2", library=f"fdtde {__version__}", compression=comp)
        self._f.metadata(METADATA_NAME, _metadata_record(metadata, self.period, self.start_ns))
        self._f.schema(1, SAMPLES_SCHEMA, "ros2msg", schema_text(SAMPLE_FIELDS, SAMPLES_SCHEMA).encode())
        self._f.channel(1, 1, SAMPLES_TOPIC, "cdr")
        self._cids = [1]
        if self.extra:
            self._f.schema(2, EXTRA_SCHEMA, "ros2msg", schema_text(self.extra, EXTRA_SCHEMA).encode())
            self._f.channel(2, 2, EXTRA_TOPIC, "cdr")
            self._cids.append(2)
        self._k = 0
        p = self.period if math.isfinite(self.period) and self.period > 0 else FLUSH_EVERY_S
        self._per_flush = max(MIN_CHUNK_SAMPLES, int(math.floor(FLUSH_EVERY_S / p)))
        self._pending: list[tuple[np.ndarray, list[np.ndarray]]] = []

    def write(self, run: Run) -> None:
        """Append the log's next chunk (its ``time`` is the log's time).

        Parameters
        ----------
        run : Run
            The chunk, with the core signals and the writer's ``extra`` ones.
        """
        missing = [s for s in CORE_SIGNALS if s not in run.signals]
        if missing:
            raise UsageError(f"run lacks core signal(s) {', '.join(missing)}")
        missing = [s for s in self.extra if s not in run.signals]
        if missing:
            raise UsageError(f"chunk lacks signal(s) {', '.join(missing)} of the log's first chunk")
        times = np.asarray(run.time, dtype=float)
        log_ns = self.start_ns + np.round(times * 1e9).astype(np.int64)
        payloads = [_payloads([times] + [run.signals[s] for s in CORE_SIGNALS])]
        if self.extra:
            payloads.append(_payloads([run.signals[s] for s in self.extra]))
        self._pending.append((log_ns, payloads))
        have = sum(x[0].size for x in self._pending)
        # MCAP chunks close at multiples of per_flush samples of the whole log
        full = ((self._k + have) // self._per_flush) * self._per_flush - self._k
        if full > 0:
            ns, pl = self._take()
            a = 0
            while a < full:
                b = a + min(self._per_flush - (self._k % self._per_flush), full - a)
                self._chunks([p[a:b] for p in pl], ns[a:b])
                self._k += b - a
                a = b
            if a < ns.size:
                self._pending = [(ns[a:], [p[a:] for p in pl])]

    def _chunks(self, payloads: list[np.ndarray], ns: np.ndarray) -> None:
        # one chunk a channel over the same samples: a reader of the core signals skips the extras'
        for cid, p in zip(self._cids, payloads):
            self._f.chunk([cid], [p], ns, self._k)

    def _take(self) -> tuple[np.ndarray, list[np.ndarray]]:
        ns = np.concatenate([x[0] for x in self._pending])
        pl = [np.concatenate([x[1][j] for x in self._pending]) for j in range(len(self._cids))]
        self._pending = []
        return ns, pl

    def close(self) -> None:
        """Write the last samples, the summary and the footer."""
        if self._pending:
            ns, pl = self._take()
            self._chunks(pl, ns)
            self._k += ns.size
        self._f.close()
