"""Calibrate a detector's threshold μ from healthy residuals; read/write calibration files.

The detector (default ``threshold``: ``z = |δ̂|``) first learns its reference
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

import datetime as _dt
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


from fdtde._util.version import __version__
from fdtde._util.atomic import write_text_atomic
from fdtde._util.errors import InputError, UsageError
from fdtde.detect.base import Detector
from fdtde.detect.detection import Detection
from fdtde.detect.leakage import LeakageDetector
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import SETTLE_S, Residual, compute_residual
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.model.presets import preset_from_dict
from fdtde.diagnosis.bank import WINDOW_S as DIAGNOSIS_WINDOW_S

METHODS = ("max-margin", "quantile", "pot")
FORMAT = "fdtde-calibration/1"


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
        margin, window = METHOD_DEFAULTS[self.method]
        if self.margin is None:
            object.__setattr__(self, "margin", margin)
        if self.window_s is None:
            object.__setattr__(self, "window_s", window)
        if not (math.isfinite(self.margin) and self.margin >= 1.0):
            raise UsageError(f"margin must be >= 1, got {self.margin}")
        if not (0.0 < self.quantile < 1.0):
            raise UsageError(f"quantile must be in (0, 1), got {self.quantile}")
        if not (self.window_s > 0 and self.settle_s >= 0 and self.min_healthy_s >= 0):
            raise UsageError("window_s must be > 0; settle_s and min_healthy_s >= 0")
        if not (math.isfinite(self.target_far_per_hour) and self.target_far_per_hour > 0):
            raise UsageError(f"target false-alarm rate must be positive, got {self.target_far_per_hour}")
        if not (0.0 < self.pot_quantile < 1.0):
            raise UsageError(f"pot_quantile must be in (0, 1), got {self.pot_quantile}")

    def to_dict(self) -> dict[str, Any]:
        """The settings that apply to the method."""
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


@dataclass
class Calibration:
    """A calibrated threshold with everything needed to reproduce and trust it."""

    mu: float
    method: str
    settings: dict[str, Any]
    detector_spec: dict[str, Any]
    estimator: dict[str, Any]
    model: dict[str, Any]
    inputs: list[dict[str, Any]]
    healthy: dict[str, Any]
    expected: dict[str, Any]
    envelope: dict[str, Any] = field(default_factory=dict)
    sizer: dict[str, Any] = field(default_factory=dict)
    bank: dict[str, Any] = field(default_factory=dict)
    software_version: str = __version__
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"))

    @property
    def settle_s(self) -> float:
        """Initial time without alarms [s]."""
        return float(self.settings.get("settle_s", SETTLE_S))

    def detector(self) -> Detector:
        """The fitted detector this calibration is for (its threshold is :attr:`mu`)."""
        from fdtde.detect.factory import make_detector

        return make_detector(self.detector_spec["name"], self.detector_spec.get("params"))

    def residual(self, run: Run, *, path: str | None = None) -> Residual:
        """The residual of ``run`` with this calibration's model and estimator settings.

        Parameters
        ----------
        run : Run
            A log.
        path : str, optional
            Named in error messages.

        Returns
        -------
        Residual
        """
        return compute_residual(
            run,
            preset=preset_from_dict(self.model, source="calibration"),
            estimator=ResidualEstimator.from_dict(self.estimator),
            path=path,
        )

    def diagnose(
        self, run: Run | LogChunks, *, window_s: float = DIAGNOSIS_WINDOW_S, path: str | None = None, detection=None
    ):
        """Which fault a log's alarm is, and its size (:func:`fdtde.diagnosis.bank.diagnose`).

        Parameters
        ----------
        run : Run or LogChunks
            A log (read chunk by chunk: a long one is diagnosed on the window before its alarm).
        window_s : float
            Seconds after the first alarm that are fitted.
        path : str, optional
            Named in errors.
        detection : Detection, optional
            :meth:`evaluate` of ``run`` when already made (not computed again).

        Returns
        -------
        Diagnosis
        """
        from fdtde.diagnosis.bank import diagnose

        return diagnose(run, self, window_s=window_s, path=path, detection=detection)

    def coverage_warnings(self, target_far_per_hour: float | None = None) -> list[str]:
        """What the healthy data did not cover: conditions never seen, and hours too few for a rate.

        A false-alarm rate can be verified on healthy data only down to ``3/H`` per hour after
        ``H`` hours without an alarm (the rule of three, 95 %); a target below it needs more.

        Parameters
        ----------
        target_far_per_hour : float, optional
            The rate the threshold is meant for (default the calibration's own target, else 0.1).

        Returns
        -------
        list of str
            One line per warning; empty when the data cover what they should.
        """
        from fdtde.detect.conditions import unseen_conditions

        out = []
        what = {"at_rest": "rest (|speed| < 0.5 mm/s for 0.3 s or more)", "breakaway": "break away from rest"}
        for c in unseen_conditions(self.envelope):
            out.append(
                f"the healthy logs never {what.get(c, c)}: a later log's samples there are outside "
                "calibration and its alarms there are not reported as a leak; calibrate on healthy logs "
                "that do (a profile with holds)"
            )
        target = target_far_per_hour or self.settings.get("target_far_per_hour") or 0.1
        hours = float(self.healthy.get("duration_s", 0.0)) / 3600.0
        need = 3.0 / target
        if hours < need:
            out.append(
                f"{hours:.2f} h of healthy data verify a false-alarm rate only down to "
                f"{3.0 / max(hours, 1e-9):.3g} per hour; {target:g} per hour needs {need:.3g} h "
                f"({need - hours:.3g} h more)"
            )
        return out

    def evaluate(
        self,
        run: Run | Residual | LogChunks,
        *,
        size: bool = False,
        path: str | None = None,
        keep_series: bool = True,
        on_chunk=None,
    ) -> Detection:
        """Alarms of a log against this calibration (what ``fdtde detect`` reports).

        The log is processed in chunks (:mod:`fdtde.detect.stream`): a log read with
        :func:`fdtde.io.reader.open_log` in bounded memory, whatever its length.

        Parameters
        ----------
        run : Run, Residual or LogChunks
            A log (its residual is computed with the calibration's settings), a residual
            already computed with them, or a log read chunk by chunk.
        size : bool
            Also estimate the leak size Ĉ_t ± σ when the detector does not (the nightly trend).
        path : str, optional
            The log's path, named in errors and copied into the result.
        keep_series : bool
            Keep the per-sample series (``to_dataframe``, figures); off, memory stays bounded.
        on_chunk : callable, optional
            ``on_chunk(run_chunk, columns)`` after each chunk, with the chunk's series (the
            columns of ``to_dataframe``): ``fdtde detect -o`` writes them as they come.

        Returns
        -------
        Detection
        """
        from fdtde.detect.stream import DetectionStream
        from fdtde.estimation.residual import ResidualStream
        from fdtde.io.chunks import chunks_of

        meta = {} if isinstance(run, Residual) else run.metadata
        det = self.detector()
        sizer = None
        if size and det.name != "leakage":  # Ĉ_t ± σ beside another detector's statistic
            sizer = LeakageDetector(**{"bias": 0.0, **self.sizer})
        healthy = meta.get("healthy")
        fault = meta.get("fault") if healthy is False else None
        stream = DetectionStream(
            det,
            self.mu,
            settle_s=self.settle_s,
            onset_s=fault.get("onset_s") if fault else None,
            envelope=self.envelope,
            sizer=sizer,
            keep_series=keep_series,
        )
        if isinstance(run, Residual):
            stream.push(run)
        else:
            rs = ResidualStream(
                preset_from_dict(self.model, source="calibration"),
                ResidualEstimator.from_dict(self.estimator),
                path=path,
            )
            for chunk in chunks_of(run) if isinstance(run, Run) else run:
                cols = stream.push(rs.push(chunk))
                if on_chunk is not None:
                    on_chunk(chunk, cols)
        return stream.result(
            fault=fault,
            healthy_in_metadata=None if healthy is None else bool(healthy),
            input=None if path is None else str(path),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "format": FORMAT,
            "mu": self.mu,
            "method": self.method,
            "settings": self.settings,
            "detector": self.detector_spec,
            "expected": self.expected,
            "healthy": self.healthy,
            "inputs": self.inputs,
            "estimator": self.estimator,
            "preset": self.model,
            "envelope": self.envelope,
            "sizer": self.sizer,
            "bank": self.bank,
            "software_version": self.software_version,
            "created": self.created,
        }

    def save(self, path: str | Path) -> None:
        """Write the calibration file atomically.

        Parameters
        ----------
        path : str or Path
            A ``.json`` file; read back with :func:`load_calibration`.
        """
        write_text_atomic(path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file written by :meth:`Calibration.save`.

    Raises
    ------
    InputError
        Missing file, not JSON, or not an fdtde calibration.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such calibration file", path=path)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not a JSON file ({exc})", path=path) from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise InputError(f"not an fdtde calibration file (format must be {FORMAT!r})", path=path)
    try:
        mu = float(d["mu"])
        cal = Calibration(
            mu=mu,
            method=d["method"],
            settings=d["settings"],
            detector_spec=d.get("detector", {"name": "threshold", "params": {}}),
            estimator=d["estimator"],
            model=d["preset"],
            inputs=d["inputs"],
            healthy=d["healthy"],
            expected=d["expected"],
            envelope=d.get("envelope", {}),
            sizer=d.get("sizer", {}),
            bank=d.get("bank", {}),
            software_version=d["software_version"],
            created=d["created"],
        )
        ResidualEstimator.from_dict(cal.estimator)
        cal.detector()
    except (KeyError, TypeError, ValueError, UsageError) as exc:
        raise InputError(f"incomplete calibration file ({exc})", path=path) from None
    if not (math.isfinite(mu) and mu > 0):
        raise InputError(f"calibration mu = {mu} is not a positive number", path=path)
    return cal
