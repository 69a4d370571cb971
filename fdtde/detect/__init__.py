"""Detectors behind one interface, alarm events, calibration of their thresholds.

``threshold`` (the paper's ``|δ̂| > μ``), ``cusum`` (a CUSUM on ``|δ̂|``) and
``leakage`` (an online Kalman estimate of the leakage coefficient Ĉ_t).
"""

from __future__ import annotations

from typing import Any

from fdtde.detect.base import Alarms, Detector, events
from fdtde.detect.cusum import CusumDetector
from fdtde.detect.leakage import LeakageDetector
from fdtde.detect.threshold import ThresholdDetector
from fdtde.errors import UsageError

DETECTORS: dict[str, type[Detector]] = {"threshold": ThresholdDetector, "cusum": CusumDetector,
                                        "leakage": LeakageDetector}


def make_detector(name: str, params: dict[str, Any] | None = None) -> Detector:
    """Detector by name, optionally with the parameters a calibration file recorded."""
    if name not in DETECTORS:
        raise UsageError(f"unknown detector {name!r} (known: {', '.join(DETECTORS)})")
    p = dict(params or {})
    if "q" in p:
        p["q"] = tuple(p["q"])
    try:
        return DETECTORS[name](**p)
    except TypeError as exc:
        raise UsageError(f"bad parameters for detector {name}: {exc}") from None


def parse_detector_list(text: str) -> list[str]:
    """``"threshold,cusum"`` -> names, refusing unknown or repeated ones."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names or len(set(names)) != len(names):
        raise UsageError(f"name each detector once: {text!r}")
    for n in names:
        if n not in DETECTORS:
            raise UsageError(f"unknown detector {n!r} (known: {', '.join(DETECTORS)})")
    return names


__all__ = ["Alarms", "Detector", "events", "DETECTORS", "make_detector", "parse_detector_list",
           "ThresholdDetector", "CusumDetector", "LeakageDetector"]
