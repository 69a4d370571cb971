"""Which identification a plant gets: the valve's from one log, the pump circuit's from several (``fdtde identify``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

from fdtde._util.errors import UsageError
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run
from fdtde.io.source import ReadOptions, source_path
from fdtde.model.params import Preset
from fdtde.model.presets import load_preset

if TYPE_CHECKING:
    from fdtde.identification.identify import Identification
    from fdtde.identification.pump import PumpIdentification


def base_preset(preset: str | Preset | None, map: Any) -> Preset | None:
    """The base preset an identification starts from: the one given, else the map's, else none (the log's).

    Parameters
    ----------
    preset : str, Preset or None
        The caller's.
    map : str, Path, SignalMap or None
        The signal map the logs are read through.

    Returns
    -------
    Preset or None
    """
    if isinstance(preset, Preset):
        return preset
    if preset is not None:
        return load_preset(preset)
    if map is not None:
        from fdtde.io.foreign.signalmap import SignalMap, load_map

        named = (map if isinstance(map, SignalMap) else load_map(map)).default_preset()
        return load_preset(named) if named else None
    return None


def identify(
    run: "Run | LogChunks | str | Path | Sequence[Run | LogChunks | str | Path]",
    *,
    preset: str | Preset | None = None,
    window_s: float = 0.5,
    pressure_lag_s: float | None = None,
    groups: Sequence[str] | None = None,
    read: ReadOptions | dict[str, Any] | None = None,
) -> "Identification | PumpIdentification":
    """Identify a plant's parameters from healthy logs (``fdtde identify``), for either kind of EHA.

    A valve-controlled base preset: g_a, g_b, h_a, h_b (h_c held) from one log by integral-form
    least squares (:func:`identify_valve`; a long log on its most exciting stretch). A
    pump-controlled one (``[plant] kind = "pump"``, e.g. ``real-eha``): from several logs, every
    choice made on held-out runs (:func:`fdtde.identification.pump.identify_pump`; write its
    preset with :func:`fdtde.identification.output.pump_preset` and ``preset_toml``).

    Parameters
    ----------
    run : Run, LogChunks, str or Path, or a sequence of them
        Healthy logs; one for a valve plant.
    preset : str or Preset, optional
        Base preset (friction, supply, sensors); default the map's ``preset``, else the log's own,
        else ``paper``. Its plant kind decides which identification runs; it reads the logs.
    window_s : float
        Integration window [s].
    pressure_lag_s : float, optional
        The pressure sensors' time constant [s] (their datasheet's); default the base preset's
        ``[bench] p_lag_s``, else 0. Held, never fitted.
    groups : sequence of str, optional
        A pump's runs' load levels (runs of a level share their load terms); default one level.
    read : ReadOptions or dict, optional
        How a path is read (``map`` for a log of another tool, ``repair``, ``salvage``).

    Returns
    -------
    Identification or PumpIdentification
        ``estimates``, ``ci95``, ``refused`` (empty when it can be trusted), ``to_dict()``.

    Raises
    ------
    UsageError
        Several logs for a valve plant, or a number of groups other than of logs.
    """
    runs: list[Any] = list(run) if isinstance(run, (list, tuple)) else [run]
    read = ReadOptions.of(read)
    base = base_preset(preset, read.map)
    if base is not None and base.plant.pump:
        from fdtde.identification.pump import identify_pump

        levels = [str(g) for g in groups] if groups is not None else ["1"] * len(runs)
        if len(levels) != len(runs):
            raise UsageError(f"groups= names {len(levels)} load level(s) for {len(runs)} log(s)")
        opts = dataclasses.replace(read, preset=base)
        logs = [opts.run(r) for r in runs]
        names = [Path(p).name if (p := source_path(r)) else f"run {i + 1}" for i, r in enumerate(runs)]
        return identify_pump(logs, groups=levels, names=names, window_s=window_s)
    if len(runs) != 1:
        raise UsageError(
            "a valve-controlled preset is identified from one log; several logs go with a pump-controlled "
            "base preset (preset='real-eha', or one with [plant] kind = \"pump\")"
        )
    chosen = base if base is not None else preset
    return identify_valve(
        runs[0],
        preset=chosen,
        window_s=window_s,
        pressure_lag_s=pressure_lag_s,
        read=dataclasses.replace(read, preset=chosen),
    )


def identify_valve(
    run: Run | LogChunks | str | Path,
    *,
    preset: str | Preset | None,
    window_s: float,
    pressure_lag_s: float | None,
    read: ReadOptions,
) -> "Identification":
    """A valve-controlled plant's identification from one log, on its most exciting stretch when long.

    A log of more than :data:`fdtde.identification.stretch.MAX_SAMPLES` samples is identified on its
    stretch of that many samples whose command varies most, read in one pass in bounded memory
    (``result.settings["stretch"]`` says which). A log whose metadata says it is faulty is refused
    before it is read.

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    preset : str, Preset or None
        The base preset (default the log's own, else ``paper``).
    window_s, pressure_lag_s
        As :func:`identify`.
    read : ReadOptions
        How a path is read.

    Returns
    -------
    Identification
    """
    from fdtde.estimation.residual import SETTLE_S, model_of
    from fdtde.identification.identify import identify as identify_log
    from fdtde.identification.stretch import MAX_SAMPLES, identification_stretch

    if isinstance(run, Run):
        log = None if len(run) <= MAX_SAMPLES else LogChunks.of_run(run)
    else:
        log = read.chunks(run, extra=False)  # identification reads the core signals only
    meta = log.metadata if log is not None else run.metadata  # type: ignore[union-attr]
    if meta.get("healthy") is not None and not meta["healthy"]:
        raise UsageError(f"{source_path(run) or 'run'}: its metadata says the run is faulty; identify on a healthy log")
    stretch: dict[str, Any] | None = None
    if log is None:
        assert isinstance(run, Run)
        r = run
    else:
        r, stretch = identification_stretch(log)
    settle = SETTLE_S if stretch is None else stretch["t0_s"] + SETTLE_S  # the estimator starts afresh there
    result = identify_log(r, model_of(r, preset), window_s=window_s, pressure_lag_s=pressure_lag_s, settle_s=settle)
    if stretch is not None:
        result.settings["stretch"] = stretch
    return result
