"""How a log reaches a function: :class:`ReadOptions` and the one place a path, a Run or chunks become a log.

Every function of the API that takes a log takes a :class:`~fdtde.io.run.Run` (in memory), a
:class:`~fdtde.io.chunks.LogChunks` (an open log, :func:`fdtde.io.reader.open_log`) or a path
or URL, and one ``read=`` saying how a path is read: a signal map for a log of another tool,
the preset a log without fdtde metadata is read with, repair, salvage. A Run or an open log
was read already: the options do not apply to it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdtde._util.errors import UsageError
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run


@dataclass(frozen=True)
class ReadOptions:
    """How a path is read (:func:`fdtde.load_log`'s keywords, once for every function).

    Parameters
    ----------
    map : str, Path or SignalMap, optional
        Where the signals are in a log of another tool (a TOML file or a shipped map's name:
        ``real-eha``, ``csv-bench``, ``ros2-bench``...).
    preset : str or Preset, optional
        The model a log without fdtde metadata is read with (supply pressure and stroke for the
        plausibility checks, and the residual's model); default the function's own ``preset``
        (or the calibration's), else the map's, else ``paper``.
    repair : bool
        Drop repeated, backward and non-finite samples and bridge short gaps (counted).
    salvage : bool
        Recover the complete chunks of a cut-short MCAP file.
    """

    map: Any = None
    preset: Any = None
    repair: bool = False
    salvage: bool = False

    @classmethod
    def of(cls, read: "ReadOptions | Mapping[str, Any] | None", *, preset: Any = None) -> "ReadOptions":
        """``read`` as options (a dict names some of them), the preset defaulting to ``preset``.

        Parameters
        ----------
        read : ReadOptions, dict or None
            The caller's options.
        preset : str or Preset, optional
            The function's model, used to read a foreign log when ``read`` names none.

        Returns
        -------
        ReadOptions

        Raises
        ------
        UsageError
            A dict with a key that is not an option, or a value of another type.
        """
        if read is None:
            opts = cls()
        elif isinstance(read, ReadOptions):
            opts = read
        elif isinstance(read, Mapping):
            names = {f.name for f in dataclasses.fields(cls)}
            unknown = sorted(set(read) - names)
            if unknown:
                raise UsageError(
                    f"read= has no option {', '.join(map(repr, unknown))} (it has {', '.join(sorted(names))})"
                )
            opts = cls(**read)
        else:
            raise UsageError(f"read= is a ReadOptions or a dict, not a {type(read).__name__}")
        if opts.preset is None and preset is not None:
            opts = dataclasses.replace(opts, preset=preset)
        return opts

    def log(self, source: Any, *, extra: bool = True) -> "Run | LogChunks":
        """A Run or an open log as it is, a path or URL opened (:func:`fdtde.io.reader.open_log`).

        Parameters
        ----------
        source : Run, LogChunks, str, Path or URL
            The log.
        extra : bool
            Read the signals beyond the core ones (a simulated log's ground truth).

        Returns
        -------
        Run or LogChunks

        Raises
        ------
        UsageError
            ``source`` is none of these.
        InputError
            As :func:`fdtde.io.reader.open_log`.
        """
        from fdtde._util.location import Remote
        from fdtde.io.reader import open_log

        if isinstance(source, (Run, LogChunks)):
            return source
        if isinstance(source, (str, Path, Remote)):
            return open_log(
                source, map=self.map, preset=self.preset, repair=self.repair, salvage=self.salvage, extra=extra
            )
        raise UsageError(f"a log is a path, a Run or an open log (fdtde.open_log), not a {type(source).__name__}")

    def chunks(self, source: Any, *, extra: bool = True) -> LogChunks:
        """The log as chunks: an open log as it is, a Run cut into chunks, a path opened.

        Parameters
        ----------
        source : Run, LogChunks, str, Path or URL
            The log.
        extra : bool
            As :meth:`log`.

        Returns
        -------
        LogChunks
        """
        log = self.log(source, extra=extra)
        return LogChunks.of_run(log, source_path(source) or "") if isinstance(log, Run) else log

    def run(self, source: Any) -> Run:
        """The log in memory: a Run as it is, an open log read, a path read whole (:func:`fdtde.io.reader.load_log`).

        Parameters
        ----------
        source : Run, LogChunks, str, Path or URL
            The log.

        Returns
        -------
        Run

        Raises
        ------
        InputError
            As :func:`fdtde.io.reader.load_log` (a log too large to hold whole is refused).
        """
        if isinstance(source, Run):
            return source
        if isinstance(source, LogChunks):
            return source.read()
        from fdtde._util.location import Remote
        from fdtde.io.reader import load_log

        if not isinstance(source, (str, Path, Remote)):
            self.log(source)  # refused, naming what it is
        return load_log(source, map=self.map, preset=self.preset, repair=self.repair, salvage=self.salvage)


def source_path(source: Any) -> str | None:
    """The path a result names: the file given, an open log's file, None for a Run in memory.

    Parameters
    ----------
    source : Run, LogChunks, str, Path or URL
        The log.

    Returns
    -------
    str or None
    """
    if isinstance(source, (str, Path)):
        return str(source)
    if isinstance(source, LogChunks):
        p = str(source.path)
        return p if p not in ("", ".") else None
    from fdtde._util.location import Remote

    return str(source) if isinstance(source, Remote) else None
