"""Mutated MCAP files (bit flips, truncations, corrupted length fields): only fdtde's own errors.

Every mutation must end in a Run or an :class:`InputError`, within a bounded time (the
hypothesis deadline) and without allocating for a hostile length field.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fdtde._util.errors import FdtdeError
from fdtde.io.reader import load_log
from fdtde.io.mcap.reader import read_run
from fdtde.io.mcap.writer import write_run
from fdtde.io.run import Run

SETTINGS = settings(
    max_examples=120,
    deadline=2000,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    t = np.arange(600) * 0.005
    rng = np.random.default_rng(0)
    run = Run(
        time=t,
        signals={k: rng.normal(size=600) * 1e-3 for k in ("y", "y_d", "u")}
        | {"p1": 8e6 + rng.normal(size=600), "p2": 8e6 + rng.normal(size=600)},
        metadata={"source": "fuzz", "healthy": True},
    )
    p = tmp_path_factory.mktemp("fuzz") / "valid.mcap"
    import fdtde.io.mcap.writer as writer

    kept, writer.MIN_CHUNK_SAMPLES = writer.MIN_CHUNK_SAMPLES, 200  # three chunks of 1 s, as at 200 Hz before
    try:
        write_run(run, p)
    finally:
        writer.MIN_CHUNK_SAMPLES = kept
    read_run(p)  # load the compiled readers before the timed examples
    return p.read_bytes()


def _mutate(raw: bytes, data) -> bytes:
    kind = data.draw(st.sampled_from(["truncate", "flip", "length", "zero"]))
    b = bytearray(raw)
    if kind == "truncate":
        return bytes(b[: data.draw(st.integers(0, len(b) - 1))])
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(b) - 1))
            b[i] ^= 1 << data.draw(st.integers(0, 7))
        return bytes(b)
    i = data.draw(st.integers(8, len(b) - 8))
    value = data.draw(st.sampled_from([0, 1, 2**31, 2**40, 2**63 - 1, 2**64 - 1])) if kind == "length" else 0
    b[i : i + 8] = struct.pack("<Q", value)
    return bytes(b)


def _check(fn):
    """A mutated file is refused with an FdtdeError, or read into a well-formed Run."""
    try:
        out = fn()
    except FdtdeError:
        return
    assert isinstance(out, Run)
    n = len(out.time)
    assert n >= 1 and np.isfinite(out.time).all()
    assert all(np.asarray(v).shape == (n,) for v in out.signals.values()), {
        k: np.asarray(v).shape for k, v in out.signals.items()
    }


@SETTINGS
@given(data=st.data())
def test_mutated_fdtde_logs(valid, tmp_path, data):
    p = tmp_path / "m.mcap"
    p.write_bytes(_mutate(valid, data))
    _check(lambda: read_run(p))
    _check(lambda: read_run(p, salvage=True))


@SETTINGS
@given(data=st.data())
def test_mutated_logs_through_a_map(valid, tmp_path, data):
    m = tmp_path / "map.toml"
    m.write_text(
        "[time]\nsource = 'log_time'\n"
        + "".join(
            f"[signals.{s}]\ntopic = '/eha/samples'\nfield = '{f}'\n"
            for s, f in (("y", "y"), ("y_d", "y_d"), ("P1", "p1"), ("P2", "p2"), ("u", "u"))
        )
    )
    p = tmp_path / "m.mcap"
    p.write_bytes(_mutate(valid, data))
    _check(lambda: load_log(p, map=m, repair=True))
    _check(lambda: load_log(p, map=m, salvage=True, repair=True))


def test_truncation_at_every_chunk_boundary_is_recovered_or_refused(valid, tmp_path):
    n_ok = 0
    for cut in range(100, len(valid), max(1, len(valid) // 60)):
        p = tmp_path / "c.mcap"
        p.write_bytes(valid[:cut])
        try:
            whole = read_run(p)  # a cut in the summary section loses no data
            assert len(whole) == 600
            continue
        except FdtdeError:
            pass
        try:
            run = read_run(p, salvage=True)
        except FdtdeError:
            continue
        n_ok += 1
        assert run.metadata["_salvage"]["lossy"] is True
        assert len(run) <= 600
    assert n_ok > 30
