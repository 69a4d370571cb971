"""Shared inputs of the benchmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdtde._util.atomic import atomic_output
from fdtde.io.mcap.writer import RunWriter
from fdtde.io.run import Run

#: samples generated and written at a time (a day at 1 kHz is written in bounded memory)
PIECE = 1 << 20


def _signals(t: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = t.size
    return {
        "y": np.round(0.02 * np.sin(0.2 * np.pi * t) / 5e-6) * 5e-6,
        "y_d": 0.02 * np.sin(0.2 * np.pi * t),
        "p1": 8e6 + 2e6 * np.cos(0.2 * np.pi * t) + rng.normal(0, 5e3, n),
        "p2": 8e6 - 2e6 * np.cos(0.2 * np.pi * t) + rng.normal(0, 5e3, n),
        "u": 0.8 * np.cos(0.2 * np.pi * t),
    }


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


ARRAY_DEF = (
    "std_msgs/MultiArrayLayout layout\nfloat64[] data\n" + "=" * 80 + "\nMSG: std_msgs/MultiArrayLayout\n"
    "MultiArrayDimension[] dim\nuint32 data_offset\n" + "=" * 80 + "\nMSG: std_msgs/MultiArrayDimension\n"
    "string label\nuint32 size\nuint32 stride\n"
)
#: a signal map for :func:`synthetic_ros2_log`
ROS2_MAP = '[time]\nsource = "log_time"\nperiod = {period}\n' + "".join(
    f'[signals.{s}]\ntopic = "/eha/all"\nfield = "data[{i}]"\n' for i, s in enumerate(("y", "y_d", "P1", "P2", "u"))
)


def synthetic_ros2_log(path: Path, n: int, period: float = 0.001) -> None:
    """A ROS 2 recording of :func:`synthetic_log`'s signals: one ``std_msgs/Float64MultiArray``
    ``[y, y_d, p1, p2, u]`` a sample on ``/eha/all``, 10 k messages a zstd chunk (as a bag's
    storage writes them), written piece by piece with fdtde's record writer."""
    import struct

    from fdtde.io.mcap.records import ChunkedFile

    rng = np.random.default_rng(0)
    head = np.frombuffer(b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, 5) + b"\x00" * 4, np.uint8)
    with atomic_output(path) as fh:
        w = ChunkedFile(fh, profile="ros2", library="fdtde benchmark")
        w.schema(1, "std_msgs/msg/Float64MultiArray", "ros2msg", ARRAY_DEF.encode())
        w.channel(1, 1, "/eha/all", "cdr")
        step = 10_000
        for a in range(0, n, step):
            t = np.arange(a, min(n, a + step)) * period
            sig = _signals(t, rng)
            pay = np.empty((t.size, 60), np.uint8)
            pay[:, :20] = head
            vals = np.column_stack([sig[k] for k in ("y", "y_d", "p1", "p2", "u")]).astype("<f8")
            pay[:, 20:] = vals.view(np.uint8).reshape(t.size, 40)
            w.chunk([1], [pay], (1_700_000_000 * 10**9 + np.round(t * 1e9)).astype(np.int64), a)
        w.close()
