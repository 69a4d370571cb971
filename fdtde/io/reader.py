"""One entry point for every command that reads a log: :func:`open_log` chooses the reader once.

fdtde's own MCAP logs are streamed chunk by chunk (:mod:`fdtde.io.chunks`), or read whole by the
reference reader where the streamed one does not apply (salvage, unchunked files); a log of
another tool goes through its signal map (:mod:`fdtde.io.foreign.mapped`). :func:`load_log` is
``open_log(...).read()`` for every format: a whole read and a chunked one cannot differ.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fdtde._util.errors import FdtdeError, InputError
from fdtde._util.location import Remote, as_path, local_copy
from fdtde.io.chunks import CHUNK_SAMPLES, LogChunks
from fdtde.io.mcap.index import mcap_index
from fdtde.io.mcap.streamed import streamed_log
from fdtde.io.foreign.mapped import open_mapped
from fdtde.io.mcap.reader import check_memory, read_run
from fdtde.io.report import LoadReport
from fdtde.io.run import Run
from fdtde.io.foreign.signalmap import SignalMap, load_map


def open_log(
    path: str | Path | Remote,
    *,
    map: Any = None,
    preset: Any = None,
    repair: bool = False,
    salvage: bool = False,
    samples: int = CHUNK_SAMPLES,
    extra: bool = True,
) -> LogChunks:
    """Open a log for chunked processing.

    Parameters
    ----------
    path : path
        As :func:`load_log`.
    map, preset, repair, salvage
        As :func:`load_log`.
    samples : int
        About this many samples per chunk.
    extra : bool
        Read the signals beyond :data:`~fdtde.io.run.CORE_SIGNALS` (a simulated log's ground truth);
        False reads an fdtde MCAP log's core signals only, which is faster (detection needs no more).

    Returns
    -------
    LogChunks

    Raises
    ------
    InputError
        As :func:`load_log`; a streamed log can also raise while its chunks are
        read (a corrupt chunk, a time stamp that goes backwards).
    """
    p = as_path(path)
    if isinstance(p, Remote):
        return _open_remote(p, map=map, preset=preset, repair=repair, salvage=salvage, samples=samples, extra=extra)
    if map is None and not salvage and p.is_file():
        index = mcap_index(p)
        log = None if index is None else streamed_log(p, index, samples, LoadReport(path=str(p)), extra)
        if log is not None:
            return log
    if map is not None:
        smap = map if isinstance(map, SignalMap) else load_map(map)
        return open_mapped(p, smap, preset=preset, repair=repair, salvage=salvage, samples=samples)
    if p.is_dir():
        from fdtde.io.foreign.rosbag2 import bag_layout

        bag_layout(p)  # says what a directory that is not a bag lacks
        raise InputError(
            "a rosbag2 bag is read through a signal map saying which topics hold the "
            "signals: pass --map FILE (map= in Python; e.g. datasets/maps/ros2-bench.toml)",
            path=p,
        )
    _needs_a_map(p)
    # what the streamed reader does not take (salvage, unchunked files, a damaged index): the
    # whole-file reference reader, which also words what is wrong with a bad file
    run = read_run(p, salvage=salvage)
    run.report = LoadReport(path=str(p), salvage=run.metadata.pop("_salvage", {}))
    return LogChunks.of_run(run, p, samples)


_KIND_NAMES = {"csv": "CSV", "mat5": "MATLAB", "mat73": "MATLAB v7.3", "tdms": "TDMS"}


def _needs_a_map(p: Path) -> None:
    """Refuse a CSV, MAT or TDMS file read without a map, saying which maps fdtde ships for it."""
    if not p.is_file() or p.suffix.lower() == ".mcap" or p.stat().st_size == 0:
        return  # the MCAP reader words what is wrong with those
    from fdtde.io.foreign.signalmap import shipped_map_hint
    from fdtde.io.foreign.sources import sniff

    try:
        kind = sniff(p)
    except InputError:
        return
    if kind in _KIND_NAMES:
        raise InputError(
            f"a {_KIND_NAMES[kind]} file is read through a signal map saying which columns hold the signals: "
            f"pass --map FILE (map= in Python); fdtde ships {shipped_map_hint('columns')}",
            path=p,
        )


def _open_remote(p: Remote, *, map: Any, salvage: bool, samples: int, extra: bool, **kw: Any) -> LogChunks:
    """A log in an object store: an fdtde MCAP log by range requests, anything else from a local copy."""
    if not p.exists():
        raise InputError("no such object in the store", path=p)
    if map is None and not salvage and p.is_file():
        index = mcap_index(p)
        log = None if index is None else streamed_log(p, index, samples, LoadReport(path=str(p)), extra)
        if log is not None:
            return log
    local = local_copy(p)
    try:
        log = open_log(local, map=map, salvage=salvage, samples=samples, extra=extra, **kw)
    except FdtdeError as exc:  # named as the user named it, not as the copy
        raise type(exc)(exc.message.replace(str(local), str(p)), path=p if exc.path else None) from None
    log.path = p
    if log.report is not None:
        log.report.path = str(p)
    return log


def load_log(
    path: str | Path | Remote,
    *,
    map: str | Path | SignalMap | None = None,
    preset: Any = None,
    repair: bool = False,
    salvage: bool = False,
) -> Run:
    """Read ``path`` into a :class:`Run` (uniform samples in SI, metadata).

    Parameters
    ----------
    path : path or URL
        An fdtde MCAP log, or (with ``map``) an MCAP, CSV, MAT or TDMS log of another tool, or a
        rosbag2 bag directory (MCAP or SQLite storage, split files joined in order); or any of
        these in an object store (``s3://bucket/key``, any fsspec URL: :mod:`fdtde._util.location`),
        an fdtde MCAP log read there by range requests, the others from a local copy.
    map : path or SignalMap, optional
        Where the signals are in a foreign log.
    preset : str or Preset, optional
        Model for a log without fdtde metadata (default ``paper``): supply pressure and stroke
        for the plausibility checks, and the model of the residual.
    repair : bool
        Drop repeated, backward and non-finite samples and bridge short gaps (counted).
    salvage : bool
        Recover the complete chunks of a cut-short MCAP file.

    Returns
    -------
    Run
        With :attr:`Run.report` saying how it was read (``report.lossy`` after a lossy salvage).

    Raises
    ------
    InputError
        Missing, unreadable, malformed or implausible log.
    """
    log = open_log(path, map=map, preset=preset, repair=repair, salvage=salvage)
    if log.streamed and map is None:
        p = as_path(path)
        check_memory(p, p.stat().st_size)  # type: ignore[arg-type]  # refused as the whole-file reader refuses
    return log.read()
