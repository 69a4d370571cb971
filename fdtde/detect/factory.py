"""Detectors by name: the factory that calibration files and the command line use."""

from __future__ import annotations

from typing import Any

from fdtde._util.errors import UsageError
from fdtde.detect.base import Detector
from fdtde.detect.cusum import CusumDetector
from fdtde.detect.leakage import LeakageDetector
from fdtde.detect.normalized import NormalizedCusumDetector, NormalizedThresholdDetector
from fdtde.detect.signature import LeakCusumDetector
from fdtde.detect.threshold import ThresholdDetector

DETECTORS: dict[str, type[Detector]] = {
    "threshold": ThresholdDetector,
    "cusum": CusumDetector,
    "leakage": LeakageDetector,
    "threshold-normalized": NormalizedThresholdDetector,
    "cusum-normalized": NormalizedCusumDetector,
    "cusum-leak": LeakCusumDetector,
}


def make_detector(name: str, params: dict[str, Any] | None = None) -> Detector:
    """Detector by name, optionally with the parameters a calibration file recorded.

    Parameters
    ----------
    name : str
        One of :data:`DETECTORS`.
    params : dict, optional
        Keyword arguments of the detector's class (:meth:`Detector.params` of a fitted one).

    Returns
    -------
    Detector

    Raises
    ------
    UsageError
        Unknown name or parameters.
    """
    if name not in DETECTORS:
        raise UsageError(f"unknown detector {name!r} (known: {', '.join(DETECTORS)})")
    p = dict(params or {})
    for key in ("q", "nuisance"):
        if key in p:
            p[key] = tuple(p[key])
    try:
        return DETECTORS[name](**p)
    except TypeError as exc:
        raise UsageError(f"bad parameters for detector {name}: {exc}") from None


def parse_detector_list(text: str) -> list[str]:
    """``"threshold,cusum"`` -> names, refusing unknown or repeated ones.

    Parameters
    ----------
    text : str
        Comma-separated detector names.

    Returns
    -------
    list of str
    """
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names or len(set(names)) != len(names):
        raise UsageError(f"name each detector once: {text!r}")
    for n in names:
        if n not in DETECTORS:
            raise UsageError(f"unknown detector {n!r} (known: {', '.join(DETECTORS)})")
    return names
