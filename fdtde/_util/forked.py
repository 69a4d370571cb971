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


def _run(i: int) -> Any:
    assert _TASK is not None
    fn, items = _TASK
    return fn(items[i])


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
    global _TASK
    n = min(workers or cores(), len(items))
    if n <= 1 or not can_fork() or _TASK is not None:  # a fork_map inside a worker's task runs in the worker
        return [fn(x) for x in items]
    _TASK = (fn, items)
    try:
        with mp.get_context("fork").Pool(n) as pool:
            return pool.map(_run, range(len(items)), chunksize=1)
    finally:
        _TASK = None


__all__ = ["can_fork", "cores", "fork_map"]
