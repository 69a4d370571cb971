"""Where sweep chunks run (the one executor, :mod:`fdtde._util.executor`), each result persisted."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any
from collections.abc import Callable, Sequence

from fdtde._util.atomic import write_text_atomic
from fdtde._util.executor import Executor as _Executor
from fdtde.sweeps.worker import init_worker, run_chunk, spec_key, warm_up


class Executor(_Executor):
    """Runs sweep chunk specs locally (processes) or on Dask (:class:`fdtde._util.executor.Executor`),
    persisting each result in ``state_dir`` so that a sweep interrupted and run again resumes.

    Parameters
    ----------
    workers, scheduler
        As :class:`fdtde._util.executor.Executor`.
    state_dir : str or Path, optional
        Where each chunk's result is kept (by its specification's key).
    progress : callable, optional
        ``progress(total, label)`` returning a tqdm-like bar.
    """

    def __init__(
        self,
        *,
        workers: int | None = None,
        scheduler: str | None = None,
        state_dir: str | Path | None = None,
        progress: Callable[[int, str], Any] | None = None,
    ) -> None:
        super().__init__(workers=workers, scheduler=scheduler, initializer=init_worker)
        self.state = Path(state_dir) if state_dir else None
        if self.state:
            self.state.mkdir(parents=True, exist_ok=True)
        self.progress = progress

    def start(self, warm: dict[str, Any] | None = None) -> None:  # type: ignore[override]
        """Start the local workers now, each simulating the short chunk ``warm`` once (its loop compiled)."""
        super().start(warm_up, warm)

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
        for j, res in self.completed(run_chunk, [specs[i] for i in todo]):
            i = todo[j]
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
