"""Independent tasks over data already in memory, on every core: forked workers that inherit the data.

A calibration's held-out folds each fit the same healthy records again without one group; the records
(their residuals, kept in memory when short) are large and the folds' results small. Spawned workers
would have to be sent the records and import fdtde again (1-2 s); forked ones inherit both, so only the
task's index goes out and its result comes back. :func:`fork_map` runs ``fn`` over items in forked
worker processes where the platform forks safely (Linux and the other POSIX systems but macOS, whose
system libraries are not fork-safe), else in this process; the results come back in the items' order
and are the same either way (each task is computed as it would be here).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import weakref
from typing import Any, TypeVar
from collections.abc import Callable, Sequence

T = TypeVar("T")

#: the function and items of the running :func:`fork_map` (what the forked workers inherit)
_TASK: tuple[Callable[[Any], Any], Sequence[Any]] | None = None


def can_fork() -> bool:
    """Whether :func:`fork_map` forks here (a POSIX system with ``fork`` other than macOS)."""
    return sys.platform != "darwin" and "fork" in mp.get_all_start_methods()


def cores() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - no affinity on this platform
        return os.cpu_count() or 1


def _stop_pool(pool: Any) -> None:
    pool.terminate()
    pool.join()


def _run(i: int) -> Any:
    assert _TASK is not None
    fn, items = _TASK
    return fn(items[i])


class Forked:
    """Tasks started by :func:`fork_start`: :meth:`result` waits for them (or, where nothing forked, runs them)."""

    def __init__(self, fn: Callable[[Any], Any], items: Sequence[Any], pool: Any = None, job: Any = None) -> None:
        self._fn, self._items, self._pool, self._job = fn, items, pool, job
        self._forked = pool is not None
        self._results: list[Any] | None = None
        # workers never collected (an error raised before the result was asked for) are stopped when
        # this is forgotten, or at the latest when the process exits
        self._stop = weakref.finalize(self, _stop_pool, pool) if pool is not None else None

    @property
    def forked(self) -> bool:
        """Whether the tasks run on forked workers (False: :meth:`result` runs them here)."""
        return self._forked

    def result(self) -> list[Any]:
        """The results in the items' order (computed once); an exception a task raised is raised here.

        Returns
        -------
        list
        """
        if self._results is None:
            if self._pool is None:
                self._results = [self._fn(x) for x in self._items]
            else:
                try:
                    self._results = self._job.get()
                finally:
                    if self._stop is not None:
                        self._stop()  # the workers are done: stopped at once, not when this is forgotten
                    self._pool = self._job = None
        return self._results


def fork_start(fn: Callable[[Any], T], items: Sequence[Any], *, workers: int | None = None) -> Forked:
    """Start ``[fn(x) for x in items]`` on forked workers and return at once (this process goes on with
    other work meanwhile); :meth:`Forked.result` collects.

    The workers are forked here, so they see the objects as they are now: what this process changes
    afterwards they do not see.

    Parameters
    ----------
    fn, items, workers
        As :func:`fork_map`.

    Returns
    -------
    Forked
    """
    n = min(workers or cores(), len(items))
    return _start(fn, items, n if n > 1 else 0)


def _start(fn: Callable[[Any], Any], items: Sequence[Any], processes: int) -> Forked:
    global _TASK
    if processes < 1 or not can_fork() or _TASK is not None:  # in a worker's task: run where it is asked for
        return Forked(fn, items)
    _TASK = (fn, items)
    try:
        pool = mp.get_context("fork").Pool(processes)  # the workers fork now, inheriting _TASK
    finally:
        _TASK = None
    return Forked(fn, items, pool, pool.map_async(_run, range(len(items)), chunksize=1))


def fork_call(fn: Callable[[], T], *, fork: bool = True) -> Forked:
    """Start ``fn()`` on one forked worker and return at once; :meth:`Forked.result` gives ``[fn()]``.

    Parameters
    ----------
    fn : callable
        Inherited, not sent; its result must pickle.
    fork : bool
        False (or a platform that does not fork safely): ``fn`` runs when the result is asked for.

    Returns
    -------
    Forked
    """
    return _start(lambda _: fn(), [None], 1 if fork else 0)


def fork_map(fn: Callable[[Any], T], items: Sequence[Any], *, workers: int | None = None) -> list[T]:
    """``[fn(x) for x in items]``, on forked workers that inherit ``fn``, ``items`` and every object they use.

    Parameters
    ----------
    fn : callable
        Any callable (a closure too: it is inherited, not sent); its results must pickle.
    items : sequence
        The tasks (inherited too).
    workers : int, optional
        Worker processes (default this process's CPUs); 1, one item, or a platform that does not fork
        safely: in this process.

    Returns
    -------
    list
        The results in the items' order. An exception ``fn`` raises is raised here.
    """
    return fork_start(fn, items, workers=workers).result()


__all__ = ["Forked", "can_fork", "cores", "fork_call", "fork_map", "fork_start"]
