"""File identity: content hashes for provenance and the nightly history."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from fdtde._util.location import Remote


def sha256_of(path: "str | Path | Remote") -> str:
    """Hex SHA-256 of a file's content, or of a directory's files (a rosbag2 bag).

    A directory hashes the relative name and the content of every file below it, in sorted
    order, so the same bag gives the same hash wherever it lies.

    Parameters
    ----------
    path : str or Path
        The file or directory.

    Returns
    -------
    str
    """
    from fdtde._util.location import Remote, as_path

    h = hashlib.sha256()
    if isinstance(path, Remote) or not isinstance(path, Path):
        loc = as_path(path)
        if isinstance(loc, Remote):
            with loc.open("rb") as fh:  # streamed: a day-long object is never held whole
                for block in iter(lambda: fh.read(1 << 22), b""):
                    h.update(block)
            return h.hexdigest()
        path = loc
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode() + b"\0")
        with f.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()
