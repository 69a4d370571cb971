"""Where sweep chunks run: local worker processes or a Dask cluster, each result persisted."""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any
from collections.abc import Callable, Sequence

from fdtde._util.atomic import write_text_atomic
from fdtde._util.errors import UsageError
from fdtde._util.fastexit import spawn_context
from fdtde.sweeps.worker import init_worker, run_chunk, spec_key, warm_up


class Executor:
    """Runs chunk specs locally (processes) or on Dask, persisting each result."""

    def __init__(
        self,
        *,
        workers: int | None = None,
        scheduler: str | None = None,
        state_dir: str | Path | None = None,
        progress: Callable[[int, str], Any] | None = None,
    ) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {workers}")
        self.client = None
        if scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise UsageError("--scheduler needs dask.distributed: pip install 'fdtde[dask]'") from None
            try:
                self.client = Client(scheduler, timeout="5s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
        self.state = Path(state_dir) if state_dir else None
        if self.state:
            self.state.mkdir(parents=True, exist_ok=True)
        self.progress = progress
        self._pool: ProcessPoolExecutor | None = None

    def close(self) -> None:
        """Release the worker processes or the Dask client."""
        if self._pool is not None:  # the workers end at once (fastexit.spawn_context), so may the command
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self.client is not None:
            self.client.close()

    def start(self, warm: dict[str, Any] | None = None) -> None:
        """Start the local worker processes now, so that their start-up overlaps the caller's own work.

        A spawned worker imports fdtde and starts Numba (~0.8 s) before its first chunk; started
        here, it does so while the caller fits the detectors. Nothing happens on Dask or with one
        worker (chunks then run in this process).

        Parameters
        ----------
        warm : dict, optional
            A short chunk specification each worker simulates once (its result dropped): its
            compiled loop is loaded before the first real chunk.
        """
        if self.client is None and self.workers > 1:
            pool = self._local_pool()
            for _ in range(self.workers):
                pool.submit(warm_up, warm)

    def _local_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:  # one pool for every phase: workers start (and load code) once
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=spawn_context(), initializer=init_worker
            )
        return self._pool

    def run(self, specs: Sequence[dict[str, Any]], label: str) -> list[dict[str, Any]]:
        """Results of ``specs`` in order, from the state folder when already there.

        Parameters
        ----------
        specs : sequence of dict
            Chunk specifications.
        label : str
            Progress bar label.

        Returns
        -------
        list of dict
        """
        results: list[dict[str, Any] | None] = [None] * len(specs)
        todo = []
        for i, spec in enumerate(specs):
            f = self._file(spec)
            if f is not None and f.is_file():
                results[i] = json.loads(f.read_text())
            else:
                todo.append(i)
        bar = self.progress(len(specs), label) if self.progress else None
        if bar is not None:
            bar.update(len(specs) - len(todo))
        for i, res in self._execute([specs[i] for i in todo], todo):
            results[i] = res
            f = self._file(specs[i])
            if f is not None and res.get("ok"):
                write_text_atomic(f, json.dumps(res))
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return [r for r in results if r is not None]  # every spec has its result by now

    def _file(self, spec: dict[str, Any]) -> Path | None:
        return self.state / f"{spec_key(spec)}.json" if self.state else None

    def _execute(self, specs: list[dict[str, Any]], idx: list[int]):
        if not specs:
            return
        if self.client is not None:
            from distributed import as_completed as dask_completed

            futures: dict[Any, int] = {self.client.submit(run_chunk, s, pure=False): i for s, i in zip(specs, idx)}
            for fut in dask_completed(futures):
                try:
                    res = fut.result()
                except Exception as exc:  # a lost worker
                    res = {"ok": False, "error": f"{type(exc).__name__}: {exc}", "where": {}}
                yield futures[fut], res
            return
        if self.workers == 1:
            for s, i in zip(specs, idx):
                yield i, run_chunk(s)
            return
        pool = self._local_pool()
        pooled: dict[Any, int] = {pool.submit(run_chunk, s): i for s, i in zip(specs, idx)}
        for fut in as_completed(pooled):
            try:
                res = fut.result()
            except Exception as exc:  # the worker process died
                res = {"ok": False, "error": f"{type(exc).__name__}: {exc}", "where": {}}
            yield pooled[fut], res
