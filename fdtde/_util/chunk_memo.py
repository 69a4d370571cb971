"""What was computed from a record's chunk, kept while the chunk lives: one calibration asks many times.

A calibration's held-out folds fit every detector again on the same healthy records, kept in memory
when short: the operating-point features of a chunk, its leak estimate (which depends on the chunk and
the filter's settings only) and its normalized residual under a fold's model are asked for again and
again with the same inputs. :class:`ChunkMemo` keeps, per chunk, the last value with the key it was
computed for (the settings and, for a chunk of a record cut in pieces, the filter's state at the chunk's
start); the entry goes with the chunk (a weak reference). A streamed day-long log's chunks die after
their pass, and with them their entries: nothing grows with the log's length.
"""

from __future__ import annotations

import weakref
from typing import Any

_MISS = object()


class ChunkMemo:
    """``value`` per live chunk, valid for one ``key`` (the last one stored)."""

    def __init__(self) -> None:
        self._entries: dict[int, tuple[Any, Any, Any]] = {}

    def get(self, chunk: object, key: Any) -> Any:
        """The value stored for ``chunk`` under ``key``, or :data:`MISS`.

        Parameters
        ----------
        chunk : object
            The chunk (compared by identity).
        key : Any
            What the value was computed from (compared by ``==``).

        Returns
        -------
        Any
        """
        hit = self._entries.get(id(chunk))
        if hit is not None and hit[0]() is chunk and hit[1] == key:
            return hit[2]
        return _MISS

    def put(self, chunk: object, key: Any, value: Any) -> None:
        """Keep ``value`` for ``chunk`` under ``key`` (replacing what the chunk had)."""
        k = id(chunk)

        def forget(_: object) -> None:
            self._entries.pop(k, None)

        try:
            ref = weakref.ref(chunk, forget)
        except TypeError:  # pragma: no cover - a chunk type without weak references: not kept
            return
        self._entries[k] = (ref, key, value)

    def __len__(self) -> int:
        return len(self._entries)


#: what :meth:`ChunkMemo.get` returns for a value not stored
MISS = _MISS

__all__ = ["MISS", "ChunkMemo"]
