"""Shared inputs of the benchmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdtde.io.mcap_writer import write_run
from fdtde.io.run import Run


def synthetic_log(path: Path, n: int, period: float = 0.005) -> dict[str, np.ndarray]:
    """Write an fdtde log of ``n`` samples of a sine-like motion (seeded noise); returns its signals."""
    rng = np.random.default_rng(0)
    t = np.arange(n) * period
    sig = {"y": np.round(0.02 * np.sin(0.2 * np.pi * t) / 5e-6) * 5e-6,
           "y_d": 0.02 * np.sin(0.2 * np.pi * t),
           "p1": 8e6 + 2e6 * np.cos(0.2 * np.pi * t) + rng.normal(0, 5e3, n),
           "p2": 8e6 - 2e6 * np.cos(0.2 * np.pi * t) + rng.normal(0, 5e3, n),
           "u": 0.8 * np.cos(0.2 * np.pi * t)}
    write_run(Run(time=t, signals=sig, metadata={"source": "benchmark", "sample_period_s": period}), path)
    return sig
