"""``Run``: uniformly sampled signals with metadata, the unit every command works on."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: the signals every log carries, in SI units
CORE_SIGNALS = ("y", "y_d", "p1", "p2", "u")
UNITS = {
    "t": "s",
    "y": "m",
    "y_d": "m",
    "p1": "Pa",
    "p2": "Pa",
    "p_l": "Pa",
    "u": "V",
    "delta_hat": "m/s^3",
    "eta_hat": "m/s^3",
    "s": "m/s^2",
    "psi1": "m",
    "psi2": "m/s",
    "psi3": "m/s^2",
    "x1": "m",
    "x2": "m/s",
    "x3": "Pa",
    "c_t": "m^3/(s Pa^0.5)",
    "delta": "m/s^3",
}


@dataclass
class Run:
    """One recording: time, named signals of equal length, metadata.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Seconds from the start of the recording.
    signals : dict of str to ndarray
        At least :data:`CORE_SIGNALS`; simulated runs add ground truth
        (``x1, x2, x3, c_t, delta``) and controller internals.
    metadata : dict
        Provenance: preset, scenario, seed, fault, controller, software version.
    start_ns : int
        Absolute time of the first sample, ns (log_time of the first message).
    report : LoadReport, optional
        How the log was read (map, resampling, salvage); None for simulated runs.
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    metadata: dict[str, Any] = field(default_factory=dict)
    start_ns: int = 0
    report: Any = None

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        """Signal ``name``; ``"t"`` is the time and ``"p_l"`` the load pressure ``p1 − p2``."""
        if name == "t":
            return self.time
        if name == "p_l":
            return self.signals["p1"] - self.signals["p2"]
        return self.signals[name]

    @property
    def sample_period(self) -> float:
        """Median spacing of the samples [s]."""
        return float(np.median(np.diff(self.time))) if len(self) > 1 else float("nan")

    @property
    def fault(self) -> dict[str, float] | None:
        """Ground-truth fault of a simulated run (``onset_s, alpha, ct0``), else None."""
        return self.metadata.get("fault")

    @property
    def healthy(self) -> bool | None:
        """What the metadata says: True, False, or None when it does not say."""
        h = self.metadata.get("healthy")
        return None if h is None else bool(h)

    def to_dataframe(self) -> pd.DataFrame:
        """Signals as columns, time [s] as the index."""
        import pandas as pd  # imported on use: a detection does not need it

        return pd.DataFrame(dict(self.signals), index=pd.Index(self.time, name="t"))
