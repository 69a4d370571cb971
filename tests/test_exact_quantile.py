"""Two-pass exact quantiles equal np.quantile bit for bit, whatever the chunking."""

import numpy as np
import pytest

from fdtde._util import exact_quantile
from fdtde._util.exact_quantile import exact_quantiles


@pytest.fixture(params=["kept", "two-pass"], autouse=True)
def path(request, monkeypatch):
    """Every test on both paths: values kept on the first pass, and the histogram's two passes."""
    if request.param == "two-pass":
        monkeypatch.setattr(exact_quantile, "KEEP", 0)
    return request.param

QS = [0.0, 0.001, 0.1, 0.5, 0.9, 0.95, 0.999, 1.0]


def _chunked(x, n):
    return lambda k: ({"x": x[a : a + n]} for a in range(0, x.size, n))


@pytest.mark.parametrize("kind", ["normal", "halfnormal", "repeats", "mixed-sign", "tiny", "one", "two"])
@pytest.mark.parametrize("chunk", [1, 7, 1000, 10**6])
def test_equals_numpy(kind, chunk):
    rng = np.random.default_rng(len(kind) * 31 + chunk)
    x = {
        "normal": lambda: rng.normal(3.0, 2.0, 20_001),
        "halfnormal": lambda: np.abs(rng.normal(0, 1e-3, 12_345)),
        "repeats": lambda: rng.integers(-3, 4, 5000).astype(float) * 0.25,
        "mixed-sign": lambda: np.concatenate([rng.normal(0, 1e6, 999), [0.0, -0.0, 1e-300, -1e-300]]),
        "tiny": lambda: rng.normal(0, 1, 3),
        "one": lambda: np.array([2.5]),
        "two": lambda: np.array([1.0, -1.0]),
    }[kind]()
    if chunk < 10 and x.size > 500:
        x = x[:500]
    got = exact_quantiles(_chunked(x, chunk), {"x": QS})["x"]
    want = np.quantile(x, QS)
    assert got == [float(v) for v in want]  # bit for bit


def test_non_finite_left_out_and_empty():
    x = np.array([np.nan, 1.0, np.inf, 2.0, 3.0, -np.inf])
    assert exact_quantiles(_chunked(x, 2), {"x": [0.5]})["x"] == [2.0]
    assert exact_quantiles(_chunked(np.array([np.nan]), 2), {"x": [0.5]})["x"] is None


def test_several_quantities_one_pass_pair(path):
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=3000), rng.exponential(size=3000)
    calls = []

    def passes(k):
        calls.append(k)
        return ({"a": a[i : i + 500], "b": b[i : i + 500]} for i in range(0, 3000, 500))

    got = exact_quantiles(passes, {"a": [0.25, 0.75], "b": [0.5]})
    assert calls == ([0] if path == "kept" else [0, 1])  # kept: no second pass
    assert got["a"] == list(np.quantile(a, [0.25, 0.75])) and got["b"] == [np.quantile(b, 0.5)]


def test_switches_to_histogram_past_keep(monkeypatch):
    """Past KEEP values the kept chunks are counted and the second pass runs: the same quantiles."""
    monkeypatch.setattr(exact_quantile, "KEEP", 2500)
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=3000), rng.exponential(size=3000)
    calls = []

    def passes(k):
        calls.append(k)
        return ({"a": a[i : i + 700], "b": b[i : i + 700]} for i in range(0, 3000, 700))

    got = exact_quantiles(passes, {"a": QS, "b": [0.5]})
    assert calls == [0, 1]
    assert got["a"] == [float(v) for v in np.quantile(a, QS)] and got["b"] == [np.quantile(b, 0.5)]
