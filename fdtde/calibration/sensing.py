"""The signal checks of a calibration: fitted on its healthy logs, their coverage measured on held-out ones.

``calibrate`` reads each healthy log once more for its window features (:mod:`fdtde.sensors`),
fits the checks on all of them, and, with two groups or more, fits them again leaving each group
out to count their false alarms on it and to add sensor faults to it
(:func:`fdtde.sensors.coverage.measure_coverage`): the coverage table that ``detect`` and
``diagnose`` print beside every HEALTHY.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.sensors.coverage import MAX_CASE_S, measure_coverage
from fdtde.sensors.features import WindowStream, Windows, window_samples
from fdtde.sensors.model import SensorModel, fit_sensor_model

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Iterable

    from fdtde.io.run import Run
    from fdtde.model.params import Preset


def _read(chunks: "Iterable[Run]", samples: int | None) -> tuple[Windows, "Run | None", int]:
    """One pass over a log: its window features and its first :data:`MAX_CASE_S` of samples."""
    stream: WindowStream | None = None
    parts: list[Windows] = []
    kept: list["Run"] = []
    t_first: float | None = None
    for chunk in chunks:
        if not len(chunk):
            continue
        if stream is None:
            samples = samples or window_samples(chunk.sample_period)
            stream = WindowStream(samples)
            t_first = float(chunk.time[0])
        parts.append(stream.push(chunk))
        if t_first is not None and float(chunk.time[0]) - t_first < MAX_CASE_S:
            kept.append(chunk)
    if stream is not None:
        parts.append(stream.flush())
    run = None
    if kept:
        names = [k for k in kept[0].signals if all(k in c.signals for c in kept)]
        run = replace(
            kept[0],
            time=np.concatenate([c.time for c in kept]),
            signals={k: np.concatenate([np.asarray(c.signals[k], float) for c in kept]) for k in names},
        )
    return Windows.concat(parts, consume=True), run, int(samples or 0)


def learn_sensors(
    logs: "list[Iterable[Run]]",
    preset: "Preset",
    *,
    settle_s: float,
    labels: list[str] | None = None,
) -> tuple[SensorModel | None, dict[str, Any]]:
    """The signal checks of healthy logs, and their coverage on held-out groups.

    Parameters
    ----------
    logs : list of iterable of Run
        The healthy logs, chunk by chunk (each is read once).
    preset : Preset
        Their model (its plant kind, ``u_max`` and ``controller_reads``).
    settle_s : float
        No finding before this time [s].
    labels : list of str, optional
        Each log's group; with two groups or more the coverage is measured.

    Returns
    -------
    SensorModel or None
        None when no log had enough samples.
    dict
        The coverage (:func:`~fdtde.sensors.coverage.measure_coverage`; empty without groups).
    """
    windows, runs = [], []
    samples: int | None = None
    for log in logs:
        w, run, samples = _read(log, samples)
        windows.append(w)
        runs.append(run)
    if not any(len(w) for w in windows) or not samples:
        return None, {}
    fit: dict[str, Any] = {
        "window_samples": samples,
        "settle_s": settle_s,
        "kind": preset.plant.kind,
        "full_speed": float(preset.plant.u_max),
        "controller_reads": tuple(preset.sensors.controller_reads),
        "supply_pa": float(preset.plant.P_s),
    }
    model = fit_sensor_model(windows, **fit)
    coverage = measure_coverage(windows, runs, labels, fit=fit) if labels is not None else {}
    return model, coverage
