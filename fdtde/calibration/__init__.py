"""Calibration on healthy logs: a detector's fit, its threshold μ, the envelope, the diagnosis bank.

:func:`calibrate` reads healthy logs chunk by chunk (:mod:`fdtde.calibration.healthy`), fits the
detector, sets μ for the target false-alarm rate (:mod:`fdtde.calibration.thresholds`), learns the
operating envelope (:mod:`fdtde.calibration.envelope`) and the diagnosis bank's own threshold, and
returns a :class:`Calibration` that evaluates and diagnoses later logs.
"""

from __future__ import annotations

from fdtde.calibration.result import Calibration, CalibrationSettings, load_calibration
from fdtde.calibration.fitting import calibrate_residuals
from fdtde.calibration.from_logs import calibrate

__all__ = [
    "Calibration",
    "CalibrationSettings",
    "calibrate",
    "calibrate_residuals",
    "load_calibration",
]
