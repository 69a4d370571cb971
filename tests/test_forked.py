"""Forked workers over data in memory (fdtde/_util/forked.py) and the chunk memo (fdtde/_util/chunk_memo.py):
the same results as in this process, in the items' order."""

from __future__ import annotations

import gc
import os

import numpy as np
import pytest

from fdtde import api
from fdtde._util import forked
from fdtde._util.chunk_memo import MISS, ChunkMemo
from fdtde._util.errors import CalibrationError
from fdtde._util.forked import can_fork, fork_map

needs_fork = pytest.mark.skipif(not can_fork(), reason="this platform does not fork safely")


@needs_fork
def test_fork_map_returns_in_order_from_other_processes_and_inherits_closures():
    data = np.arange(10.0)  # inherited, not sent
    got = fork_map(lambda i: (i, float(data[i] ** 2), os.getpid()), list(range(10)), workers=2)
    assert [g[:2] for g in got] == [(i, float(i * i)) for i in range(10)]
    assert os.getpid() not in {g[2] for g in got}  # the tasks ran on workers
    assert forked._TASK is None


def test_fork_map_runs_here_with_one_worker_or_one_item_or_no_fork(monkeypatch):
    here = os.getpid()
    assert fork_map(lambda i: os.getpid(), [1, 2, 3], workers=1) == [here] * 3
    assert fork_map(lambda i: os.getpid(), [1], workers=2) == [here]
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    assert fork_map(lambda i: os.getpid(), [1, 2], workers=2) == [here] * 2


@needs_fork
def test_an_exception_in_a_task_is_raised_here_and_a_nested_map_runs_in_its_worker():
    def task(i):
        if i == 3:
            raise CalibrationError("too little data")
        return i

    with pytest.raises(CalibrationError, match="too little data"):
        fork_map(task, list(range(5)), workers=2)
    assert forked._TASK is None  # cleared after a failure too
    inner = fork_map(lambda i: fork_map(lambda j: os.getpid(), [0, 1], workers=2), [0, 1], workers=2)
    assert all(len(set(pids)) == 1 for pids in inner)  # each worker ran its inner map itself


def test_chunk_memo_keeps_one_value_per_live_chunk_for_its_key():
    class Chunk:
        pass

    memo, a, b = ChunkMemo(), Chunk(), Chunk()
    assert memo.get(a, 1) is MISS
    memo.put(a, 1, "a1")
    memo.put(b, 1, "b1")
    assert memo.get(a, 1) == "a1" and memo.get(b, 1) == "b1"
    assert memo.get(a, 2) is MISS  # another key: computed again
    memo.put(a, 2, "a2")
    assert memo.get(a, 2) == "a2" and memo.get(a, 1) is MISS  # the last key only
    del a
    gc.collect()
    assert len(memo) == 1  # the entry went with its chunk


@needs_fork
def test_held_out_folds_on_workers_equal_folds_here(tmp_path, monkeypatch):
    """auto on four short simulated logs: every candidate's held-out record and the coverage of the signal
    checks, forked and here, are equal."""
    kw = dict(preset="bench", profile="pick-and-place", duration_s=12.0, day=1)
    runs = [api.simulate(seed=s, profile_seed=s, **kw) for s in (21, 22, 23, 24)]
    forked_cal = api.calibrate(runs, detector="auto")
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    here = api.calibrate(runs, detector="auto")
    a, b = forked_cal.to_dict(), here.to_dict()
    assert a["validation"]["groups"] == 4
    for k in ("validation", "sensor_coverage", "mu", "detector"):
        assert a[k] == b[k]


@needs_fork
def test_fork_call_runs_beside_this_process_and_a_forgotten_one_is_stopped():
    import multiprocessing as mp
    import time

    from fdtde._util.forked import fork_call

    job = fork_call(lambda: os.getpid())
    assert job.result()[0] != os.getpid()
    slow = fork_call(lambda: time.sleep(30))
    assert mp.active_children()  # its worker runs
    t0 = time.perf_counter()
    del slow  # an error before its result was asked for: the worker is stopped, not waited for
    gc.collect()
    assert not mp.active_children() and time.perf_counter() - t0 < 5
    here = fork_call(lambda: os.getpid(), fork=False)
    assert here.result() == [os.getpid()]


@needs_fork
def test_a_result_asked_for_twice_is_not_computed_again():
    from fdtde._util.forked import fork_start

    calls = []
    job = fork_start(lambda i: (calls.append(i), os.getpid())[1], [0, 1], workers=2)
    first = job.result()
    assert job.result() == first and not calls  # the workers' results, kept; nothing ran here
    here = fork_start(lambda i: calls.append(i) or i, [0, 1], workers=1)
    assert here.result() == here.result() == [0, 1] and calls == [0, 1]  # run here once
