"""Shared inputs of the benchmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdtde._util.atomic import atomic_output
from fdtde.io.mcap_writer import RunWriter
from fdtde.io.run import Run

#: samples generated and written at a time (a day at 1 kHz is written in bounded memory)
PIECE = 1 << 20


def _signals(t: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = t.size
    return {"y": np.round(0.02 * np.sin(0.2 * np.pi * t) / 5e-6) * 5e-6,
            "y_d": 0.02 * np.sin(0.2 * np.pi * t),
            "p1": 8e6 + 2e6 * np.cos(0.2 * np.pi * t) + rng.normal(0, 5e3, n),
            "p2": 8e6 - 2e6 * np.cos(0.2 * np.pi * t) + rng.normal(0, 5e3, n),
            "u": 0.8 * np.cos(0.2 * np.pi * t)}


def synthetic_log(path: Path, n: int, period: float = 0.005, keep: bool = True) -> dict[str, np.ndarray] | None:
    """Write an fdtde log of ``n`` samples of a sine-like motion (seeded noise), piece by piece.

    Returns its signals when ``keep`` (else None: a day-long log is never whole in memory).
    """
    rng = np.random.default_rng(0)
    md = {"source": "benchmark", "sample_period_s": period}
    kept: dict[str, list[np.ndarray]] = {}
    with atomic_output(path) as fh:
        w = RunWriter(fh, metadata=md, period=period)
        for a in range(0, n, PIECE):
            t = np.arange(a, min(n, a + PIECE)) * period
            sig = _signals(t, rng)
            w.write(Run(time=t, signals=sig, metadata=md))
            if keep:
                for k, v in sig.items():
                    kept.setdefault(k, []).append(v)
        w.close()
    return {k: np.concatenate(v) for k, v in kept.items()} if keep else None
