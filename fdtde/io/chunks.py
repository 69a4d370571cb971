"""A log read chunk by chunk: what every command processes, so that a day-long log fits in memory.

:func:`fdtde.io.reader.open_log` returns a :class:`LogChunks`: the log's metadata at once, then
its samples as consecutive :class:`~fdtde.io.run.Run` chunks. An fdtde MCAP log is streamed
(:mod:`fdtde.io.mcap.streamed`: its top-level records are indexed first, so a cut-off file is
refused before any work, then groups of its MCAP chunks are decoded on a background thread); a
log of another tool through a signal map is read by :mod:`fdtde.io.foreign.mapped`. Other logs
(a salvaged file; an MCAP layout the fast reader does not know; CSV, MAT, TDMS, SQLite bags) are
read whole and then cut into chunks (:meth:`LogChunks.of_run`), so the processing after reading
is the same for every log.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from collections.abc import Callable, Iterable, Iterator

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from fdtde._util.location import Remote

from fdtde._util.errors import InputError
from fdtde.io.run import Run

#: samples per chunk (a group of MCAP chunks is read until it holds at least this many records)
CHUNK_SAMPLES = 1 << 18


@dataclass
class LogChunks:
    """A log as consecutive chunks of samples.

    Attributes
    ----------
    path : Path or Remote
        The log (a :class:`~fdtde._util.location.Remote` for an object in a store).
    metadata : dict
        The log's metadata (as :attr:`Run.metadata`).
    start_ns : int
        Absolute time of the first sample [ns].
    report : LoadReport, optional
        How the log was read.
    streamed : bool
        True when the log is read chunk by chunk from the file (bounded memory); False when it
        was read whole and is cut into chunks in memory.
    """

    path: "Path | Remote"
    metadata: dict[str, Any]
    start_ns: int
    report: Any = None
    streamed: bool = False
    #: time from the first sample to the last [s], when known before reading (a streamed log's index)
    span_s: float | None = None
    _chunks: Callable[[], Iterator[Run]] | None = field(default=None, repr=False)

    def __iter__(self) -> Iterator[Run]:
        if self._chunks is None:
            raise ValueError("a LogChunks without a chunk source (make one with open_log or LogChunks.of_run)")
        return self._chunks()

    @classmethod
    def of_run(cls, run: Run, path: str | Path = "", samples: int = CHUNK_SAMPLES) -> "LogChunks":
        """A run already in memory, cut into chunks of ``samples``.

        Parameters
        ----------
        run : Run
            The log.
        path : str or Path
            Its file.
        samples : int
            Chunk length.

        Returns
        -------
        LogChunks
        """
        return cls(
            path=Path(path),
            metadata=run.metadata,
            start_ns=run.start_ns,
            report=run.report,
            streamed=False,
            _chunks=lambda: iter(chunks_of(run, samples)),
            _run=run,
        )

    _between: Callable[[float, float], Iterator[Run]] | None = field(default=None, repr=False)
    _run: Run | None = field(default=None, repr=False)

    def read(self) -> Run:
        """The whole log as one :class:`Run` (for the commands that need it whole: identify, replay)."""
        if self._run is not None:  # a run in memory is itself, not a copy
            return self._run
        return self._join(list(self))

    def window(self, t0: float, t1: float) -> Run:
        """The samples with ``t0 <= time <= t1`` as one :class:`Run`.

        A streamed log reads only the MCAP chunks that hold them (and its first, which may hold
        the channel definitions).

        Parameters
        ----------
        t0, t1 : float
            Log time [s].

        Returns
        -------
        Run
        """
        parts = []
        for chunk in self._between(t0, t1) if self._between is not None else iter(self):
            keep = (chunk.time >= t0) & (chunk.time <= t1)
            if keep.any():
                parts.append(
                    Run(
                        time=chunk.time[keep],
                        signals={k: v[keep] for k, v in chunk.signals.items()},
                        metadata=chunk.metadata,
                        start_ns=chunk.start_ns,
                    )
                )
            if chunk.time.size and chunk.time[-1] > t1:
                break
        if not parts:
            raise InputError(f"no samples between t = {t0:g} s and {t1:g} s", path=self.path)
        return self._join(parts)

    def stretches(self, samples: int) -> Iterator[Run]:
        """The log as consecutive runs of exactly ``samples`` samples (the last one shorter).

        The cut does not depend on how the log is read in chunks.

        Parameters
        ----------
        samples : int
            Samples per stretch.

        Yields
        ------
        Run
        """
        parts: list[Run] = []
        held = 0
        for chunk in self:
            while len(chunk):
                take = min(samples - held, len(chunk))
                parts.append(
                    Run(
                        time=chunk.time[:take],
                        signals={k: v[:take] for k, v in chunk.signals.items()},
                        metadata=chunk.metadata,
                        start_ns=chunk.start_ns,
                    )
                )
                chunk = Run(
                    time=chunk.time[take:],
                    signals={k: v[take:] for k, v in chunk.signals.items()},
                    metadata=chunk.metadata,
                    start_ns=chunk.start_ns,
                )
                held += take
                if held == samples:
                    yield self._join(parts)
                    parts, held = [], 0
        if parts:
            yield self._join(parts)

    def _join(self, parts: list[Run]) -> Run:
        keys = parts[0].signals.keys()
        return Run(
            time=np.concatenate([p.time for p in parts]),
            signals={k: np.concatenate([p.signals[k] for p in parts]) for k in keys},
            metadata=self.metadata,
            start_ns=self.start_ns,
            report=self.report,
        )


def chunks_of(run: Run, samples: int = CHUNK_SAMPLES) -> Iterable[Run]:
    """A run cut into consecutive runs of at most ``samples`` samples (views, no copies).

    Parameters
    ----------
    run : Run
        A record.
    samples : int
        Chunk length.

    Yields
    ------
    Run
        Chunks with the run's metadata and report; ``time`` stays the record's time.
    """
    n = len(run)
    for a in range(0, max(n, 1), samples):
        b = min(n, a + samples)
        yield Run(
            time=run.time[a:b],
            signals={k: v[a:b] for k, v in run.signals.items()},
            metadata=run.metadata,
            start_ns=run.start_ns,
            report=run.report,
        )
