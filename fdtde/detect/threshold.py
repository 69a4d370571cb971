"""The paper's detector: an alarm while ``|δ̂| > μ`` (eq. 23).

The paper writes ``Ω̂ > μ``; the leakage term ``g_a·f_a`` changes sign with
``P_L``, so the magnitude is compared. Samples before ``settle_s`` (the start-up
of the differentiator and controller) never alarm.
"""

from __future__ import annotations

import math

import numpy as np

from fdtde.detect.base import Alarms, Detector, events
from fdtde.errors import UsageError


class ThresholdDetector(Detector):
    """``|δ̂| > μ``.

    Parameters
    ----------
    mu : float
        Threshold, in units of δ̂ (m/s³).
    settle_s : float
        Initial time during which no alarm is raised [s].
    """

    name = "threshold"

    def __init__(self, *, mu: float, settle_s: float = 1.0) -> None:
        if not (math.isfinite(mu) and mu > 0):
            raise UsageError(f"threshold mu must be positive, got {mu}")
        if settle_s < 0:
            raise UsageError(f"settle_s must be >= 0, got {settle_s}")
        self.mu = float(mu)
        self.settle_s = float(settle_s)

    def alarms(self, time: np.ndarray, residual: np.ndarray) -> Alarms:
        active = (np.abs(residual) > self.mu) & (np.asarray(time) >= self.settle_s)
        return events(time, active)
