"""Internal leakage fault, eq. (3)-(4): ``C_t(t) = (1 − e^{−α(t−T_m)})·C_t0`` after onset."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from fdtde._util.errors import UsageError


@dataclass(frozen=True)
class LeakageFault:
    """An internal leakage fault.

    Attributes
    ----------
    onset_s : float
        Time of appearance ``T_m`` [s].
    alpha : float
        Evolution rate ``α`` [1/s]: large is abrupt, small is incipient.
    ct0 : float
        Final leakage coefficient ``C_t0`` [m³/(s·Pa^½)]; 0 means healthy.
    """

    onset_s: float = 6.0
    alpha: float = 8.0
    ct0: float = 0.0

    def __post_init__(self) -> None:
        if self.ct0 < 0 or not math.isfinite(self.ct0):
            raise UsageError(f"C_t0 must be a finite number >= 0, got {self.ct0}")
        if not (self.alpha > 0 and math.isfinite(self.alpha)):
            raise UsageError(f"alpha must be positive, got {self.alpha}")
        if not (self.onset_s >= 0 and math.isfinite(self.onset_s)):
            raise UsageError(f"fault onset must be >= 0 s, got {self.onset_s}")

    @property
    def healthy(self) -> bool:
        """True when the fault has zero size."""
        return self.ct0 == 0.0

    def coefficient(self, t: np.ndarray | float) -> np.ndarray:
        """``C_t`` at time(s) ``t``, eq. (4)."""
        t = np.asarray(t, dtype=float)
        return np.where(t < self.onset_s, 0.0, -np.expm1(-self.alpha * (t - self.onset_s)) * self.ct0)

    def to_dict(self) -> dict[str, float]:
        """Plain dictionary (ground truth written into logs)."""
        return {"onset_s": self.onset_s, "alpha": self.alpha, "ct0": self.ct0}


@nb.njit(cache=True, inline="always")
def leakage_coefficient(t: float, onset_s: float, alpha: float, ct0: float) -> float:
    """Compiled ``C_t(t)`` of eq. (4) for the simulator.

    Parameters
    ----------
    t : float
        Time [s].
    onset_s : float
        Fault onset T_m [s].
    alpha : float
        Evolution rate α [1/s].
    ct0 : float
        Final size C_t0 [m³/(s·Pa½)].

    Returns
    -------
    float
    """
    if t < onset_s or ct0 == 0.0:
        return 0.0
    return -math.expm1(-alpha * (t - onset_s)) * ct0
