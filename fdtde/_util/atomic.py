"""Write outputs atomically: to a temporary file beside the target, then rename.

A failure names the file the user asked for, never the temporary one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO
from collections.abc import Iterator


@contextlib.contextmanager
def atomic_output(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file next to ``path``; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched. The
    result gets the permissions a plain ``open`` would give (``0o666`` less the umask).
    An :class:`OSError` of the temporary file is re-raised naming ``path``.

    Parameters
    ----------
    path : str or Path
        The output file.
    mode : str
        ``"wb"`` or ``"w"`` (UTF-8 text).

    Yields
    ------
    file object
    """
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        _discard(tmp)
        if _ours(exc.filename, path):
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    except BaseException:
        _discard(tmp)
        raise


def _ours(filename, path: Path) -> bool:
    """Whether an error's file is the output, its folder or its temporary file (or unnamed)."""
    if filename is None:
        return True
    f = Path(str(filename))
    return f in (path, path.parent) or (f.parent == path.parent and f.name.startswith(f".{path.name}."))


def _discard(tmp: str | None) -> None:
    if tmp is not None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        The output file.
    text : str
        Its content (UTF-8).
    """
    with atomic_output(path, "w") as fh:
        fh.write(text)
