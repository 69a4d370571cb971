"""One log's work in the nightly, wherever it runs (here or on a Dask worker): its history row and figure."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.errors import FdtdeError
from fdtde._util.location import Remote, as_path
from fdtde.calibration.result import Calibration, load_calibration
from fdtde.detect.detection import Detection
from fdtde.detect.stream import SeriesPreview
from fdtde.io.source import ReadOptions
from fdtde.ops.config import NightlyConfig


def process_log(
    path: Path | Remote, cfg: NightlyConfig, cal: Calibration, night: str
) -> tuple[dict[str, Any], Detection, SeriesPreview]:
    """Numbers of one log for the history, its detection and a preview of its series (raises FdtdeError for a bad log).

    The log is read and detected chunk by chunk (:func:`fdtde.io.reader.open_log`), keeping
    summaries and a figure's worth of the series, so a day-long log fits in memory; one with an
    alarm is diagnosed whole up to the calibration's ``diagnosis.whole_samples``, else on the
    window before its first alarm (:func:`fdtde.diagnosis.bank.diagnose`).

    Parameters
    ----------
    path : Path or Remote
        The log (a local file or an object in a store).
    cfg : NightlyConfig
        The pipeline's configuration (map and preset of the bench's logs).
    cal : Calibration
        The calibration the log is evaluated against.
    night : str
        The night the log is filed under (``YYYY-MM-DD``).

    Returns
    -------
    row : dict
        The history row.
    detection : Detection
        The detection, with Ĉ_t ± σ (summaries).
    preview : SeriesPreview
        Its statistic and Ĉ_t ± σ in a few thousand points, for the night report's figure.
    """
    log = ReadOptions(map=cfg.map, preset=cfg.preset).chunks(path)
    preview = SeriesPreview()
    acc = {"e2": 0.0, "u2": 0.0, "n": 0, "t_end": 0.0}

    def on_chunk(chunk, cols) -> None:
        preview.add(cols)
        e, u = chunk["y"] - chunk["y_d"], np.asarray(chunk["u"], float)
        acc["e2"] += float(e @ e)
        acc["u2"] += float(u @ u)
        acc["n"] += len(chunk)
        if len(chunk):
            acc["t_end"] = float(chunk.time[-1])

    det = cal.evaluate(log, size=True, path=str(path), keep_series=False, on_chunk=on_chunk)
    summary = det.size_summary()
    assert summary is not None  # evaluated with size=True: the leak size is estimated
    ct, ct_sd = summary
    n = max(acc["n"], 1)
    row = {
        "path": str(path),
        "night": night,
        "status": "ok",
        "t_start_s": float(log.start_ns) / 1e9,
        "t_end_s": float(log.start_ns) / 1e9 + acc["t_end"],
        "detector": det.detector,
        "mu": cal.mu,
        "alarms": det.alarms,
        "first_alarm_s": det.first_alarm_s,
        "ct_hat": ct,
        "ct_hat_std": ct_sd,
        "rms_error_mm": math.sqrt(acc["e2"] / n) * 1e3,
        "rms_effort_v": math.sqrt(acc["u2"] / n),
        # drift indicator: the detector statistic's level, in units of mu (as the calibration's)
        "healthy_level": det.level(0.95),
        # alarms raised where the log left the calibration's operating envelope: counted apart
        "alarms_outside": (n_outside := int(det.alarm_outside_calibration.sum())),
        "outside_fraction": det.outside_envelope_fraction,
        # how much of this log the calibration's model explains, and whether much worse than calibration's
        "model_fit_r2": (det.model_fit or {}).get("r2"),
        "model_fit_worse": bool(
            (det.model_fit or {}).get("worse_than_calibration") or (det.model_fit or {}).get("calibration_below_floor")
        ),
    }
    if det.sensor_faults:  # a signal check's finding comes before any model: named with its signal
        first = det.sensor_faults[0]
        row["diagnosis"] = f"{first.fault} ({first.signal})"
        if first.size is not None:
            row["diagnosis_size"], row["diagnosis_unit"] = first.size, first.unit
    elif det.alarms > n_outside:  # an alarm inside the envelope: which fault, how big
        diag = cal.diagnose(log, path=str(path), detection=det)
        row["diagnosis"] = diag.diagnosis
        best = diag.best
        if best is not None:
            row["diagnosis_size"], row["diagnosis_unit"] = best.size, best.unit
    return row, det, preview


CALIBRATIONS: dict[tuple[str, str], Calibration] = {}


def work_on_log(path: str, cfg: NightlyConfig, cal_sha: str, night: str) -> dict[str, Any]:
    """One log's work wherever it runs (here or on a Dask worker): its history row and figure.

    Parameters
    ----------
    path : str
        The log (on a file system the worker sees).
    cfg : NightlyConfig
        Its bench's configuration.
    cal_sha : str
        SHA-256 of the calibration file (a worker keeps the calibration it loaded per file and hash).
    night : str
        The night (``YYYY-MM-DD``).

    Returns
    -------
    dict
        ``{"row": ..., "png": bytes | None}``, or ``{"error": one line}`` for a bad log.
    """
    key = (str(cfg.calibration), cal_sha)
    cal = CALIBRATIONS.get(key)
    if cal is None:
        cal = CALIBRATIONS.setdefault(key, load_calibration(cfg.calibration))
    try:
        row, det, preview = process_log(as_path(path), cfg, cal, night)
    except FdtdeError as exc:
        return {"error": str(exc)}
    png = None
    if det.alarm:
        from fdtde.ops.nightly_figures import detection_figure

        with tempfile.TemporaryDirectory() as d:
            f = Path(d) / "alarm.png"
            detection_figure(det, Path(path).name, f, onset_s=det.onset_s, preview=preview)
            png = f.read_bytes()
    return {"row": row, "png": png}
