"""Chunks of arrays written once to an anonymous temporary file and read back on every later pass.

A calibration reads its healthy records several times (quantiles, maxima, the envelope). A record
too long to keep in memory had its residual computed afresh on each pass (~1.4 s per pass of a 6 h
log at 200 Hz: reading, ψ and δ̂, the operating conditions); read back from a :class:`Spill` the same
pass takes ~0.03 s. The arrays come back bit for bit (raw bytes, their dtype and shape).

The file is unnamed (:func:`tempfile.TemporaryFile`: gone when closed or when the process ends,
also on a crash) in the temporary folder (``TMPDIR``). A spill gives up — it is then not used, and
the passes compute again — past :data:`SPILL_BYTES` (``FDTDE_SPILL_BYTES``; ``0`` turns spilling
off), when the folder's free space would fall under :data:`KEEP_FREE` or on any write error. A
temporary folder on a file system held in memory (tmpfs, as ``/tmp`` is on many distributions) is not
spilled to unless ``FDTDE_SPILL_BYTES`` asks for it: the memory would only move out of the process's sight.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

#: the most a spill writes [bytes] (FDTDE_SPILL_BYTES overrides; 0: never spill)
SPILL_BYTES = 16 << 30
#: the free space a spill leaves in its folder [bytes]
KEEP_FREE = 2 << 30


def spill_budget() -> int:
    """The bytes a spill may write: ``FDTDE_SPILL_BYTES`` or :data:`SPILL_BYTES`, within the free space."""
    raw = os.environ.get("FDTDE_SPILL_BYTES")
    try:
        budget = int(float(raw)) if raw else SPILL_BYTES
    except ValueError:
        budget = SPILL_BYTES
    if budget <= 0:
        return 0
    folder = tempfile.gettempdir()
    if not raw and in_memory(folder):  # a tmpfs is RAM: spilling there only moves the memory out of sight
        return 0
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return 0
    return max(0, min(budget, free - KEEP_FREE))


def in_memory(folder: str, mounts: str = "/proc/self/mounts") -> bool:
    """Whether ``folder`` lies on a file system held in memory (tmpfs, ramfs), from the mount table.

    Parameters
    ----------
    folder : str
    mounts : str
        The mount table (Linux); absent elsewhere, where this says False.

    Returns
    -------
    bool
    """
    try:
        table = Path(mounts).read_text().splitlines()
    except OSError:
        return False
    where = os.path.realpath(folder)
    best, kind = "", ""
    for line in table:
        parts = line.split()
        if len(parts) < 3:
            continue
        point = parts[1].replace("\\040", " ")
        inside = where == point or where.startswith(point.rstrip("/") + "/")
        if inside and len(point) >= len(best):
            best, kind = point, parts[2]
    return kind in ("tmpfs", "ramfs")


class Spill:
    """Named arrays of chunks, in order, with a small object each (what is not an array).

    Parameters
    ----------
    budget : int, optional
        Bytes it may write (default :func:`spill_budget`).
    """

    def __init__(self, budget: int | None = None) -> None:
        self.budget = spill_budget() if budget is None else budget
        self.nbytes = 0
        self._entries: list[tuple[Any, list[tuple[str, str, tuple[int, ...], int]]]] = []
        self._file: IO[bytes] | None = None
        self.ok = self.budget > 0

    def add(self, arrays: dict[str, np.ndarray], rest: Any = None) -> bool:
        """Append one chunk; False once the spill has given up (then it holds nothing).

        Parameters
        ----------
        arrays : dict of str to ndarray
        rest : object
            Given back beside the arrays.

        Returns
        -------
        bool
        """
        if not self.ok:
            return False
        size = sum(int(np.asarray(a).nbytes) for a in arrays.values())
        if self.nbytes + size > self.budget:
            self.drop()
            return False
        try:
            if self._file is None:
                self._file = tempfile.TemporaryFile(prefix="fdtde-spill-")
            meta = []
            for name, a in arrays.items():
                a = np.ascontiguousarray(a)
                meta.append((name, a.dtype.str, a.shape, self.nbytes))
                self._file.write(a.data)
                self.nbytes += a.nbytes
        except OSError:
            self.drop()
            return False
        self._entries.append((rest, meta))
        return True

    def __iter__(self) -> Iterator[tuple[dict[str, np.ndarray], Any]]:
        return self.read()

    def read(self, prefix: str | None = None) -> Iterator[tuple[dict[str, np.ndarray], Any]]:
        """Every chunk's arrays and object, in order (only the arrays whose name starts with ``prefix``).

        Parameters
        ----------
        prefix : str, optional

        Yields
        ------
        tuple of (dict of str to ndarray, object)
        """
        if not self.ok or self._file is None:
            return
        self.flush()
        fd = self._file.fileno()
        for rest, meta in self._entries:
            arrays = {}
            for name, dtype, shape, offset in meta:
                if prefix is not None and not name.startswith(prefix):
                    continue
                arrays[name] = _pread(fd, np.dtype(dtype), shape, offset)
            yield arrays, rest

    def flush(self) -> None:
        """Write what is buffered (before forked workers read the file: they must not write it again)."""
        if self._file is not None:
            self._file.flush()

    def __len__(self) -> int:
        return len(self._entries)

    def drop(self) -> None:
        """Give up: close and forget the file (nothing of it is used again)."""
        self.ok = False
        self._entries = []
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
            self._file = None


__all__ = ["KEEP_FREE", "SPILL_BYTES", "Spill", "in_memory", "spill_budget"]


def _pread(fd: int, dtype: np.dtype, shape: tuple[int, ...], offset: int) -> np.ndarray:
    """An array read at ``offset`` without moving the file's offset (forked readers share the file)."""
    a = np.empty(shape, dtype=dtype)
    view = a.data.cast("B") if a.size else memoryview(b"")
    done = 0
    while done < view.nbytes:
        if hasattr(os, "preadv"):
            got = os.preadv(fd, [view[done:]], offset + done)
        else:  # pragma: no cover - no preadv (Windows, which does not fork either)
            os.lseek(fd, offset + done, os.SEEK_SET)
            chunk = os.read(fd, view.nbytes - done)
            view[done : done + len(chunk)] = chunk
            got = len(chunk)
        if got <= 0:
            raise OSError(f"the calibration's temporary file is short ({done} of {view.nbytes} bytes)")
        done += got
    return a
