"""Detectors behind one interface, their streams over a log's chunks, and the alarm logic.

Six detectors (:data:`DETECTORS`): ``threshold`` (the paper's ``|δ̂| > μ``), ``cusum`` (a CUSUM
on ``|δ̂|``), ``leakage`` (an online Kalman estimate of the leakage coefficient Ĉ_t),
``threshold-normalized`` and ``cusum-normalized`` (the same two on δ̂ normalized by a healthy
operating-point model), and ``cusum-leak`` (a CUSUM of the normalized residual along the leak's
direction, :mod:`fdtde.detect.signature`). :func:`evaluate` and :class:`~fdtde.detect.stream.DetectionStream` turn a
residual into alarms and a :class:`Detection`. Fitting a detector and its threshold on healthy
logs is :mod:`fdtde.calibration`; telling which fault an alarm is, :mod:`fdtde.diagnosis`.
"""

from __future__ import annotations

from fdtde.detect.base import Alarms, Detector, Score, events
from fdtde.detect.cusum import CusumDetector
from fdtde.detect.detection import Detection
from fdtde.detect.factory import DETECTORS, make_detector, parse_detector_list
from fdtde.detect.leakage import LeakageDetector
from fdtde.detect.normalized import NormalizedCusumDetector, NormalizedThresholdDetector
from fdtde.detect.signature import LeakCusumDetector
from fdtde.detect.stream import DetectionStream, evaluate
from fdtde.detect.threshold import ThresholdDetector

__all__ = [
    "DETECTORS",
    "Alarms",
    "CusumDetector",
    "Detection",
    "DetectionStream",
    "Detector",
    "LeakCusumDetector",
    "LeakageDetector",
    "NormalizedCusumDetector",
    "NormalizedThresholdDetector",
    "Score",
    "ThresholdDetector",
    "evaluate",
    "events",
    "make_detector",
    "parse_detector_list",
]
