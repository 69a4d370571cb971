"""Work one step ahead of its consumer, on a thread: reading, inflating, compiled ``nogil`` kernels, imports.

:func:`ahead` runs an iterator on a background thread a few items ahead of the loop that consumes
them. What the thread does without the GIL (file reads, zstd, CRC, a compiled kernel declared
``nogil``) overlaps what the consumer does with the items; the items arrive in order, the thread's
exceptions are raised in the consumer, and a consumer that stops early stops the thread. The
streamed MCAP reader decodes its groups of chunks this way, and a detection computes the next
chunk's residual while it scores the current one. :func:`import_ahead` imports modules a command
will need later while it does other work (a sweep's tail fits need ``scipy.stats``, 1.2 s).
"""

from __future__ import annotations

import importlib
import queue
import threading
from collections.abc import Callable, Iterator
from typing import Any

#: items a background iterator runs ahead of its consumer
AHEAD = 2


def ahead(make: Callable[[], Iterator[Any]], items: int = AHEAD, *, name: str = "fdtde-ahead") -> Iterator[Any]:
    """Iterate ``make()`` on a background thread, ``items`` items ahead.

    Parameters
    ----------
    make : callable
        Returns the iterator to run ahead (called on the thread).
    items : int
        Items held ready at most (each is in memory until consumed).
    name : str
        The thread's name (seen in profilers and ``py-spy``).

    Yields
    ------
    object
        ``make()``'s items, in order.
    """
    q: queue.Queue = queue.Queue(items)
    done = object()
    stop = threading.Event()

    def work() -> None:
        try:
            for item in make():
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as exc:  # re-raised in the consumer
            q.put(exc)

    th = threading.Thread(target=work, name=name, daemon=True)
    th.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()


def import_ahead(*modules: str) -> threading.Thread:
    """Import ``modules`` on a background thread (their import errors surface where they are imported again).

    Parameters
    ----------
    *modules : str
        Dotted module names.

    Returns
    -------
    threading.Thread
        The (daemon) thread, started.
    """

    def work() -> None:
        for m in modules:
            try:
                importlib.import_module(m)
            except Exception:  # noqa: BLE001 - the later import raises it where it is needed
                return

    th = threading.Thread(target=work, name="fdtde-import", daemon=True)
    th.start()
    return th
