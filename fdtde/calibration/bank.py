"""The diagnosis bank's own change threshold from healthy logs, on every core.

The bank scans a long log stretch by stretch (:attr:`~fdtde.diagnosis.settings.DiagnosisSettings.whole_samples`
samples each, each with its own healthy segment at its start); a log's highest held score is the
highest of its stretches', and the threshold is set from the logs' highest
(:func:`fdtde.diagnosis.bank_scan.threshold_from`). The stretches are independent, so
:func:`start_bank` scores them on forked workers (stretch ``k`` of all the logs' stretches, counted in
order, on worker ``k mod W``) while the calibration goes on; :func:`calibrate_bank` is the same in this
process. Both give the same threshold: the same stretches, each scored the same way, and a maximum
does not depend on the order it is taken in.
"""

from __future__ import annotations

from typing import TYPE_CHECKING
from collections.abc import Callable, Sequence

from fdtde._util.forked import cores, fork_start
from fdtde.diagnosis.bank_healthy import bank_healthy_max
from fdtde.diagnosis.bank_scan import BankThreshold, threshold_from
from fdtde.diagnosis.settings import DiagnosisSettings
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.model.params import EhaParams


def _stretch_maxima(
    runs: Sequence[Run | LogChunks],
    plant: "EhaParams",
    settle_s: float,
    command_delay: int,
    s: DiagnosisSettings,
    share: int,
    workers: int,
) -> list[tuple[int, int, float | None]]:
    """``(stretch, log, highest held score)`` of the stretches ``share``, ``share + workers``, … of all the logs
    (stretches counted in order over the logs)."""
    out = []
    k = 0
    for j, r in enumerate(runs):
        for part in [r] if isinstance(r, Run) else r.stretches(s.whole_samples):
            if k % workers == share:
                v = bank_healthy_max(part, plant, settle_s=settle_s, command_delay=command_delay, settings=s)
                out.append((k, j, v))
            k += 1
    return out


def _threshold(n: int, maxima: list[list[tuple[int, int, float | None]]], s: DiagnosisSettings) -> BankThreshold | None:
    # each log's stretches in their order, whatever the worker (Python's max of values with a NaN depends on it)
    per_log: list[list[float]] = [[] for _ in range(n)]
    for _, j, v in sorted(x for share in maxima for x in share):
        if v is not None:
            per_log[j].append(v)
    return threshold_from([max(v) if v else None for v in per_log], margin=s.bank_margin, floor=s.bank_floor)


def start_bank(
    runs: Sequence[Run | LogChunks],
    plant: "EhaParams",
    *,
    settle_s: float,
    command_delay: int = 0,
    settings: DiagnosisSettings | None = None,
    fork: bool = True,
) -> Callable[[], BankThreshold | None]:
    """Start :func:`calibrate_bank` on forked workers (one per core) and return at once.

    Parameters
    ----------
    runs, plant, settle_s, command_delay, settings
        As :func:`calibrate_bank`; the logs must be readable by several processes at once.
    fork : bool
        False: nothing forks, the threshold is computed when it is asked for.

    Returns
    -------
    callable
        Waits for the workers and returns :func:`calibrate_bank`'s threshold (an exception a worker
        raised is raised there).
    """
    s = settings or DiagnosisSettings()
    workers = cores() if fork else 1
    job = fork_start(
        lambda share: _stretch_maxima(runs, plant, settle_s, command_delay, s, share, workers),
        range(workers),
        workers=workers,
    )
    if not job.forked:  # nothing forked (one core, a platform that does not fork, a forked worker's own task)
        return lambda: calibrate_bank(runs, plant, settle_s=settle_s, command_delay=command_delay, settings=s)
    return lambda: _threshold(len(runs), job.result(), s)


def calibrate_bank(
    runs: Sequence[Run | LogChunks],
    plant: "EhaParams",
    *,
    settle_s: float,
    command_delay: int = 0,
    settings: DiagnosisSettings | None = None,
) -> BankThreshold | None:
    """The diagnosis bank's own change threshold from healthy logs (:mod:`fdtde.diagnosis.bank_scan`).

    A log longer than ``settings.whole_samples`` is scanned in consecutive
    stretches of that many samples, each with its own healthy segment at its start: what
    :func:`fdtde.diagnosis.bank.diagnose` scans of a long log is a window no longer than one.

    Parameters
    ----------
    runs : sequence of Run or LogChunks
        Healthy logs (with both chamber pressures).
    plant : EhaParams
        The model.
    settle_s : float
        Settling time [s].
    command_delay : int
        Periods between the logged command and the valve.
    settings : DiagnosisSettings, optional
        The bank's settings (default the defaults).

    Returns
    -------
    BankThreshold or None
        :func:`fdtde.diagnosis.bank_scan.threshold_from`'s; None when no log is long enough.
    """
    s = settings or DiagnosisSettings()
    return _threshold(len(runs), [_stretch_maxima(runs, plant, settle_s, command_delay, s, 0, 1)], s)


__all__ = ["calibrate_bank", "start_bank"]
