"""The compiled decimal-to-double parser equals Python's float, bit for bit."""

from __future__ import annotations

import numpy as np

from fdtde.io.foreign.floatparse import T_HI, T_LO, parse_numbers


def _parse(tokens: list[bytes]):
    buf = np.frombuffer(b"".join(tokens), np.uint8)
    lens = np.array([len(t) for t in tokens])
    ends = np.cumsum(lens)
    return parse_numbers(buf, ends - lens, ends, T_HI, T_LO)


def test_random_doubles_round_trip_exactly():
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            rng.normal(size=200_000),
            rng.normal(size=100_000) * 1e7,
            rng.uniform(-1e-6, 1e-6, 100_000),
            10.0 ** rng.uniform(-300, 300, 100_000),
            rng.integers(-(10**9), 10**9, 50_000).astype(float),
        ]
    )
    tokens = (
        [repr(float(v)).encode() for v in x]
        + [f"{v:.6f}".encode() for v in x[:50_000]]
        + [f"{v:.9e}".encode() for v in x[:50_000]]
    )
    vals, ok = _parse(tokens)
    ref = np.array([float(t) for t in tokens])
    assert ok.mean() > 0.999
    np.testing.assert_array_equal(vals[ok], ref[ok])
    assert np.array_equal(vals[ok].view(np.uint64), ref[ok].view(np.uint64))


def test_edge_cases():
    tokens = [
        b"0",
        b"-0.0",
        b"1",
        b"1e0",
        b"5e-324",
        b"1.7976931348623157e308",
        b"2.2250738585072014e-308",
        b"9007199254740993",
        b"0.1",
        b"123456789012345678901234",
        b"1e400",
        b"-",
        b"1.2.3",
    ]
    vals, ok = _parse(tokens)
    for t, v, good in zip(tokens, vals, ok):
        if good:
            assert v == float(t) or (v == 0 and float(t) == 0), t
    assert not ok[-1] and not ok[-2]  # malformed: left to the exact parser, which refuses them
