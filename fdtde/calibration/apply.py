"""A calibration applied to a log, by file or in memory: :func:`evaluate` (``fdtde detect``) and :func:`diagnose`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdtde.calibration.result import Calibration, load_calibration
from fdtde.detect.detection import Detection
from fdtde.diagnosis.result import Diagnosis
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.io.source import ReadOptions, source_path
from fdtde.model.params import Preset


def _calibration(calibration: Calibration | str | Path) -> Calibration:
    return calibration if isinstance(calibration, Calibration) else load_calibration(calibration)


def evaluate(
    run: Run | LogChunks | str | Path,
    calibration: Calibration | str | Path,
    *,
    read: ReadOptions | dict[str, Any] | None = None,
    keep_series: bool = True,
) -> Detection:
    """Alarms of a log against a calibration (``fdtde detect``; the same as ``calibration.evaluate(run)``).

    A path is read chunk by chunk: with ``keep_series=False`` a log of any length is processed in
    bounded memory.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    calibration : Calibration, str or Path
        A calibration or its file.
    read : ReadOptions or dict, optional
        How a path is read (``map`` for a log of another tool, ``preset`` — default the
        calibration's —, ``repair``, ``salvage``; :class:`~fdtde.io.source.ReadOptions`).
    keep_series : bool
        Keep the per-sample statistic, alarm signal and Ĉ_t (``to_dataframe()``, figures).

    Returns
    -------
    Detection
        ``alarm``, ``first_alarm_s``, ``detection_delay_s`` (simulated logs), ``to_dict()``.
    """
    return _calibration(calibration).evaluate(run, path=source_path(run), keep_series=keep_series, read=read)


def diagnose(
    run: Run | LogChunks | str | Path,
    calibration: Calibration | str | Path,
    *,
    window_s: float | None = None,
    read: ReadOptions | dict[str, Any] | None = None,
    separation: Run | str | Path | None = None,
) -> Diagnosis:
    """Which fault a log's alarm is, and how big (``fdtde diagnose``; ``calibration.diagnose(run)``).

    A path is opened and detected chunk by chunk; a log of over
    ``calibration.diagnosis.whole_samples`` samples is diagnosed on the window before its first alarm.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    calibration : Calibration, str or Path
        A calibration or its file.
    window_s : float, optional
        Seconds after the first alarm that are fitted; default the calibration's
        (``calibration.diagnosis.window_s``, 3 s unless the calibration says otherwise).
    read : ReadOptions or dict, optional
        How a path (and ``separation``) is read, as :func:`evaluate`.
    separation : Run, str or Path, optional
        A separation experiment's log of the same bench (``fdtde diagnose --separation``; designed by
        :func:`fdtde.experiments.separation.design_separation`), used when the log alone leaves two
        faults indistinguishable.

    Returns
    -------
    Diagnosis
        ``diagnosis``, ``candidates`` (size, 95 % interval, score), ``separation``, ``to_dict()``.
    """
    return _calibration(calibration).diagnose(
        run, window_s=window_s, path=source_path(run), separation=separation, read=read
    )


@dataclass(frozen=True)
class Isolability:
    """What :func:`isolability` found (``to_dict()``) and how its log was read (``report``)."""

    doc: dict[str, Any]
    report: Any = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the matrix, the pairs and, with a log, ``on_log``."""
        return self.doc


def isolability(
    preset: str | Preset = "bench",
    *,
    log: Run | LogChunks | str | Path | None = None,
    calibration: Calibration | str | Path | None = None,
    read: ReadOptions | dict[str, Any] | None = None,
) -> "Isolability":
    """Which faults the logged sensors (y, P1, P2, u) can tell apart (``fdtde isolability``).

    The fault signature matrix of ``preset`` (which of the mechanics, hydraulics and chamber-sum
    residuals each fault enters) and, for every pair of faults, whether they are structurally
    isolable or only by the shape of their signatures (:func:`fdtde.diagnosis.isolability.structural`).
    With ``log``, also how alike each pair looks on it: the cosine of their whitened signatures
    after its first alarm (if that leaves 3 s before it), else over the second half of the log
    (:func:`fdtde.diagnosis.isolability.on_log`).

    Parameters
    ----------
    preset : str or Preset
        ``bench`` (chamber pressures are states) or ``paper`` (eq. 6, P1 + P2 = P_s), or any preset.
    log : Run, LogChunks, str or Path, optional
        A log to judge the signatures' shapes on.
    calibration : Calibration, str or Path, optional
        Its model and detector (needed with ``log``).
    read : ReadOptions or dict, optional
        How ``log`` is read.

    Returns
    -------
    Isolability
        ``to_dict()``: ``preset``, ``two_chambers``, ``matrix`` (fault → residuals), ``pairs``
        (``[a, b, verdict]``) and, with a log, ``on_log`` (``log``, ``from_s``, ``pairs``:
        ``[a, b, |cos|, verdict]``).

    Raises
    ------
    UsageError
        ``log`` without ``calibration``.
    """
    import numpy as np

    from fdtde._util.errors import UsageError
    from fdtde.diagnosis.equations import equation_residuals
    from fdtde.diagnosis.isolability import on_log, structural
    from fdtde.model.presets import load_preset

    p = preset if isinstance(preset, Preset) else load_preset(preset)
    two = p.bench is not None
    doc: dict[str, Any] = {"preset": p.name, "two_chambers": two, **structural(two_chambers=two)}
    if log is None:
        return Isolability(doc)
    if calibration is None:
        raise UsageError("a log (--log) needs a calibration (--calibration): the model to compute the residuals with")
    cal = _calibration(calibration)
    run = ReadOptions.of(read).run(log)
    res = equation_residuals(run, cal.preset.plant, command_delay=cal.estimator.command_delay)
    t = res.time
    first = cal.evaluate(run).first_alarm_s
    split = first if first is not None and first > t[0] + 3.0 else t[0] + 0.5 * (t[-1] - t[0])
    base = slice(int(np.searchsorted(t, t[0] + 1.0)), int(np.searchsorted(t, split - 0.5)))
    win = slice(int(np.searchsorted(t, split)), t.size)
    doc["on_log"] = {"log": source_path(log), "from_s": float(split), "pairs": on_log(res, cal.preset.plant, base, win)}
    return Isolability(doc, report=run.report)
