"""The held-out folds of a calibration: each group of healthy logs left out, the rest calibrated, its alarms counted.

What the folds' counts mean, and how ``auto`` picks from them, is :mod:`fdtde.calibration.validation`;
this module runs them: every detector of one fold in one task (what a fold's records share, such as
their envelope and operating-point model, is learned once), the folds on forked workers that inherit
the records (:mod:`fdtde._util.forked`) when the records may be read by several processes at once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde._util.folds import unseen
from fdtde.calibration.validation import Fold, Validation
from fdtde.detect.records import HealthyRecords

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.calibration.result import Calibration


def _held_out_alarms(cal: "Calibration", record: Any) -> tuple[int, int, float]:
    """Alarms (inside, outside the envelope) and healthy hours of one record under ``cal``."""
    from fdtde.detect.stream import DetectionStream

    stream = DetectionStream(cal.detector.make(), cal.mu, settle_s=cal.settle_s, envelope=cal.envelope,
                             keep_series=False, level=False)  # fmt: skip
    samples, period = 0, 0.0
    for chunk in record:
        stream.push(chunk)
        if chunk.time.size:
            samples += int(np.count_nonzero(chunk.time >= cal.settle_s))
            period = chunk.period
    det = stream.result()
    outside = int(det.alarm_outside_calibration.sum())
    return det.alarms - outside, outside, samples * period / 3600.0  # one product: the same however cut


def shareable(record: Any) -> bool:
    """Whether forked workers may read ``record`` at once: a list of residuals in memory, or a
    :class:`~fdtde.calibration.healthy.HealthyLog` kept or spilled (its ``shareable``)."""
    return bool(getattr(record, "shareable", isinstance(record, (list, tuple))))


def cross_validate(
    records: Sequence[Any],
    labels: Sequence[str],
    fit: Callable[[HealthyRecords, str], "Calibration"],
    detector: str,
    *,
    what: str = "log",
    workers: int | None = None,
) -> Validation:
    """Leave each group out, calibrate ``detector`` on the others, count its alarms on the group.

    Parameters
    ----------
    records : sequence of HealthyLog (or of residual records)
        The healthy records, each iterable (again) as residual chunks.
    labels : sequence of str
        Each record's group.
    fit : callable
        ``fit(records, detector)`` calibrates ``detector`` on some records with the calibration's
        method and settings (:func:`fdtde.calibration.fitting.calibrate_residuals`), for every fold.
    detector : str
        The detector's name.
    what : str
        What a group is, for the report.
    workers : int, optional
        Processes the folds run on (:func:`start_held_out_folds`).

    Returns
    -------
    Validation
        No folds when there is a single group.
    """
    return start_held_out_folds(records, labels, fit, [detector], what=what, workers=workers)()[0]


def start_held_out_folds(
    records: Sequence[Any],
    labels: Sequence[str],
    fit: Callable[[HealthyRecords, str], "Calibration"],
    detectors: Sequence[str],
    *,
    what: str = "log",
    workers: int | None = None,
) -> Callable[[], list[Validation]]:
    """:func:`cross_validate` of several detectors, fold by fold: each left-out group is one task, which
    calibrates every detector on the same records (whatever ``fit`` learns once per set of records, such
    as the envelope, it learns once per fold).

    The folds run on forked workers (:func:`fdtde._util.forked.fork_map`: they inherit the records, and
    only the folds' counts come back) when every record may be read by several at once (:func:`shareable`),
    else here; the counts are those of the folds run one after the other.

    Parameters
    ----------
    records, labels, fit, what
        As :func:`cross_validate`.
    detectors : sequence of str
        The detectors' names.
    workers : int, optional
        Processes (default this process's CPUs; 1: here).

    Returns
    -------
    callable
        Started: called, it waits for the folds and returns one Validation per detector, in
        ``detectors``' order (this process may do other work in between).
    """
    from fdtde._util.errors import CalibrationError
    from fdtde._util.forked import fork_start

    groups = sorted(set(labels))
    if len(groups) < 2:
        return lambda: [Validation(d, what) for d in detectors]

    def fold(g: str) -> list[Fold | None]:
        train = [r for r, lab in zip(records, labels) if unseen(lab, g)]
        test = [r for r, lab in zip(records, labels) if lab == g]
        if not train:
            return [None] * len(detectors)
        out: list[Fold | None] = []
        recs = HealthyRecords(train)
        for d in detectors:
            try:
                cal = fit(recs, d)
            except CalibrationError:  # too little data without this group: the fold says nothing
                out.append(None)
                continue
            inside = outside = 0
            hours = 0.0
            for rec in test:
                a, o, h = _held_out_alarms(cal, rec)
                inside, outside, hours = inside + a, outside + o, hours + h
            out.append(Fold(g, len(test), hours, inside, outside))
        return out

    if not all(shareable(r) for r in records):
        workers = 1
    pending = fork_start(fold, groups, workers=workers)

    def finish() -> list[Validation]:
        per_group = pending.result()
        return [
            Validation(d, what, tuple(f[i] for f in per_group if f[i] is not None)) for i, d in enumerate(detectors)
        ]

    return finish


__all__ = ["cross_validate", "shareable", "start_held_out_folds"]
