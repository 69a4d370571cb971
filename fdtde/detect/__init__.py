"""Detectors behind one interface, alarm events, calibration of their thresholds.

``threshold`` (the paper's ``|δ̂| > μ``), ``cusum`` (a CUSUM on ``|δ̂|``) and
``leakage`` (an online Kalman estimate of the leakage coefficient Ĉ_t).
"""

from __future__ import annotations

from fdtde.detect.base import Alarms, Detector, Score, events
from fdtde.detect.calibration import Calibration, CalibrationSettings, load_calibration
from fdtde.detect.fitting import calibrate
from fdtde.detect.cusum import CusumDetector
from fdtde.detect.detection import Detection, evaluate
from fdtde.detect.factory import DETECTORS, make_detector, parse_detector_list
from fdtde.detect.leakage import LeakageDetector
from fdtde.detect.threshold import ThresholdDetector

__all__ = ["Alarms", "Detector", "Score", "events", "DETECTORS", "make_detector", "parse_detector_list",
           "ThresholdDetector", "CusumDetector", "LeakageDetector", "Detection", "evaluate",
           "Calibration", "CalibrationSettings", "calibrate", "load_calibration"]
