"""Scenarios: reference trajectory, duration and fault, by name.

``healthy``: matched and mismatched disturbances, no fault (the paper's scenario 1).
``leak-abrupt``: plus the leakage of eq. (4) with ``α = 8``, ``C_t0 = 2.5e-8``,
onset 6 s (scenario 2). ``leak-incipient``: the same size growing with ``α = 0.2``
(time constant 5 s). The reference is ``20·sin(0.2πt − π/2)`` mm for 30 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.model.fault import LeakageFault


@dataclass(frozen=True)
class SineReference:
    """``y_d = offset + amplitude·sin(ω·t + phase)`` with ``ω = 2π·frequency``."""

    amplitude: float = 0.020
    frequency: float = 0.1
    phase: float = -math.pi / 2
    offset: float = 0.0

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at times ``t``; shape (len(t), 4)."""
        w = 2 * math.pi * self.frequency
        a = w * np.asarray(t, dtype=float) + self.phase
        s, c = np.sin(a), np.cos(a)
        A = self.amplitude
        return np.stack([self.offset + A * s, A * w * c, -A * w * w * s, -A * w ** 3 * c], axis=1)

    def to_dict(self) -> dict[str, float | str]:
        """Plain dictionary for metadata."""
        return {"type": "sine", "amplitude_m": self.amplitude, "frequency_hz": self.frequency,
                "phase_rad": self.phase, "offset_m": self.offset}


@dataclass(frozen=True)
class Scenario:
    """A named simulated experiment."""

    name: str
    fault: LeakageFault
    duration: float = 30.0
    reference: SineReference = field(default_factory=SineReference)

    def __post_init__(self) -> None:
        if not (self.duration > 0 and math.isfinite(self.duration)):
            raise UsageError(f"duration must be positive, got {self.duration}")

    def to_dict(self) -> dict[str, object]:
        """Plain dictionary for metadata."""
        return {"name": self.name, "duration_s": self.duration,
                "reference": self.reference.to_dict(), "fault": self.fault.to_dict(),
                "healthy": self.fault.healthy}


PAPER_CT0 = 2.5e-8
SCENARIOS = {
    "healthy": LeakageFault(onset=6.0, alpha=8.0, ct0=0.0),
    "leak-abrupt": LeakageFault(onset=6.0, alpha=8.0, ct0=PAPER_CT0),
    "leak-incipient": LeakageFault(onset=6.0, alpha=0.2, ct0=PAPER_CT0),
}


def make_scenario(name: str, *, duration: float | None = None, ct0: float | None = None,
                  alpha: float | None = None, fault_time: float | None = None) -> Scenario:
    """Scenario by name, with optional overrides of the fault and the duration.

    Parameters
    ----------
    name : str
        ``healthy``, ``leak-abrupt`` or ``leak-incipient``.
    duration : float, optional
        Seconds (default 30).
    ct0, alpha, fault_time : float, optional
        Leak size, evolution rate, onset.

    Returns
    -------
    Scenario

    Raises
    ------
    UsageError
        Unknown name, a fault given to ``healthy``, or invalid numbers.
    """
    if name not in SCENARIOS:
        raise UsageError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
    fault = SCENARIOS[name]
    if name == "healthy" and ct0 not in (None, 0.0):
        raise UsageError("scenario 'healthy' has no fault; use leak-abrupt or leak-incipient with --ct0")
    changes = {k: v for k, v in (("ct0", ct0), ("alpha", alpha), ("onset", fault_time)) if v is not None}
    fault = replace(fault, **changes) if changes else fault
    return Scenario(name=name, fault=fault, duration=30.0 if duration is None else duration)
