"""The one executor (fdtde._util.executor) the sweep and the nightly share: order, laziness, lost workers."""

from __future__ import annotations

import os

import pytest

from fdtde._util.errors import UsageError
from fdtde._util.executor import Executor, lost_worker


def square(x: int, *, plus: int = 0) -> int:
    return x * x + plus


def die_on_three(x: int) -> int:
    if x == 3:
        os._exit(1)  # the worker process dies, as a killed or out-of-memory worker does
    return x


def test_in_process_map_is_lazy_and_in_order():
    seen = []

    def record(x: int) -> int:  # a local function: fine in process, nothing is pickled
        seen.append(x)
        return -x

    with Executor(workers=1) as ex:
        assert ex.local
        it = ex.map(record, [1, 2, 3])
        assert seen == []  # nothing ran before it was asked for
        assert next(it) == -1 and seen == [1]
        assert list(it) == [-2, -3]


def test_worker_processes_give_every_result_in_the_items_order():
    with Executor(workers=2) as ex:
        assert not ex.local
        assert list(ex.map(square, list(range(12)), plus=1)) == [k * k + 1 for k in range(12)]
        done = sorted(ex.completed(square, [3, 1, 2]))
        assert done == [(0, 9), (1, 1), (2, 4)]


def test_a_lost_worker_becomes_a_result_not_the_end_of_the_run():
    with Executor(workers=2) as ex:
        out = dict(ex.completed(die_on_three, [1, 3]))
    assert out[1]["ok"] is False and "BrokenProcessPool" in out[1]["error"]
    assert lost_worker(RuntimeError("gone")) == {"ok": False, "error": "RuntimeError: gone", "where": {}}


def test_bad_settings_are_refused_by_their_option():
    with pytest.raises(UsageError, match="--workers must be >= 1"):
        Executor(workers=-1)
    with pytest.raises(UsageError, match="cannot reach the Dask scheduler|scheduler needs dask"):
        Executor(scheduler="tcp://127.0.0.1:9", option="scheduler")
