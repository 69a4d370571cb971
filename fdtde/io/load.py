"""One entry point for every command that reads a log: fdtde's own MCAP, or any log through a map."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


from fdtde._util.errors import InputError
from fdtde.io.mcap_reader import read_run
from fdtde.io.signalmap import SignalMap, load_map
from fdtde.io.run import Run


@dataclass
class LoadReport:
    """How a log was read: the map, the resampling, and what salvage recovered."""

    path: str
    map: str | None = None
    ingest: dict[str, Any] = field(default_factory=dict)
    salvage: dict[str, Any] = field(default_factory=dict)

    @property
    def lossy(self) -> bool:
        """True when salvage had to drop data."""
        return bool(self.salvage.get("lossy"))


def load_log(path: str | Path, *, map: str | Path | SignalMap | None = None, preset: str | None = None,
             repair: bool = False, salvage: bool = False) -> Run:
    """Read ``path`` into a :class:`Run` (uniform samples in SI, metadata).

    Parameters
    ----------
    path : path
        An fdtde MCAP log, or (with ``map``) an MCAP, CSV, MAT or TDMS log of another tool, or a
        rosbag2 bag directory (MCAP or SQLite storage, split files joined in order).
    map : path or SignalMap, optional
        Where the signals are in a foreign log.
    preset : str, optional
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
    map_file = map
    if Path(path).is_dir() and map_file is None:
        from fdtde.io.rosbag2 import bag_layout
        bag_layout(path)                                 # says what a directory that is not a bag lacks
        raise InputError("a rosbag2 bag is read through a signal map saying which topics hold the "
                         "signals: pass --map FILE (e.g. datasets/maps/ros2-bench.toml)", path=path)
    path = Path(path)
    report = LoadReport(path=str(path))
    if map_file is None:
        run = read_run(path, salvage=salvage)
        report.salvage = run.metadata.pop("_salvage", {})
        run.report = report
        return run
    smap = map_file if isinstance(map_file, SignalMap) else load_map(map_file)
    # the chunked reading read to its end: a whole read and a chunked one cannot differ
    from fdtde.io.mapped_chunks import open_mapped
    return open_mapped(path, smap, preset=preset, repair=repair, salvage=salvage, report=report).read()
