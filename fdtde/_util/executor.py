"""Where independent tasks run: in this process, in local worker processes, or on a Dask cluster.

One executor for every command that fans work out (``fdtde sweep``'s chunks, ``fdtde nightly``'s
logs): the caller gives a picklable function and its items; results come back as they complete
(:meth:`Executor.completed`) or in the items' order (:meth:`Executor.map`). A worker that is lost
(a killed process, a Dask worker gone) yields ``on_lost(exc)`` for its item instead of ending the
run; an exception the function raises is the function's to turn into a result.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any
from collections.abc import Callable, Iterator, Sequence

from fdtde._util.errors import UsageError
from fdtde._util.fastexit import spawn_context


def lost_worker(exc: BaseException) -> dict[str, Any]:
    """The result of an item whose worker was lost: ``{"ok": False, "error": ..., "where": {}}``."""
    return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "where": {}}


class Executor:
    """Runs a function over items here (one worker), in spawned processes, or on a Dask scheduler.

    Parameters
    ----------
    workers : int, optional
        Local worker processes (default the CPU count); with 1 the items run in this process, lazily.
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:8786``): the items run on its workers.
    initializer : callable, optional
        Run once in each local worker process before its first item.
    option : str
        The option that named ``scheduler``, for the error when it cannot be used.

    Raises
    ------
    UsageError
        Fewer than one worker, dask.distributed not installed, or a scheduler that cannot be reached.
    """

    def __init__(
        self,
        *,
        workers: int | None = None,
        scheduler: str | None = None,
        initializer: Callable[[], None] | None = None,
        option: str = "--scheduler",
    ) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {workers}")
        self.client: Any = None
        if scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise UsageError(f"{option} needs dask.distributed: pip install 'fdtde[dask]'") from None
            try:
                self.client = Client(scheduler, timeout="5s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
        self.initializer = initializer
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def local(self) -> bool:
        """The items run in this process (one worker, no scheduler)."""
        return self.client is None and self.workers == 1

    def close(self) -> None:
        """Release the worker processes or the Dask client."""
        if self._pool is not None:  # the workers end at once (fastexit.spawn_context), so may the command
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self.client is not None:
            self.client.close()
            self.client = None

    def start(self, fn: Callable[[Any], Any], arg: Any = None) -> None:
        """Start the local worker processes now, each calling ``fn(arg)`` once (its result dropped).

        A spawned worker imports fdtde and starts Numba (~0.8 s) before its first item; started
        here, it does so while the caller does its own work. Nothing happens on Dask or in process.
        """
        if self.client is None and self.workers > 1:
            pool = self._local_pool()
            for _ in range(self.workers):
                pool.submit(fn, arg)

    def _local_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:  # one pool for every phase: workers start (and load code) once
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=spawn_context(), initializer=self.initializer
            )
        return self._pool

    def completed(
        self,
        fn: Callable[..., Any],
        items: Sequence[Any],
        *,
        on_lost: Callable[[BaseException], Any] = lost_worker,
        **kwargs: Any,
    ) -> Iterator[tuple[int, Any]]:
        """``(index, fn(item, **kwargs))`` for each item, as they complete.

        Parameters
        ----------
        fn : callable
            A module-level function (it is pickled to the workers).
        items : sequence
            Its first arguments.
        on_lost : callable
            The result of an item whose worker was lost, from the exception.
        **kwargs
            Passed to every call.

        Yields
        ------
        (int, object)
        """
        if not items:
            return
        if self.client is not None:
            from distributed import as_completed as dask_completed

            futures = {self.client.submit(fn, it, pure=False, **kwargs): i for i, it in enumerate(items)}
            for fut in dask_completed(futures):
                try:
                    res = fut.result()
                except Exception as exc:  # a lost worker
                    res = on_lost(exc)
                yield futures[fut], res
            return
        if self.workers == 1:
            for i, it in enumerate(items):
                yield i, fn(it, **kwargs)
            return
        pool = self._local_pool()
        pooled = {pool.submit(fn, it, **kwargs): i for i, it in enumerate(items)}
        for fut in as_completed(pooled):
            try:
                res = fut.result()
            except Exception as exc:  # the worker process died
                res = on_lost(exc)
            yield pooled[fut], res

    def map(
        self,
        fn: Callable[..., Any],
        items: Sequence[Any],
        *,
        on_lost: Callable[[BaseException], Any] = lost_worker,
        **kwargs: Any,
    ) -> Iterator[Any]:
        """``fn(item, **kwargs)`` for each item, in the items' order (one at a time when in process).

        Parameters
        ----------
        fn : callable
            A module-level function.
        items : sequence
            Its first arguments.
        on_lost : callable
            As :meth:`completed`.
        **kwargs
            Passed to every call.

        Yields
        ------
        object
        """
        if self.local:
            for it in items:
                yield fn(it, **kwargs)
            return
        done: dict[int, Any] = {}
        nxt = 0
        for i, res in self.completed(fn, items, on_lost=on_lost, **kwargs):
            done[i] = res
            while nxt in done:
                yield done.pop(nxt)
                nxt += 1
