"""Write a :class:`~fdtde.io.run.Run` as an fdtde MCAP log."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO

import numpy as np
from mcap.writer import CompressionType, Writer

from fdtde._util.version import __version__
from fdtde._util.errors import UsageError
from fdtde._util.atomic import atomic_output
from fdtde.io.logformat import (CDR_LE_HEADER, EXTRA_SCHEMA, EXTRA_TOPIC, FORMAT,
                                FORMAT_VERSION, METADATA_NAME, SAMPLE_FIELDS, SAMPLES_SCHEMA,
                                SAMPLES_TOPIC, schema_text)
from fdtde.io.run import CORE_SIGNALS, Run

#: a chunk is closed and flushed to disk after this much signal time
FLUSH_EVERY_S = 1.0


def _payloads(columns: list[np.ndarray]) -> np.ndarray:
    # (T, 4 + 8·len(columns)) bytes: CDR little-endian header then float64 fields.
    T = columns[0].shape[0]
    block = np.empty((T, len(columns)), dtype="<f8")
    for j, c in enumerate(columns):
        block[:, j] = c
    header = np.broadcast_to(np.frombuffer(CDR_LE_HEADER, dtype=np.uint8), (T, 4))
    return np.concatenate([header, block.view(np.uint8).reshape(T, -1)], axis=1)


def _metadata_record(run: Run, start_ns: int) -> dict[str, str]:
    md = run.metadata
    rec = {"format": FORMAT, "format_version": FORMAT_VERSION,
           "software_version": str(md.get("software_version", __version__)),
           "start_ns": str(start_ns), "sample_period_s": repr(run.sample_period),
           "healthy": {True: "true", False: "false", None: "unknown"}[run.healthy],
           "source": str(md.get("source", "unknown"))}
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


def write_run(run: Run, dest: str | Path | IO[bytes], *, extra: tuple[str, ...] | None = None,
              compression: str = "zstd") -> None:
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
    A chunk is closed and flushed every :data:`FLUSH_EVERY_S` of signal, so a
    crash while writing loses at most that much.
    """
    missing = [s for s in CORE_SIGNALS if s not in run.signals]
    if missing:
        raise UsageError(f"run lacks core signal(s) {', '.join(missing)}")
    if extra is None:
        extra = tuple(k for k in run.signals if k not in CORE_SIGNALS)
    if isinstance(dest, (str, Path)):
        with atomic_output(dest) as fh:
            _write(run, fh, extra, compression)
    else:
        _write(run, dest, extra, compression)


def _write(run: Run, fh: IO[bytes], extra: tuple[str, ...], compression: str) -> None:
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}.get(compression)
    if comp is None:
        raise UsageError(f"unknown compression {compression!r} (zstd, lz4, none)")
    times = np.asarray(run.time, dtype=float)
    start_ns = int(run.start_ns)
    log_ns = start_ns + np.round(times * 1e9).astype(np.int64)
    writer = Writer(fh, chunk_size=8 << 20, compression=comp)
    writer.start(profile="ros2", library=f"fdtde {__version__}")
    writer.add_metadata(METADATA_NAME, _metadata_record(run, start_ns))
    topics = []
    sid = writer.register_schema(SAMPLES_SCHEMA, "ros2msg",
                                 schema_text(SAMPLE_FIELDS, SAMPLES_SCHEMA).encode())
    cid = writer.register_channel(SAMPLES_TOPIC, "cdr", sid)
    topics.append((cid, _payloads([times] + [run.signals[s] for s in CORE_SIGNALS])))
    if extra:
        xid = writer.register_schema(EXTRA_SCHEMA, "ros2msg",
                                     schema_text(tuple(extra), EXTRA_SCHEMA).encode())
        xcid = writer.register_channel(EXTRA_TOPIC, "cdr", xid)
        topics.append((xcid, _payloads([run.signals[s] for s in extra])))
    period = run.sample_period if len(run) > 1 else FLUSH_EVERY_S
    per_flush = max(1, int(math.floor(FLUSH_EVERY_S / period))) if period > 0 else 1
    rows = [[bytes(r) for r in payload] for _, payload in topics]
    for k in range(len(times)):
        t = int(log_ns[k])
        for (cid_k, _), r in zip(topics, rows):
            writer.add_message(cid_k, log_time=t, publish_time=t, data=r[k], sequence=k)
        if (k + 1) % per_flush == 0:
            writer.flush()
    writer.finish()
