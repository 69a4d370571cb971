"""The residual of a log given as a path, a Run or chunks: in memory (:func:`residual`) or to a file
chunk by chunk (:func:`write_residual`, ``fdtde residual -o``; memory holds one chunk)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import Residual, ResidualStream, compute_residual, model_of, resolve_estimator
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.io.series import SeriesWriter
from fdtde.io.source import ReadOptions, source_path
from fdtde.model.params import Preset


def residual(
    run: Run | LogChunks | str | Path,
    *,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    read: ReadOptions | dict[str, Any] | None = None,
) -> Residual:
    """ψ = [y, ẏ, ÿ] (SOED, eq. 18) and the TDE residual δ̂ (eq. 20-22) of a log, offline.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        A log (a path is read whole).
    preset : str or Preset, optional
        Model; default the log's own (its metadata), else ``paper``.
    estimator : ResidualEstimator or dict, optional
        SOED and ψ3 settings; default the log's own, else the defaults; a dict (``psi3_tc``,
        ``lipschitz``, ...) changes only those settings of the log's own.
    read : ReadOptions or dict, optional
        How a path is read (``map`` for a log of another tool, ``repair``, ``salvage``;
        :class:`~fdtde.io.source.ReadOptions`); the preset defaults to ``preset``.

    Returns
    -------
    Residual
        ``time, psi, delta_hat, p_l``; ``to_dataframe()`` gives ``t, psi1, psi2, psi3, delta_hat``.
    """
    r = ReadOptions.of(read, preset=preset).run(run)
    return compute_residual(r, preset=preset, estimator=estimator, path=source_path(run))


def write_residual(
    run: Run | LogChunks | str | Path,
    output: str | Path,
    *,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    read: ReadOptions | dict[str, Any] | None = None,
) -> dict[str, Any]:
    """ψ and δ̂ of a log written to CSV, Parquet or MCAP chunk by chunk (``fdtde residual``).

    Memory holds one chunk: a day-long log is written in bounded memory. The columns are those
    of :meth:`Residual.to_dataframe`; an MCAP output carries the log's signals beside them.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log (a path is opened chunk by chunk).
    output : str or Path
        ``.csv``, ``.parquet`` or ``.mcap``.
    preset, estimator, read
        As :func:`residual` (through a map, ``preset`` is the model the log is read with).

    Returns
    -------
    dict
        ``input``, ``output``, ``format``, ``samples``, ``max_abs_delta_hat``.
    """
    opts = ReadOptions.of(read, preset=preset)
    explicit = preset if opts.map is None else None
    return write_residual_file(opts.chunks(run), output, preset=explicit, estimator=estimator, path=source_path(run))


def write_residual_file(
    log: LogChunks,
    output: str | Path,
    *,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    path: str | None = None,
) -> dict[str, Any]:
    """Write the residual of ``log`` to ``output`` (CSV, Parquet or MCAP), one chunk at a time.

    Parameters
    ----------
    log : LogChunks
        The log.
    output : str or Path
        ``.csv``, ``.parquet`` or ``.mcap`` (written atomically); an MCAP output carries the log's
        signals beside the residual's columns ``t, psi1, psi2, psi3, delta_hat``.
    preset : str or Preset, optional
        An explicit model; default the log's own (a log read through a map carries its preset).
    estimator : ResidualEstimator or dict, optional
        As :func:`fdtde.estimation.residual.resolve_estimator`.
    path : str, optional
        The log's file, named in errors and in the result.

    Returns
    -------
    dict
        ``input``, ``output``, ``format``, ``samples``, ``max_abs_delta_hat``.
    """
    model = model_of(log, preset)
    rs = ResidualStream(model, resolve_estimator(estimator, log, model, explicit=preset is not None), path=path)
    n, peak = 0, 0.0
    with SeriesWriter(output) as w:
        for chunk in log:
            res = rs.push(chunk)
            w.write(
                {
                    "t": res.time,
                    "psi1": res.psi[:, 0],
                    "psi2": res.psi[:, 1],
                    "psi3": res.psi[:, 2],
                    "delta_hat": res.delta_hat,
                },
                run=chunk,
            )
            n += res.time.size
            if res.time.size:
                peak = max(peak, float(np.max(np.abs(res.delta_hat))))
    return {
        "input": path,
        "output": str(output),
        "format": w.format.lstrip("."),
        "samples": n,
        "max_abs_delta_hat": peak,
    }
