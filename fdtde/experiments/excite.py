"""An identification experiment to run on the bench: a reference that excites the actuator within limits.

The paper's sine accelerates the rod at about 1/200 of what ``g_a·P_L`` can give, so a fit of
eq. (6) on it is swamped by small unmodelled terms (docs/bench-logs.md, identification). An
excitation for identification moves over a band of frequencies, up to speeds and accelerations
where the pressure terms dominate, while staying inside the stroke, speed and load-pressure
limits the bench can take:

``multisine``
    Sines at log-spaced frequencies between ``f_min`` and ``f_max`` with Schroeder phases (a low
    crest factor), faded in from rest over 2 s, scaled to the smallest of the travel, speed and
    acceleration limits.
``chirp``
    A logarithmic sweep from ``f_min`` to ``f_max`` whose amplitude falls with frequency so that
    the speed and acceleration limits hold all the way (a faded-in start, a faded-out end).

The acceleration limit is derived from the load-pressure limit the user gives, through the
preset's ``g_a`` and ``g_b``: ``|ÿ| ≤ g_a·P_L,max − g_b·v_max`` (what is left of the pressure
once the damping at full speed is paid). The reference is written as CSV (``t, y_d``, SI; run it
with ``fdtde simulate --profile csv:FILE`` or on the bench) and as an MCAP log with one JSON
message a sample on ``/fdtde/reference`` (Foxglove and PlotJuggler plot it).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.atomic import atomic_output
from fdtde._util.errors import UsageError
from fdtde.model.params import Preset
from fdtde.sim.references import MultisineReference, septic_blend

KINDS = ("multisine", "chirp")


@dataclass(frozen=True)
class Excitation:
    """An identification reference and the limits it was made for.

    Attributes
    ----------
    time : ndarray, shape (T,)
        Sample times [s].
    derivatives : ndarray, shape (T, 4)
        ``[y_d, ẏ_d, ÿ_d, ⃛y_d]``.
    limits : dict
        Travel [m], speed [m/s], acceleration [m/s²] the reference respects.
    settings : dict
        Kind, band, duration, sample period.
    """

    time: np.ndarray
    derivatives: np.ndarray
    limits: dict[str, float]
    settings: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: settings, limits and the peaks reached."""
        d = self.derivatives
        return {
            "settings": self.settings,
            "limits": self.limits,
            "peaks": {
                "travel_m": float(np.max(np.abs(d[:, 0]))),
                "speed_m_s": float(np.max(np.abs(d[:, 1]))),
                "acceleration_m_s2": float(np.max(np.abs(d[:, 2]))),
            },
        }


def excitation(
    preset: str | Preset,
    *,
    kind: str = "multisine",
    duration_s: float = 60.0,
    travel: float = 0.015,
    speed: float = 0.010,
    pressure: float | None = None,
    f_min: float = 0.05,
    f_max: float = 2.0,
    components: int = 8,
) -> Excitation:
    """An identification reference within travel, speed and load-pressure limits.

    Parameters
    ----------
    preset : str or Preset
        The bench's preset or its name (``g_a``, ``g_b`` turn the pressure limit into an acceleration limit).
    kind : {"multisine", "chirp"}
        The signal.
    duration_s : float
        Length [s].
    travel : float
        Largest ``|y_d|`` [m].
    speed : float
        Largest ``|ẏ_d|`` [m/s].
    pressure : float, optional
        Largest load pressure the motion may need [Pa]; default 60 % of the supply.
    f_min, f_max : float
        Frequency band [Hz].
    components : int
        Sines of a multisine.

    Returns
    -------
    Excitation

    Raises
    ------
    UsageError
        Limits that leave no room (the damping at full speed alone needs more than the pressure
        limit), a band or duration that cannot hold the signal.
    """
    if kind not in KINDS:
        raise UsageError(f"unknown excitation {kind!r} (known: {', '.join(KINDS)})")
    if not isinstance(preset, Preset):
        from fdtde.model.presets import load_preset

        preset = load_preset(preset)
    p = preset.plant
    pressure = 0.6 * p.P_s if pressure is None else float(pressure)
    if not (0 < f_min < f_max and duration_s > 10.0 and travel > 0 and speed > 0 and pressure > 0):
        raise UsageError(
            "excitation needs 0 < f_min < f_max, a duration over 10 s and positive travel, speed, pressure"
        )
    acc = p.g_a * pressure - (p.g_b + p.k_f) * speed
    if acc <= 0:
        raise UsageError(
            f"the damping at {speed * 1e3:g} mm/s alone needs {(p.g_b + p.k_f) * speed / p.g_a / 1e6:.3g} "
            f"MPa, more than the {pressure / 1e6:.3g} MPa allowed: lower the speed"
        )
    tau = preset.sensors.sample_period
    t = np.arange(int(round(duration_s / tau)) + 1) * tau
    if kind == "multisine":
        freqs = tuple(float(f) for f in np.geomspace(f_min, f_max, components).round(4))
        d = MultisineReference(amplitude=travel, frequencies=freqs, v_max=speed, fade_s=2.0).derivatives(t)
    else:
        d = _chirp(t, f_min, f_max, travel, speed, acc)
    peaks = np.max(np.abs(d[:, :3]), axis=0)
    d = d * min(1.0, *(lim / pk for lim, pk in zip((travel, speed, acc), peaks) if pk > 0))  # every limit holds
    return Excitation(
        time=t,
        derivatives=np.ascontiguousarray(d),
        limits={"travel_m": travel, "speed_m_s": speed, "acceleration_m_s2": acc, "load_pressure_pa": pressure},
        settings={
            "kind": kind,
            "f_min_hz": f_min,
            "f_max_hz": f_max,
            "duration_s": duration_s,
            "sample_period_s": tau,
            "preset": preset.name,
        },
    )


def _chirp(t: np.ndarray, f0: float, f1: float, travel: float, speed: float, acc: float) -> np.ndarray:
    """A log chirp with amplitude ``min(travel, speed/ω, acc/ω²)``, faded in and out over 2 s."""
    T = float(t[-1])
    k = math.log(f1 / f0) / T
    phase = 2 * math.pi * f0 * (np.exp(k * t) - 1) / k
    w = 2 * math.pi * f0 * np.exp(k * t)
    amp = np.minimum(travel, np.minimum(speed / w, acc / w**2)) * 0.95
    y = amp * np.sin(phase)
    fade = np.minimum(septic_blend(t / 2.0)[:, 0], septic_blend((T - t) / 2.0)[:, 0])
    y = y * fade
    out = np.empty((t.size, 4))
    out[:, 0] = y
    dt = float(t[1] - t[0])
    for j in (1, 2, 3):  # smooth signal, fine sampling: central differences suffice
        out[:, j] = np.gradient(out[:, j - 1], dt)
    return out


def write_excitation(exc: Excitation, csv_path: str | Path, mcap_path: str | Path | None = None) -> list[str]:
    """Write the reference as CSV (``t, y_d`` in SI) and, optionally, as an MCAP log.

    Parameters
    ----------
    exc : Excitation
        The reference.
    csv_path : str or Path
        The CSV file (``fdtde simulate --profile csv:FILE`` reads it).
    mcap_path : str or Path, optional
        An MCAP file with one JSON message a sample on ``/fdtde/reference``.

    Returns
    -------
    list of str
        Files written.
    """
    from fdtde.io.series import write_series

    write_series(csv_path, {"t": exc.time, "y_d": exc.derivatives[:, 0]}, allowed=(".csv",))
    written = [str(csv_path)]
    if mcap_path is not None:
        from mcap.writer import CompressionType, Writer

        schema = {
            "type": "object",
            "properties": {
                "y_d": {"type": "number", "description": "reference [m]"},
                "v_d": {"type": "number"},
                "a_d": {"type": "number"},
            },
        }
        with atomic_output(mcap_path, "wb") as fh:
            w = Writer(fh, compression=CompressionType.ZSTD)
            w.start(profile="", library="fdtde excite")
            sid = w.register_schema("fdtde.Reference", "jsonschema", json.dumps(schema).encode())
            cid = w.register_channel("/fdtde/reference", "json", sid)
            w.add_metadata("fdtde-excitation", {"json": json.dumps(exc.to_dict())})
            for k, t in enumerate(exc.time):
                ns = int(round(t * 1e9))
                d = exc.derivatives[k]
                w.add_message(
                    cid,
                    log_time=ns,
                    publish_time=ns,
                    sequence=k,
                    data=json.dumps({"y_d": d[0], "v_d": d[1], "a_d": d[2]}).encode(),
                )
            w.finish()
        written.append(str(mcap_path))
    return written
