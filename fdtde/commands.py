"""What each ``fdtde`` subcommand does, as functions returning JSON-ready results.

:mod:`fdtde.cli` parses arguments and prints; everything here can be called from
Python too.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fdtde.control import load_gains, make_controller
from fdtde.detect import make_detector
from fdtde.detect.base import threshold_alarms
from fdtde.detect.leakage import LeakageDetector
from fdtde.detect.calibration import Calibration, CalibrationSettings, calibrate, load_calibration
from fdtde.errors import CalibrationError, InputError
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.io.atomic import atomic_output
from fdtde.io.load import LoadReport, load_log
from fdtde.io.mcap_writer import write_run
from fdtde.model.params import load_preset, preset_from_dict
from fdtde.residual import Residual, compute_residual, estimator_from_dict
from fdtde.run import Run
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


def sha256_of(path: str | Path) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def simulate_to_file(*, preset: str, scenario: str, out: str, controller: str = "ftc",
                     duration: float | None = None, seed: int = 0, ct0: float | None = None,
                     alpha: float | None = None, fault_time: float | None = None,
                     estimator: ResidualEstimator | None = None,
                     pressure_noise: float | None = None,
                     position_quantum: float | None = None,
                     gains: str | None = None) -> dict[str, Any]:
    """Simulate one run and write it as an MCAP log; returns a summary."""
    p = load_preset(preset)
    changes = {k: v for k, v in (("pressure_noise_std", pressure_noise),
                                 ("position_quantum", position_quantum)) if v is not None}
    if changes:
        p = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, **changes))
    scen = make_scenario(scenario, duration=duration, ct0=ct0, alpha=alpha, fault_time=fault_time)
    config = load_gains(gains) if gains else None
    batch = simulate(p, scen, seeds=[seed], controller=make_controller(controller, config, gains or "defaults"),
                     estimator=estimator)
    run = batch.run(0)
    write_run(run, out)
    err = run["x1"] - run["y_d"]
    return {"output": str(out), "samples": len(run), "preset": p.name, "scenario": scen.name,
            "seed": seed, "fault": scen.fault.to_dict(), "controller": controller,
            "rms_error_mm": float(np.sqrt(np.mean(err ** 2)) * 1e3),
            "rms_effort_v": float(np.sqrt(np.mean(run["u"] ** 2)))}


#: keyword arguments of :func:`fdtde.io.load.load_log` (map_file, repair, salvage)
LoadOptions = dict


def _load(path: str, load: LoadOptions | None, preset: str | None,
          reports: list[LoadReport] | None) -> Run:
    run, report = load_log(path, preset=preset, **(load or {}))
    if reports is not None:
        reports.append(report)
    return run


def _model_preset(run: Run, preset: str | None) -> str | None:
    # a log read through a map carries the preset it was read with
    return preset if preset is not None or "map" not in run.metadata else None


def residual_to_csv(path: str, out: str, *, preset: str | None = None,
                    estimator: ResidualEstimator | None = None, load: LoadOptions | None = None,
                    reports: list[LoadReport] | None = None) -> dict[str, Any]:
    """Write ``t, psi1, psi2, psi3, delta_hat`` of a log to CSV (atomically)."""
    run = _load(path, load, preset, reports)
    res = compute_residual(run, preset=_model_preset(run, preset), estimator=estimator, path=path)
    with atomic_output(out, "w") as fh:
        res.to_dataframe().to_csv(fh, index=False, float_format="%.17g")
    return {"input": str(path), "output": str(out), "samples": len(run),
            "max_abs_delta_hat": float(np.max(np.abs(res.delta_hat)))}


def _describe_fault(run: Run) -> str:
    f = run.fault or {}
    return f"scenario {run.metadata.get('scenario', '?')}, C_t0 = {f.get('ct0', '?')}"


def calibrate_files(paths: Sequence[str], out: str, *, settings: CalibrationSettings,
                    preset: str | None = None, estimator: ResidualEstimator | None = None,
                    detector: str = "threshold", load: LoadOptions | None = None,
                    reports: list[LoadReport] | None = None) -> Calibration:
    """Calibrate μ on healthy logs and write the calibration file."""
    residuals: list[Residual] = []
    inputs = []
    for path in paths:
        run = _load(path, load, preset, reports)
        if run.healthy is False:
            raise CalibrationError(f"{path}: its metadata says the run is faulty ({_describe_fault(run)}); "
                                   "calibrate on healthy runs only")
        res = compute_residual(run, preset=_model_preset(run, preset), estimator=estimator, path=path)
        if residuals and res.model.plant != residuals[0].model.plant:
            raise CalibrationError(f"{path}: recorded with other model parameters than "
                                   f"{paths[0]}; pass --preset to use one model for all")
        residuals.append(res)
        inputs.append({"path": str(path), "sha256": sha256_of(path), "samples": len(run),
                       "duration_s": float(run.time[-1] - run.time[0]),
                       "scenario": run.metadata.get("scenario"), "seed": run.metadata.get("seed"),
                       "healthy_in_metadata": run.healthy})
    cal = calibrate(residuals, inputs, settings, make_detector(detector))
    cal.save(out)
    return cal


def detect_file(path: str, calibration: str | Calibration, *, load: LoadOptions | None = None,
                reports: list[LoadReport] | None = None) -> dict[str, Any]:
    """Alarms of a log against a calibration; detection delay when the log has ground truth."""
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    run = _load(path, load, None, reports)
    model = preset_from_dict(cal.model, source="calibration")
    res = compute_residual(run, preset=model, estimator=estimator_from_dict(cal.estimator), path=path)
    det = cal.detector()
    extra: dict[str, Any] = {}
    if isinstance(det, LeakageDetector):          # one filter run gives the statistic and Ĉ_t ± σ
        z, sd = det.statistic_and_std(res)
        extra = {"ct_hat": float(z[-1]), "ct_hat_std": float(sd[-1])}
    else:
        z = det.statistic(res)
    al = threshold_alarms(res.time, z, cal.mu, settle_s=cal.settle_s)
    fault = run.fault if run.healthy is False else None
    onset = fault["onset_s"] if fault else None
    after = res.time >= (onset if onset is not None else cal.settle_s)
    peak = float(np.max(z[after])) if after.any() else 0.0
    return {"input": str(path), "detector": det.name, "alarm": bool(al.times.size),
            "first_alarm_s": al.first, **extra,
            "detection_delay_s": al.delay(onset) if onset is not None else None,
            "alarm_times_s": [float(t) for t in al.times], "alarms": int(al.times.size),
            "alarms_before_onset": al.before(onset) if onset is not None else None,
            "mu": cal.mu, "peak_statistic": peak, "peak_over_mu": peak / cal.mu,
            "fault": fault, "healthy_in_metadata": run.healthy, "samples": len(run)}


def check_inputs_exist(paths: Sequence[str]) -> None:
    """Refuse missing inputs before any work (one message per first missing file)."""
    for p in paths:
        if not Path(p).is_file():
            raise InputError("no such file", path=p)
