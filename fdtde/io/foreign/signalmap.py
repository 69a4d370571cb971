"""Signal maps: where each signal fdtde needs sits in another tool's log, and how to convert it.

A map is a TOML file (examples in ``datasets/maps/``)::

    [time]
    source = "log_time"          # MCAP: "log_time", "publish_time" or a field path ("header.stamp";
                                 # messages without that field use their log_time)
    # CSV, MAT, TDMS: column = "t", scale = 1.0   (seconds = raw * scale + offset)
    period = 0.005               # optional: resample onto this period [s] (default: median spacing of y)

    [signals.y]                  # one table per signal: y, y_d, P1, P2 (or P_L), u, and any aux_NAME
    topic = "/eha/joint_states"  # MCAP topic; CSV, MAT and TDMS use column = "..." (TDMS: "group/channel")
    field = "position[0]"        # path inside the decoded message (MCAP only)
    scale = 1.0                  # SI value = raw * scale + offset
    offset = 0.0

A map may name the preset of the actuator it reads (``preset = "real-eha"``, a shipped name or a
TOML path relative to the map): a log read through it without a preset is read with that one.
A map whose signals name topics is for MCAP logs and bags; one whose signals name columns is for
CSV, MAT and TDMS files (:attr:`SignalMap.kind`).

With only ``P_L`` mapped, the chamber pressures are taken as ``P1, P2 = (P_s ± P_L)/2``
(the preset's supply pressure), as the simulator does.
"""

from __future__ import annotations

import numpy as np

import math
import re
from dataclasses import dataclass
from pathlib import Path

from fdtde._util.tomlfile import read_toml
from fdtde._util.errors import InputError

SIGNAL_NAMES = ("y", "y_d", "P1", "P2", "P_L", "u")
_SIGNAL_KEYS = {"topic", "column", "field", "scale", "offset"}
_TIME_KEYS = {"source", "column", "field", "topic", "scale", "offset", "period"}
#: auxiliary signals (``aux_speed``, ``aux_current``...): read, converted and carried into the log
#: beside the core ones, for identification and reports; no command needs them
_AUX_RE = re.compile(r"^aux_[a-z0-9_]+$")
_PATH_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*)*$")


@dataclass(frozen=True)
class SignalSpec:
    """Where one signal is and its conversion to SI."""

    name: str
    topic: str | None = None
    column: str | None = None
    field: str | None = None
    scale: float = 1.0
    offset: float = 0.0

    def to_si(self, raw: np.ndarray) -> np.ndarray:
        """The raw values in SI: ``raw · scale + offset`` (as float)."""
        return raw.astype(float) * self.scale + self.offset


@dataclass(frozen=True)
class TimeSpec:
    """The time base: an MCAP time (``log_time``/``publish_time``), a field path, or a column."""

    source: str = "log_time"
    column: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    period: float | None = None


@dataclass(frozen=True)
class SignalMap:
    """A parsed, validated signal map."""

    path: str
    time: TimeSpec
    signals: dict[str, SignalSpec]
    preset: str | None = None

    @property
    def kind(self) -> str:
        """``mcap`` when its signals name topics (MCAP logs, rosbag2 bags), else ``columns`` (CSV, MAT, TDMS)."""
        return "mcap" if all(s.topic for s in self.signals.values()) else "columns"

    def default_preset(self) -> str | None:
        """The preset the map names, as a shipped name or a path resolved against the map's folder."""
        if not self.preset:
            return None
        p = Path(self.preset)
        if p.suffix == ".toml" and not p.is_absolute():
            return str(Path(self.path).parent / p)
        return self.preset

    @property
    def needs_pressure_split(self) -> bool:
        """True when the map gives ``P_L`` instead of ``P1`` and ``P2``."""
        return "P_L" in self.signals and not ("P1" in self.signals and "P2" in self.signals)


def parse_field_path(path: str) -> list[str | int]:
    """``"position[0]"`` -> ``["position", 0]``; ``"a.b[2]"`` -> ``["a", "b", 2]``."""
    if not _PATH_RE.match(path):
        raise ValueError(f"not a field path: {path!r} (use names, dots and [index])")
    parts: list[str | int] = []
    for token in path.split("."):
        name, *idx = token.replace("]", "").split("[")
        parts.append(name)
        parts += [int(i) for i in idx]
    return parts


def _num(table: dict, key: str, where: str, default: float) -> float:
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}.{key} must be a finite number, got {v!r}")
    return float(v)


def load_map(path: str | Path) -> SignalMap:
    """Read and validate a signal map (a TOML path, or a shipped map's name: ``real-eha``, ``csv-bench``, ...).

    Raises
    ------
    InputError
        Missing file, bad TOML, unknown tables or keys, a missing signal, a bad field path.
    """
    path = Path(path)
    if not path.exists() and path.suffix == "" and len(path.parts) == 1:  # a shipped map by name: "real-eha"
        from fdtde._util.shipped import shipped_dir

        shipped = shipped_dir("maps") / f"{path.name}.toml"
        if shipped.is_file():
            path = shipped
    data = read_toml(path, "signal map")
    try:
        return _build(data, str(path))
    except InputError as exc:
        raise InputError(exc.message, path=path) from None


def _build(data: dict, source: str) -> SignalMap:
    unknown = sorted(set(data) - {"time", "signals", "preset"})
    if unknown:
        raise InputError(f"unknown table(s) or key(s) {', '.join(unknown)} (known: time, signals, preset)")
    preset = data.get("preset")
    if preset is not None and not (isinstance(preset, str) and preset):
        raise InputError(f"preset must be a preset's name or a TOML path, got {preset!r}")
    t = data.get("time", {})
    bad = sorted(set(t) - _TIME_KEYS)
    if bad:
        raise InputError(f"unknown key(s) {', '.join(bad)} in [time] (known: {', '.join(sorted(_TIME_KEYS))})")
    period = t.get("period")
    if period is not None and not (isinstance(period, (int, float)) and period > 0):
        raise InputError(f"time.period must be a positive number of seconds, got {period!r}")
    src = str(t.get("source", "log_time"))
    if src not in ("log_time", "publish_time"):
        try:
            parse_field_path(src)
        except ValueError as exc:
            raise InputError(f"time.source: {exc}") from None
    time = TimeSpec(
        source=src,
        column=t.get("column"),
        scale=_num(t, "scale", "time", 1.0),
        offset=_num(t, "offset", "time", 0.0),
        period=None if period is None else float(period),
    )
    sigs = data.get("signals", {})
    unknown = sorted(n for n in set(sigs) - set(SIGNAL_NAMES) if not _AUX_RE.match(n))
    if unknown:
        raise InputError(
            f"unknown signal(s) {', '.join(unknown)} (known: {', '.join(SIGNAL_NAMES)}, "
            "and auxiliary ones named aux_NAME)"
        )
    out = {}
    for name, table in sigs.items():
        if not isinstance(table, dict):
            raise InputError(f"signals.{name} must be a table")
        bad = sorted(set(table) - _SIGNAL_KEYS)
        if bad:
            raise InputError(
                f"unknown key(s) {', '.join(bad)} in [signals.{name}] (known: {', '.join(sorted(_SIGNAL_KEYS))})"
            )
        if not (table.get("topic") or table.get("column")):
            raise InputError(f"signals.{name} needs a topic (MCAP) or a column (CSV, MAT, TDMS)")
        if table.get("field"):
            try:
                parse_field_path(str(table["field"]))
            except ValueError as exc:
                raise InputError(f"signals.{name}.field: {exc}") from None
        out[name] = SignalSpec(
            name=name,
            topic=table.get("topic"),
            column=table.get("column"),
            field=table.get("field"),
            scale=_num(table, "scale", f"signals.{name}", 1.0),
            offset=_num(table, "offset", f"signals.{name}", 0.0),
        )
    missing = [s for s in ("y", "y_d", "u") if s not in out]
    if not (("P1" in out and "P2" in out) or "P_L" in out):
        missing.append("P1 and P2 (or P_L)")
    if missing:
        raise InputError(f"the map lacks signal(s) {', '.join(missing)}")
    return SignalMap(path=source, time=time, signals=out, preset=preset)


def shipped_maps() -> dict[str, SignalMap]:
    """The maps fdtde ships (``datasets/maps/``), by file name."""
    from fdtde._util.shipped import shipped_dir

    out = {}
    for f in sorted(shipped_dir("maps").glob("*.toml")):
        try:
            out[f.name] = load_map(f)
        except InputError:  # pragma: no cover - the shipped maps are tested
            continue
    return out


def shipped_map_hint(kind: str) -> str:
    """``e.g. datasets/maps/csv-bench.toml, ...``: the shipped maps of a kind (``mcap`` or ``columns``)."""
    names = [n for n, m in shipped_maps().items() if m.kind == kind]
    return ", ".join(f"datasets/maps/{n}" for n in names) if names else "none"
