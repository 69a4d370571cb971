"""Where a log, an inbox or a reports folder is: a local path, or an object-store URL through fsspec.

A URL (``s3://bucket/key``, ``gs://…``, ``memory://…``: any protocol fsspec knows, other than
``file://``) is opened with :mod:`fsspec` (and ``s3fs`` for S3: ``pip install 'fdtde[s3]'``); the
store's address and credentials come from the usual environment (``AWS_ACCESS_KEY_ID``,
``AWS_ENDPOINT_URL`` or ``FSSPEC_S3_ENDPOINT_URL`` for a store other than AWS). An fdtde MCAP log
is then read by range requests, chunk by chunk (:func:`read_range`); a log another reader needs
whole (a foreign format, a salvage) is first copied to a local temporary file (:func:`local_copy`).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path, PurePosixPath
from typing import IO, Any

from fdtde._util.errors import InputError, UsageError


def is_url(path: object) -> bool:
    """Whether ``path`` names an object in a store (``proto://…``) rather than a local file.

    Parameters
    ----------
    path : object
        A path or string; ``file://`` URLs count as local.

    Returns
    -------
    bool
    """
    if not isinstance(path, (str, Remote)):
        return False
    s = str(path)
    head, sep, _ = s.partition("://")
    return bool(sep) and head.isidentifier() and head != "file" and len(head) > 1


def _filesystem(url: str) -> tuple[Any, str]:
    try:
        import fsspec
    except ImportError:
        raise UsageError(f"{url}: reading object storage needs fsspec (pip install 'fdtde[s3]')") from None
    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:
        raise UsageError(f"{url}: {exc} (for S3: pip install 'fdtde[s3]')") from None


@dataclass(frozen=True)
class _Stat:
    st_size: int


class Remote:
    """An object (or prefix) in a store, with the part of :class:`pathlib.Path` the readers use.

    Parameters
    ----------
    url : str
        ``proto://bucket/key``.
    """

    def __init__(self, url: str) -> None:
        self.url = url.rstrip("/") if url.count("/") > 3 else url
        self.fs, self.key = _filesystem(self.url)

    def __str__(self) -> str:
        return self.url

    def __repr__(self) -> str:
        return f"Remote({self.url!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Remote) and other.url == self.url

    def __hash__(self) -> int:
        return hash(self.url)

    def __truediv__(self, name: str) -> "Remote":
        return Remote(f"{self.url.rstrip('/')}/{name}")

    @property
    def name(self) -> str:
        """The last part of the key."""
        return PurePosixPath(self.key).name

    @property
    def suffix(self) -> str:
        """The name's extension, with its dot."""
        return PurePosixPath(self.key).suffix

    @property
    def stem(self) -> str:
        """The name without its extension."""
        return PurePosixPath(self.key).stem

    @cached_property
    def _info(self) -> dict | None:
        try:
            return self.fs.info(self.key)
        except (FileNotFoundError, PermissionError):
            return None
        except OSError as exc:
            raise InputError(f"cannot reach the object store ({exc})", path=self.url) from None

    def exists(self) -> bool:
        """An object or a prefix of that name exists."""
        return self._info is not None

    def is_file(self) -> bool:
        """An object of that name exists."""
        return self._info is not None and self._info.get("type") == "file"

    def is_dir(self) -> bool:
        """A prefix (folder) of that name exists."""
        return self._info is not None and self._info.get("type") == "directory"

    def stat(self) -> _Stat:
        """The object's size (``st_size``), as :meth:`pathlib.Path.stat` gives it."""
        if not self.is_file():
            raise FileNotFoundError(self.url)
        assert self._info is not None
        return _Stat(int(self._info["size"]))

    def open(self, mode: str = "rb") -> IO[bytes]:
        """The object as a file (read: seekable, fetched in blocks as read)."""
        return self.fs.open(self.key, mode)

    def read_range(self, start: int, end: int) -> bytes:
        """Bytes ``[start, end)`` of the object, in one range request."""
        return self.fs.cat_file(self.key, start=start, end=end)

    def iterdir(self) -> list["Remote"]:
        """The objects and prefixes directly below this prefix."""
        proto = self.url.split("://", 1)[0]
        out = []
        try:
            listing = self.fs.ls(self.key, detail=True, refresh=True)
        except FileNotFoundError:
            return []  # a prefix with nothing under it (an empty inbox): S3 has no empty folders
        for info in listing:
            r = Remote(f"{proto}://{info['name'].rstrip('/')}")
            r.__dict__["_info"] = info  # what ls said: no request a child
            out.append(r)
        return out

    def read_bytes(self) -> bytes:
        """The whole object."""
        return self.fs.cat_file(self.key)

    def write_bytes(self, data: bytes) -> None:
        """Store ``data`` as the object (one put: a reader sees the old object or the new one, whole)."""
        self.fs.pipe_file(self.key, data)
        self.__dict__.pop("_info", None)

    def write_text(self, text: str, encoding: str = "utf-8") -> None:
        """Store ``text`` as the object."""
        self.write_bytes(text.encode(encoding))

    def upload(self, local: Path) -> None:
        """Store the local file ``local`` as the object."""
        self.fs.put_file(str(local), self.key)
        self.__dict__.pop("_info", None)

    def move_to(self, dest: "Remote") -> None:
        """Move the object to ``dest`` (copy, then delete)."""
        self.fs.mv(self.key, dest.key)
        self.__dict__.pop("_info", None)


def as_path(path: str | Path | Remote) -> Path | Remote:
    """A local :class:`~pathlib.Path`, or a :class:`Remote` for a URL.

    Parameters
    ----------
    path : str, Path or Remote

    Returns
    -------
    Path or Remote
    """
    if isinstance(path, Remote):
        return path
    if isinstance(path, str) and path.startswith("file://"):
        return Path(path[len("file://") :])
    return Remote(str(path)) if is_url(path) else Path(path)


def read_range(path: Path | Remote, start: int, end: int) -> bytes:
    """Bytes ``[start, end)`` of a local file or an object (one range request).

    Parameters
    ----------
    path : Path or Remote
    start, end : int
        Byte offsets.

    Returns
    -------
    bytes
    """
    if isinstance(path, Remote):
        return path.read_range(start, end)
    with open(path, "rb") as fh:
        fh.seek(start)
        return fh.read(end - start)


_COPIES: dict[str, Path] = {}
_COPY_DIR: list[str] = []


def local_copy(remote: Remote) -> Path:
    """The object copied to a local temporary file (kept for this process, removed at exit).

    For the readers that need a whole local file (foreign formats, salvage); the copy keeps the
    object's name, so a reader's messages name the same file.

    Parameters
    ----------
    remote : Remote

    Returns
    -------
    Path

    Raises
    ------
    InputError
        No such object.
    """
    if remote.url in _COPIES:
        return _COPIES[remote.url]
    if not remote.exists():
        raise InputError("no such object in the store", path=remote.url)
    if not _COPY_DIR:
        _COPY_DIR.append(tempfile.mkdtemp(prefix="fdtde-remote-"))
        atexit.register(shutil.rmtree, _COPY_DIR[0], True)
    dest = Path(_COPY_DIR[0]) / str(len(_COPIES)) / remote.name
    dest.parent.mkdir(parents=True)
    if remote.is_dir():  # a rosbag2 bag: its folder
        remote.fs.get(remote.key.rstrip("/") + "/", str(dest), recursive=True)
    else:
        tmp = dest.with_name(dest.name + ".part")
        remote.fs.get_file(remote.key, str(tmp))
        os.replace(tmp, dest)
    _COPIES[remote.url] = dest
    return dest
