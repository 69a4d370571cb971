"""A calibration: the fitted detector, its threshold μ, the envelope, the bank; read and written as JSON.

How μ is set (the methods) is in :mod:`fdtde.calibration.settings`; how it is fitted, in
:mod:`fdtde.calibration.fitting`.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde._util.version import __version__
from fdtde._util.atomic import write_text_atomic
from fdtde._util.errors import InputError, UsageError
from fdtde.detect.detection import Detection
from fdtde.detect.leakage import LeakageDetector
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.modelfit import FLOOR as MODEL_FIT_FLOOR
from fdtde.estimation.modelfit import ModelFit, ModelFitStream
from fdtde.estimation.residual import Residual, compute_residual
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.model.params import Preset
from fdtde.model.presets import preset_from_dict
from fdtde.detect.conditions import Envelope
from fdtde.diagnosis.bank import diagnose
from fdtde.diagnosis.bank_scan import BankThreshold
from fdtde.diagnosis.settings import DiagnosisSettings
from fdtde.sensors.model import SensorModel
from fdtde.calibration.settings import SETTINGS_FIELDS, CalibrationSettings, DetectorSpec, HealthySummary

#: the format written; 2 names counts ``n_`` and stores the diagnosis settings
FORMAT = "fdtde-calibration/2"
#: the formats read (a file of format 1 loads with the diagnosis defaults of its day)
FORMATS = ("fdtde-calibration/1", FORMAT)

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Callable, Iterator


@dataclass
class Calibration:
    """A calibrated threshold with everything needed to reproduce and trust it.

    Attributes
    ----------
    mu : float
        The threshold on the detector's statistic.
    settings : CalibrationSettings
        The method and its settings.
    detector : DetectorSpec
        The detector and its fitted parameters (``detector.make()`` builds it).
    expected : dict
        What the method expects of the threshold (false alarms per hour where it says).
    healthy : HealthySummary
        What the healthy data held.
    inputs : list of dict
        Provenance of each healthy log (path, SHA-256, samples, profile...).
    estimator : ResidualEstimator
        The SOED and TDE settings the residuals were made with.
    preset : Preset
        The model the residuals were made with.
    envelope : Envelope or None
        The operating envelope the healthy logs covered.
    sizer : dict
        Parameters of the leak sizer reported beside another detector (empty: none).
    bank : BankThreshold or None
        The diagnosis bank's own threshold (None: no healthy log was long enough).
    diagnosis : DiagnosisSettings
        The diagnosis bank's settings, honoured by every diagnosis made with this calibration.
    validation : dict
        The detector's false alarms on held-out groups of the healthy logs
        (:mod:`fdtde.calibration.validation`: ``alarms``, ``hours``, ``alarms_per_hour``, ``passed``,
        ``folds``; with ``--detector auto`` also ``selection``, why it was chosen, and ``candidates``);
        empty when not cross-validated.
    model_fit : dict
        How much of the healthy logs the preset's model explains (:mod:`fdtde.estimation.modelfit`):
        ``r2`` pooled over the logs, ``per_log``, ``floor``, ``windows``, ``duration_s`` (empty for a
        calibration of residuals alone, or a file older than the figure).
    sensors : SensorModel or None
        The signal checks learned from the healthy logs (:mod:`fdtde.sensors`; None for a
        calibration of residuals alone, or a file older than them).
    sensor_coverage : dict
        What the signal checks detect on held-out healthy logs with sensor faults added
        (:func:`fdtde.sensors.coverage.measure_coverage`; empty with one group).
    leak_spread : dict
        The leak estimate Ĉ_t of each healthy log (``per_log``, its ``mean`` and ``std`` across logs,
        ``n_logs``) and the healthy logs' median ``|P_L|`` (``p_ref``): a later estimate is read against
        that spread, not against its formal σ (empty: not measured).
    software_version, created : str
        Which fdtde made it, and when.
    """

    mu: float
    settings: CalibrationSettings
    detector: DetectorSpec
    expected: dict[str, Any]
    healthy: HealthySummary
    inputs: list[dict[str, Any]]
    estimator: ResidualEstimator
    preset: Preset
    envelope: Envelope | None = None
    sizer: dict[str, Any] = field(default_factory=dict)
    bank: BankThreshold | None = None
    diagnosis: DiagnosisSettings = field(default_factory=DiagnosisSettings)
    model_fit: dict[str, Any] = field(default_factory=dict)
    validation: dict[str, Any] = field(default_factory=dict)
    sensors: SensorModel | None = None
    sensor_coverage: dict[str, Any] = field(default_factory=dict)
    leak_spread: dict[str, Any] = field(default_factory=dict)
    software_version: str = __version__
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"))

    @property
    def method(self) -> str:
        """The calibration method (``settings.method``)."""
        return self.settings.method

    @property
    def settle_s(self) -> float:
        """Initial time without alarms [s]."""
        return float(self.settings.settle_s)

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
        return compute_residual(run, preset=self.preset, estimator=self.estimator, path=path)

    def _log(self, run: Any, path: str | None, read: Any, extra: bool = False) -> tuple[Any, str | None]:
        """A path opened with ``read`` (:class:`~fdtde.io.source.ReadOptions`), this calibration's preset by default."""
        from fdtde.io.source import ReadOptions

        if isinstance(run, (Run, LogChunks, Residual)):
            return run, path
        return ReadOptions.of(read, preset=self.preset).log(run, extra=extra), path or str(run)

    def diagnose(
        self,
        run: Run | LogChunks | str | Path,
        *,
        window_s: float | None = None,
        settings: DiagnosisSettings | None = None,
        path: str | None = None,
        detection: Detection | None = None,
        separation: Run | str | Path | None = None,
        read: Any = None,
    ):
        """Which fault a log's alarm is, and its size (:func:`fdtde.diagnosis.bank.diagnose`).

        Parameters
        ----------
        run : Run, LogChunks, str or Path
            A log (read chunk by chunk: a long one is diagnosed on the window before its alarm); a
            path is opened with ``read``.
        window_s : float, optional
            Seconds after the first alarm that are fitted; default this calibration's
            (``diagnosis.window_s``).
        settings : DiagnosisSettings, optional
            The bank's settings; default this calibration's (:attr:`diagnosis`).
        path : str, optional
            Named in errors.
        detection : Detection, optional
            :meth:`evaluate` of ``run`` when already made (not computed again).
        separation : Run, str or Path, optional
            A separation experiment's log of the same bench, recorded after the alarm (``fdtde excite
            --separate``); used when the log alone leaves two hypotheses indistinguishable.
        read : ReadOptions or dict, optional
            How a path is read (:class:`~fdtde.io.source.ReadOptions`: ``map``, ``preset`` — default
            this calibration's —, ``repair``, ``salvage``); ``separation`` is read alike.

        Returns
        -------
        Diagnosis
        """
        log, path = self._log(run, path, read)
        sep: Run | None = None
        if separation is not None:
            sep = separation if isinstance(separation, Run) else self._log(separation, None, read, extra=True)[0].read()
        return self._diagnose(log, window_s=window_s, settings=settings, path=path, detection=detection, separation=sep)

    def _diagnose(
        self,
        run: Run | LogChunks,
        *,
        window_s: float | None,
        settings: DiagnosisSettings | None,
        path: str | None,
        detection: Detection | None,
        separation: Run | None,
    ):
        """:meth:`diagnose` of a log already opened."""
        if detection is None:
            detection = self.evaluate(run, path=path, keep_series=not isinstance(run, LogChunks))
        d = diagnose(
            run, self, window_s=window_s, settings=settings, path=path, detection=detection, separation=separation
        )
        if not detection.sensor_faults:
            return d
        # a signal check's finding comes before any model: the bank's fit rests on the suspect signal
        first = detection.sensor_faults[0]
        bank_said = d.diagnosis if d.diagnosis != first.fault else None
        circuit = first.fault in ("cross-port-leak", "pump-volumetric-loss")  # the pump's redundancies, not a sensor
        what = (
            f"the pump circuit's own redundancies found {first.fault} ({first.evidence})"
            if circuit
            else f"a signal check found {first.fault} on {first.signal} before any model"
        )
        reason = what + (
            (
                f" (the residual bank said {bank_said})"
                if circuit
                else f" (the residual bank, fitted on that signal and not trusted, said {bank_said})"
            )
            if bank_said
            else ""
        )
        return replace(
            d,
            diagnosis=first.fault,
            reason=reason,
            first_alarm_s=first.time_s if d.first_alarm_s is None else min(first.time_s, d.first_alarm_s),
            isolated_at_s=first.time_s,
            detected_by="signal-checks",
            sensor_faults=list(detection.sensor_faults),
        )

    def coverage_warnings(self, target_far_per_hour: float | None = None) -> list[str]:
        """What the healthy data did not cover (:func:`~fdtde.calibration.data_coverage.coverage_warnings`).

        Parameters
        ----------
        target_far_per_hour : float, optional
            The rate the threshold is meant for (default the calibration's own target, else 0.1).

        Returns
        -------
        list of str
        """
        from fdtde.calibration.data_coverage import coverage_warnings

        return coverage_warnings(self, target_far_per_hour)

    def evaluate(
        self,
        run: Run | Residual | LogChunks | str | Path,
        *,
        size: bool = False,
        path: str | None = None,
        keep_series: bool = True,
        on_chunk: Callable[[Run, dict[str, np.ndarray]], None] | None = None,
        read: Any = None,
    ) -> Detection:
        """Alarms of a log against this calibration (what ``fdtde detect`` reports).

        The log is processed in chunks (:mod:`fdtde.detect.stream`): a log read with
        :func:`fdtde.io.reader.open_log` in bounded memory, whatever its length.

        Parameters
        ----------
        run : Run, Residual, LogChunks, str or Path
            A log (its residual is computed with the calibration's settings), a residual
            already computed with them, a log read chunk by chunk, or its path (opened with ``read``).
        size : bool
            Also estimate the leak size Ĉ_t ± σ when the detector does not (the nightly trend).
        path : str, optional
            The log's path, named in errors and copied into the result.
        keep_series : bool
            Keep the per-sample series (``to_dataframe``, figures); off, memory stays bounded.
        on_chunk : callable, optional
            ``on_chunk(run_chunk, columns)`` after each chunk, with the chunk's series (the
            columns of ``to_dataframe``): ``fdtde detect -o`` writes them as they come.
        read : ReadOptions or dict, optional
            How a path is read (:class:`~fdtde.io.source.ReadOptions`: ``map``, ``preset`` — default
            this calibration's —, ``repair``, ``salvage``).

        Returns
        -------
        Detection
        """
        log, path = self._log(run, path, read, extra=on_chunk is not None)
        return self._evaluate(log, size=size, path=path, keep_series=keep_series, on_chunk=on_chunk)

    def _evaluate(
        self,
        run: Run | Residual | LogChunks,
        *,
        size: bool,
        path: str | None,
        keep_series: bool,
        on_chunk: Callable[[Run, dict[str, np.ndarray]], None] | None,
    ) -> Detection:
        """:meth:`evaluate` of a log already opened."""
        from fdtde._util.ahead import ahead
        from fdtde.detect.stream import DetectionStream
        from fdtde.estimation.residual import ResidualStream
        from fdtde.io.chunks import chunks_of

        meta = {} if isinstance(run, Residual) else run.metadata
        det = self.detector.make()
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
        fit = ModelFitStream(self.preset.plant, settle_s=self.settle_s)
        monitor = None
        if self.sensors is not None and not isinstance(run, Residual):
            from fdtde.sensors.monitor import SensorMonitor

            monitor = SensorMonitor(self.sensors)
        if isinstance(run, Residual):
            stream.push(run)
            fit.push(run)
        else:
            rs = ResidualStream(self.preset, self.estimator, path=path)
            chunks = chunks_of(run) if isinstance(run, Run) else run

            def residuals() -> Iterator[tuple[Run, Residual]]:
                for chunk in chunks:
                    yield chunk, rs.push(chunk)

            # the next chunk's residual (a compiled nogil pass) on a thread while this one is scored
            for chunk, res in ahead(residuals, name="fdtde-residual"):
                cols = stream.push(res)
                fit.push(res)
                if monitor is not None:
                    monitor.push(chunk)
                if on_chunk is not None:
                    on_chunk(chunk, cols)
        found = stream.result(
            fault=fault,
            healthy_in_metadata=None if healthy is None else bool(healthy),
            input=None if path is None else str(path),
        )
        found = self._with_model_fit(found, fit.result())
        if found.ct_hat is not None and self.leak_spread.get("n_logs", 0) >= 2:
            found = replace(found, leak=self.read_leak(found.ct_hat, found.ct_hat_std or 0.0))
        if monitor is not None:
            found = replace(found, sensor_faults=tuple(monitor.result()), coverage=self.coverage_summary())
        return found

    def read_leak(self, ct_hat: float, ct_std: float) -> dict[str, Any]:
        """A leak estimate read against the healthy logs' spread (:func:`~fdtde.calibration.leak_reading.read_leak`).

        Parameters
        ----------
        ct_hat, ct_std : float
            The estimate Ĉ_t and its formal σ [m³/(s·Pa½)].

        Returns
        -------
        dict
        """
        from fdtde.calibration.leak_reading import read_leak

        return read_leak(self.leak_spread, ct_hat, ct_std)

    def coverage_summary(self) -> dict[str, Any]:
        """What this calibration's signal checks see and cannot see, for a detection to carry.

        Returns
        -------
        dict
            ``sees`` and ``cannot_see`` (phrases), ``held_out`` (logs, hours, false findings on
            them), ``smallest`` (per fault and signal, the smallest size detected in ≥ 95 % of the
            held-out cases).
        """
        from fdtde.sensors.summary import coverage_summary

        return coverage_summary(self.sensors, self.sensor_coverage)

    def _with_model_fit(self, det: Detection, fit: ModelFit) -> Detection:
        """The detection with the log's model-fit figure, marked when much worse than calibration's."""
        ref = self.model_fit.get("r2") if self.model_fit else None
        doc: dict[str, Any] = fit.to_dict() | {"r2": fit.r2 if np.isfinite(fit.r2) else None}
        doc["calibration_r2"] = ref
        doc["worse_than_calibration"] = bool(ref is not None and fit.worse_than(float(ref)))
        # a calibration forced past the floor (--min-model-fit off) says so on every result it gives
        doc["calibration_below_floor"] = self.below_model_fit_floor
        doc["floor"] = MODEL_FIT_FLOOR
        doc["below_floor"] = bool(doc["r2"] is not None and doc["r2"] < MODEL_FIT_FLOOR)
        return replace(det, model_fit=doc)

    @property
    def below_model_fit_floor(self) -> bool:
        """True when this calibration's model explains less of its healthy logs than the floor (it was forced)."""
        r2 = self.model_fit.get("r2") if self.model_fit else None
        return bool(r2 is not None and r2 < MODEL_FIT_FLOOR)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: what the calibration file holds (format :data:`FORMAT`)."""
        return {
            "format": FORMAT,
            "mu": self.mu,
            "method": self.method,
            "settings": self.settings.to_dict(),
            "detector": self.detector.to_dict(),
            "expected": self.expected,
            "healthy": self.healthy.to_dict(),
            "inputs": self.inputs,
            "estimator": self.estimator.to_dict(),
            "preset": self.preset.to_dict(),
            "envelope": self.envelope.to_dict() if self.envelope is not None else {},
            "sizer": self.sizer,
            "bank": self.bank.to_dict() if self.bank is not None else {},
            "diagnosis": self.diagnosis.to_dict(),
            "model_fit": self.model_fit,
            "validation": self.validation,
            "sensors": self.sensors.to_dict() if self.sensors is not None else {},
            "sensor_coverage": self.sensor_coverage,
            "leak_spread": self.leak_spread,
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
    if not isinstance(d, dict) or d.get("format") not in FORMATS:
        raise InputError(f"not an fdtde calibration file (format must be {FORMAT!r})", path=path)
    try:
        mu = float(d["mu"])
        preset = d["preset"]
        settings = {k: v for k, v in d["settings"].items() if k in SETTINGS_FIELDS}
        cal = Calibration(
            mu=mu,
            settings=CalibrationSettings(method=d["method"], **settings),
            detector=DetectorSpec(**d.get("detector", {"name": "threshold", "params": {}})),
            expected=d["expected"],
            healthy=HealthySummary.from_dict(d["healthy"]),
            inputs=d["inputs"],
            estimator=ResidualEstimator.from_dict(d["estimator"]),
            preset=preset_from_dict(preset, source=str(preset.get("source") or path)),
            envelope=Envelope.from_dict(d.get("envelope")),
            sizer=d.get("sizer", {}),
            bank=BankThreshold.from_dict(d.get("bank")),
            diagnosis=DiagnosisSettings.from_dict(d.get("diagnosis")),
            model_fit=dict(d.get("model_fit") or {}),
            validation=dict(d.get("validation") or {}),
            sensors=SensorModel.from_dict(d.get("sensors")),
            sensor_coverage=dict(d.get("sensor_coverage") or {}),
            leak_spread=dict(d.get("leak_spread") or {}),
            software_version=d["software_version"],
            created=d["created"],
        )
        cal.detector.make()
    except (KeyError, TypeError, ValueError, UsageError) as exc:
        raise InputError(f"incomplete calibration file ({exc})", path=path) from None
    if not (math.isfinite(mu) and mu > 0):
        raise InputError(f"calibration mu = {mu} is not a positive number", path=path)
    return cal
