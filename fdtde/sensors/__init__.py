"""Signal checks before any model: dead, stuck, noisy and spiking sensors, out-of-range readings,
and on a pump circuit its own redundancies (the charge level, the hold leak).

:mod:`~fdtde.sensors.features` turns a log into window features chunk by chunk,
:mod:`~fdtde.sensors.limits` and :mod:`~fdtde.sensors.pump` learn what healthy windows look like,
:mod:`~fdtde.sensors.model` holds the fitted checks (stored in a calibration),
:mod:`~fdtde.sensors.monitor` runs them over a log, and :mod:`~fdtde.sensors.coverage` measures
on held-out healthy logs what they detect (docs/detection.md, "Signal checks").
"""

from __future__ import annotations

from fdtde.sensors.coverage import measure_coverage
from fdtde.sensors.features import Windows, WindowStream, log_windows, window_samples
from fdtde.sensors.model import SensorModel, fit_sensor_model
from fdtde.sensors.monitor import SensorFinding, SensorMonitor, check_windows

__all__ = [
    "SensorFinding",
    "SensorModel",
    "SensorMonitor",
    "WindowStream",
    "Windows",
    "check_windows",
    "fit_sensor_model",
    "log_windows",
    "measure_coverage",
    "window_samples",
]
