"""What a calibration is made with: the method and its settings, the healthy data's summary, the detector.


The detector (the paper's ``threshold``: ``z = |δ̂|``; which one a calibration without one asked for
uses: :mod:`fdtde.calibration.default_detector`) first learns its reference
levels from the healthy records (:meth:`Detector.fit`), then μ is set on its
statistic ``z``. Methods (docs/detection.md: residuals are strongly autocorrelated, so
statistics are taken over run-level or window-level maxima, never over samples as
if independent):

``max-margin``
    The paper's practice (Section III-B): μ above the upper bound of the healthy
    residual, ``μ = margin · max|δ̂|`` over every healthy run after ``settle_s``.
    Needs at least ``min_healthy_s`` of healthy signal.
``quantile``
    ``μ = margin · Q_q`` where ``Q_q`` is the empirical ``q``-quantile of the maxima
    of ``|δ̂|`` over non-overlapping windows of ``window_s``. Needs at least
    ``1/(1 − q)`` windows (fewer cannot place the quantile inside the data). With
    ``margin = 1`` a healthy window exceeds μ with probability about ``1 − q``;
    the file records that expectation as false alarms per hour.
``pot``
    Calibration to a target false-alarm rate ``target_far_per_hour``
    (peaks over threshold): the maxima of ``z`` over windows of ``window_s`` above
    their ``pot_quantile`` level ``u`` are fitted by a generalized Pareto
    distribution (``scipy.stats.genpareto``, location 0), and μ is the level a
    window exceeds with probability ``target·window_s/3600``:
    ``μ = u + GPD⁻¹(1 − p/p_u)``, ``p_u`` the fraction of windows above ``u``.
    Needs at least 30 exceedances. An alarm event is then expected about
    ``target`` times per healthy hour; the sweep measures what it gets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from fdtde._util.errors import UsageError
from fdtde.detect.base import Detector
from fdtde.estimation.residual import SETTLE_S

METHODS = ("max-margin", "quantile", "pot")


#: defaults that depend on the method: (margin, window_s)
METHOD_DEFAULTS = {"max-margin": (1.2, 1.0), "quantile": (1.0, 1.0), "pot": (1.0, 5.0)}


@dataclass(frozen=True)
class CalibrationSettings:
    """Settings of a calibration method (see the module docstring).

    The defaults live here and nowhere else: ``margin`` and ``window_s`` left as None
    take the method's (:data:`METHOD_DEFAULTS`: max-margin 1.2 and 1 s, quantile 1.0 and
    1 s, pot 1.0 and 5 s).

    Parameters
    ----------
    method : {"max-margin", "quantile", "pot"}
        How μ is set.
    margin : float, optional
        Factor on the calibrated level (>= 1).
    settle_s : float
        Samples before this time [s] are ignored.
    quantile : float
        Quantile of the window maxima (quantile method).
    window_s : float, optional
        Window of the maxima [s] (quantile and pot methods).
    min_healthy_s : float
        Least healthy signal max-margin accepts [s].
    target_far_per_hour : float
        False alarms per healthy hour the pot method aims at.
    pot_quantile : float
        Level above which window maxima are fitted by the GPD (pot method).
    """

    method: str = "max-margin"
    margin: float | None = None
    settle_s: float = SETTLE_S
    quantile: float = 0.95
    window_s: float | None = None
    min_healthy_s: float = 20.0
    target_far_per_hour: float = 0.01
    pot_quantile: float = 0.9

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise UsageError(f"unknown calibration method {self.method!r} (known: {', '.join(METHODS)})")
        default_margin, default_window = METHOD_DEFAULTS[self.method]
        margin = default_margin if self.margin is None else self.margin
        window = default_window if self.window_s is None else self.window_s
        object.__setattr__(self, "margin", margin)
        object.__setattr__(self, "window_s", window)
        if not (math.isfinite(margin) and margin >= 1.0):
            raise UsageError(f"margin must be >= 1, got {margin}")
        if not (0.0 < self.quantile < 1.0):
            raise UsageError(f"quantile must be in (0, 1), got {self.quantile}")
        if not (window > 0 and self.settle_s >= 0 and self.min_healthy_s >= 0):
            raise UsageError("window_s must be > 0; settle_s and min_healthy_s >= 0")
        if not (math.isfinite(self.target_far_per_hour) and self.target_far_per_hour > 0):
            raise UsageError(f"target false-alarm rate must be positive, got {self.target_far_per_hour}")
        if not (0.0 < self.pot_quantile < 1.0):
            raise UsageError(f"pot_quantile must be in (0, 1), got {self.pot_quantile}")

    def resolved(self) -> tuple[float, float]:
        """``(margin, window_s)`` as the method uses them (the method's defaults filled in).

        Returns
        -------
        tuple of float
        """
        assert self.margin is not None and self.window_s is not None  # filled by __post_init__
        return self.margin, self.window_s

    def to_dict(self) -> dict[str, Any]:
        """The settings that apply to the method (``method`` is stored beside them)."""
        d: dict[str, Any] = {"margin": self.margin, "settle_s": self.settle_s}
        if self.method == "quantile":
            d.update(quantile=self.quantile, window_s=self.window_s)
        elif self.method == "pot":
            d.update(
                target_far_per_hour=self.target_far_per_hour, window_s=self.window_s, pot_quantile=self.pot_quantile
            )
        else:
            d.update(min_healthy_s=self.min_healthy_s)
        return d


#: the settings a calibration file may hold
SETTINGS_FIELDS = (
    "margin",
    "settle_s",
    "quantile",
    "window_s",
    "min_healthy_s",
    "target_far_per_hour",
    "pot_quantile",
)


@dataclass(frozen=True)
class HealthySummary:
    """What the healthy data of a calibration held.

    Attributes
    ----------
    n_runs : int
        Healthy records.
    duration_s : float
        Healthy signal after settling [s].
    max_abs : float or None
        Highest statistic after settling.
    n_windows : int
        Windows of the window maxima.
    window_max_median : float or None
        Median of the window maxima.
    """

    n_runs: int
    duration_s: float
    max_abs: float | None
    n_windows: int
    window_max_median: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the attributes by name."""
        return {
            "n_runs": self.n_runs,
            "duration_s": self.duration_s,
            "max_abs": self.max_abs,
            "n_windows": self.n_windows,
            "window_max_median": self.window_max_median,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HealthySummary:
        """From a calibration file (``runs``/``windows`` of files before format 2 read as ``n_``).

        Parameters
        ----------
        d : dict

        Returns
        -------
        HealthySummary
        """
        return cls(
            int(d.get("n_runs", d.get("runs", 0))),
            float(d["duration_s"]),
            d.get("max_abs"),
            int(d.get("n_windows", d.get("windows", 0))),
            d.get("window_max_median"),
        )


@dataclass(frozen=True)
class DetectorSpec:
    """Which detector a calibration is for, with its fitted parameters.

    Attributes
    ----------
    name : str
        A name of :data:`fdtde.detect.factory.DETECTORS`.
    params : dict
        Its fitted parameters (:meth:`~fdtde.detect.base.Detector.params`).
    """

    name: str
    params: dict[str, Any] = field(default_factory=dict)

    def make(self) -> Detector:
        """The fitted detector.

        Returns
        -------
        Detector
        """
        from fdtde.detect.factory import make_detector

        return make_detector(self.name, self.params)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``name`` and ``params``."""
        return {"name": self.name, "params": self.params}
