"""Write time series (residuals, detections, runs) as CSV, Parquet or an fdtde MCAP log.

The format follows the output's extension; an extension a command cannot write is
refused with the list of those it can. Every file is written atomically.

* ``.csv``: a header line, then one row per sample; floats in the shortest form that
  reads back to the same double (pyarrow's C++ writer: ~2 M rows/s, where pandas'
  ``to_csv`` formats ~50 k rows/s).
* ``.parquet``: one column per signal, float64, snappy-compressed (pyarrow).
* ``.mcap``: fdtde's log format (:mod:`fdtde.io.mcap_writer`): the run's own signals on
  ``/eha/samples`` and the series as extra channels on ``/fdtde/extra``, so that
  Foxglove and PlotJuggler plot the residual beside the measurements.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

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
        raise UsageError(f"{path}: cannot write {ext or 'a file without extension'} here; "
                         f"use one of {', '.join(allowed)}")
    return ext


def write_series(path: str | Path, columns: Mapping[str, np.ndarray], *, run: Run | None = None,
                 allowed: Sequence[str] = SERIES_FORMATS) -> str:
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
    ext = output_format(path, allowed)
    if ext == ".mcap":
        if run is None:
            raise UsageError(f"{path}: an MCAP output needs the log the series belong to")
        from fdtde.io.mcap_writer import write_run
        extra = {k: np.asarray(v, dtype=float) for k, v in columns.items() if k != "t"}
        out = Run(time=run.time, signals={**run.signals, **extra}, metadata=run.metadata,
                  start_ns=run.start_ns)
        write_run(out, path)                                # every non-core signal goes on /fdtde/extra
        return ext
    import pyarrow as pa
    table = pa.table({k: np.asarray(v) for k, v in columns.items()})
    with atomic_output(path, "wb") as fh:
        if ext == ".parquet":
            import pyarrow.parquet as pq
            pq.write_table(table, fh, compression="snappy", use_dictionary=False)
        else:
            fh.write((",".join(table.column_names) + "\n").encode())
            for text in _csv_blocks(table):
                fh.write(text)
    return ext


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
    with ThreadPoolExecutor(2) as ex:               # two blocks in flight, written in order
        pending = [ex.submit(fmt, s) for s in starts[:2]]
        for nxt in starts[2:]:
            yield pending.pop(0).result()
            pending.append(ex.submit(fmt, nxt))
        for f in pending:
            yield f.result()
