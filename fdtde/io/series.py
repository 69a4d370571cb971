"""Write time series (residuals, detections, runs) as CSV, Parquet or an fdtde MCAP log.

The format follows the output's extension; an extension a command cannot write is
refused with the list of those it can. Every file is written atomically.

* ``.csv``: a header line, then one row per sample; floats in the shortest form that
  reads back to the same double (pyarrow's C++ writer: ~2 M rows/s, where pandas'
  ``to_csv`` formats ~50 k rows/s).
* ``.parquet``: one column per signal, float64, snappy-compressed (pyarrow).
* ``.mcap``: fdtde's log format (:mod:`fdtde.io.mcap.writer`): the run's own signals on
  ``/eha/samples`` and the series as extra channels on ``/fdtde/extra``, so that
  Foxglove and PlotJuggler plot the residual beside the measurements.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from fdtde._util.atomic import atomic_output
from fdtde._util.errors import UsageError
from fdtde.io.run import Run

SERIES_FORMATS = (".csv", ".parquet", ".mcap")


def output_format(path: str | Path, allowed: Sequence[str] = SERIES_FORMATS) -> str:
    """The format of an output path, by its extension, refusing those not in ``allowed``.

    Parameters
    ----------
    path : str or Path
        The output file.
    allowed : sequence of str
        Extensions (with the dot) the caller can write.

    Returns
    -------
    str
        The extension, lower case.

    Raises
    ------
    UsageError
        Any other extension.
    """
    ext = Path(path).suffix.lower()
    if ext not in allowed:
        raise UsageError(
            f"{path}: cannot write {ext or 'a file without extension'} here; use one of {', '.join(allowed)}"
        )
    return ext


def write_series(
    path: str | Path,
    columns: Mapping[str, np.ndarray],
    *,
    run: Run | None = None,
    allowed: Sequence[str] = SERIES_FORMATS,
) -> str:
    """Write named columns of equal length to ``path`` in the format of its extension.

    Parameters
    ----------
    path : str or Path
        ``.csv``, ``.parquet`` or ``.mcap``.
    columns : mapping of str to ndarray
        The series; the first is the time [s] for CSV and Parquet.
    run : Run, optional
        The log the series belong to; required for ``.mcap`` (its signals are written too,
        the series beside them on ``/fdtde/extra``).
    allowed : sequence of str
        Extensions the caller accepts.

    Returns
    -------
    str
        The format written (the extension).
    """
    with SeriesWriter(path, allowed=allowed) as w:  # one chunk
        w.write(columns, run=run)
    return w.format


class SeriesWriter:
    """Series written chunk by chunk to CSV, Parquet or MCAP (a context manager; atomic on exit).

    A chunk's columns are appended as CSV rows, a Parquet row group, or MCAP chunks beside the
    log's own signals; memory holds one chunk. Leaving the ``with`` block by an exception leaves
    no file behind.

    Parameters
    ----------
    path : str or Path
        ``.csv``, ``.parquet`` or ``.mcap``.
    allowed : sequence of str
        Extensions the caller accepts.
    """

    def __init__(self, path: str | Path, *, allowed: Sequence[str] = SERIES_FORMATS) -> None:
        self.path = Path(path)
        self.format = output_format(path, allowed)
        self._out: Any = None
        self._fh: Any = None
        self._sink: Any = None

    def __enter__(self) -> "SeriesWriter":
        self._out = atomic_output(self.path, "wb")
        self._fh = self._out.__enter__()
        return self

    def write(self, columns: Mapping[str, np.ndarray], *, run: Run | None = None) -> None:
        """Append the next chunk.

        Parameters
        ----------
        columns : mapping of str to ndarray
            The chunk's series (the same names every chunk).
        run : Run, optional
            The chunk of the log they belong to (needed for ``.mcap``).
        """
        if self.format == ".mcap":
            if run is None:
                raise UsageError(f"{self.path}: an MCAP output needs the log the series belong to")
            extra = {k: np.asarray(v, dtype=float) for k, v in columns.items() if k != "t"}
            chunk = Run(time=run.time, signals={**run.signals, **extra}, metadata=run.metadata, start_ns=run.start_ns)
            if self._sink is None:
                from fdtde.io.mcap.writer import RunWriter
                from fdtde.io.run import CORE_SIGNALS

                period = run.metadata.get("sample_period_s", chunk.sample_period)
                self._sink = RunWriter(
                    self._fh,
                    metadata=run.metadata,
                    start_ns=run.start_ns,
                    period=float(period),
                    extra=tuple(k for k in chunk.signals if k not in CORE_SIGNALS),
                )
            self._sink.write(chunk)  # every non-core signal goes on /fdtde/extra
            return
        import pyarrow as pa

        table = pa.table({k: np.asarray(v) for k, v in columns.items()})
        if self.format == ".parquet":
            if self._sink is None:
                import pyarrow.parquet as pq

                self._sink = pq.ParquetWriter(self._fh, table.schema, compression="snappy", use_dictionary=False)
            self._sink.write_table(table)
            return
        if self._sink is None:
            self._fh.write((",".join(table.column_names) + "\n").encode())
            self._sink = True
        for text in _csv_blocks(table):
            self._fh.write(text)

    def __exit__(self, *exc) -> None:
        try:
            if exc[0] is None and self._sink is not None and self._sink is not True:
                self._sink.close()
        finally:
            self._out.__exit__(*exc)


#: rows per CSV block; blocks are formatted on two threads and written in order
CSV_BLOCK_ROWS = 100_000


def _csv_blocks(table):
    """CSV text of ``table`` (no header) block by block, formatted two at a time (pyarrow frees the GIL)."""
    import io
    from concurrent.futures import ThreadPoolExecutor

    import pyarrow.csv as pc

    opts = pc.WriteOptions(include_header=False, quoting_style="none")

    def fmt(start: int) -> bytes:
        out = io.BytesIO()
        pc.write_csv(table.slice(start, CSV_BLOCK_ROWS), out, opts)
        return out.getvalue()

    starts = range(0, table.num_rows, CSV_BLOCK_ROWS)
    if len(starts) < 2:
        yield from map(fmt, starts)
        return
    with ThreadPoolExecutor(2) as ex:  # two blocks in flight, written in order
        pending = [ex.submit(fmt, s) for s in starts[:2]]
        for nxt in starts[2:]:
            yield pending.pop(0).result()
            pending.append(ex.submit(fmt, nxt))
        for f in pending:
            yield f.result()
