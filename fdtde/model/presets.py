"""Presets: the shipped ``datasets/presets/*.toml`` and the user's, read into a :class:`Preset`.

The loader sits above the plant's parameters (:mod:`fdtde.model.params`), the bench-grade
physics (:mod:`fdtde.model.bench`) and the faults, because a preset may hold all three.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

from fdtde._util.errors import InputError, UsageError
from fdtde._util.shipped import shipped_dir
from fdtde._util.tomlfile import read_toml
from fdtde.model.bench import bench_from_dict
from fdtde.model.params import KINDS, EhaParams, Preset, SensorParams


#: keys of a preset's [estimator] table (validated where the estimator is built)
ESTIMATOR_KEYS = {"psi3", "psi3_tc", "command_delay", "damping_tc", "damping_prior_v", "lipschitz", "discretization"}


def presets_dir() -> Path:
    """Folder holding the shipped presets, in a wheel or in a source checkout."""
    return shipped_dir("presets")


def available_presets() -> list[str]:
    """Names of the shipped presets."""
    return sorted(p.stem for p in presets_dir().glob("*.toml"))


def _value(key: str, v: Any) -> Any:
    """A table's value as its field takes it: a name, a list of names, or a number."""
    if key == "kind":
        return str(v)
    if key == "controller_reads":
        if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
            raise ValueError(f"controller_reads must be a list of signal names, got {v!r}")
        return tuple(v)
    return float(v)


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})", path=where)
    try:
        return cls(**{k: _value(k, v) for k, v in table.items()})
    except TypeError as exc:
        raise InputError(f"incomplete table: {exc}", path=where) from None
    except (ValueError, UsageError) as exc:
        raise InputError(str(exc), path=where) from None


def preset_from_dict(data: dict[str, Any], *, source: str) -> Preset:
    """Build a :class:`Preset` from the parsed TOML (or the JSON copy in a log).

    Parameters
    ----------
    data : dict
        ``name``, ``description``, ``[plant]`` and ``[sensors]`` tables.
    source : str
        Where the data came from, for messages.

    Returns
    -------
    Preset

    Raises
    ------
    InputError
        Unknown or missing keys, or non-physical values.
    """
    if "plant" not in data:
        raise InputError("no [plant] table", path=source)
    bench = None
    plant_table = dict(data["plant"])
    kind = str(plant_table.get("kind", "bench" if data.get("bench") is not None else "eq6"))
    if kind not in KINDS:
        raise InputError(f"[plant] kind must be one of {', '.join(KINDS)}, got {kind!r}", path=source)
    if (kind == "bench") != (data.get("bench") is not None):
        raise InputError(
            '[plant] kind = "bench" goes with a [bench] table, and a [bench] table with kind "bench"',
            path=source,
        )
    plant_table["kind"] = kind
    if data.get("bench") is not None:
        bench = bench_from_dict(dict(data["bench"]), source)
    tables: dict[str, dict | None] = {}
    for table in ("estimator", "detection"):
        tables[table] = None
        if data.get(table) is not None:
            tables[table] = dict(data[table])
            unknown = sorted(set(tables[table] or {}) - ESTIMATOR_KEYS)
            if unknown:
                raise InputError(
                    f"unknown [{table}] key(s) {', '.join(unknown)} (known: {', '.join(sorted(ESTIMATOR_KEYS))})",
                    path=source,
                )
    estimator = tables["estimator"]
    controllers = None
    if data.get("controllers") is not None:
        controllers = data["controllers"]
        if not (isinstance(controllers, dict) and all(isinstance(v, dict) for v in controllers.values())):
            raise InputError(
                "[controllers] must hold one table of gains per controller, e.g. [controllers.ftc]", path=source
            )
        controllers = {str(k): dict(v) for k, v in controllers.items()}
    return Preset(
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        plant=_build(EhaParams, plant_table, source),
        sensors=_build(SensorParams, dict(data.get("sensors", {})), source),
        source=source,
        bench=bench,
        estimator=estimator,
        controllers=controllers,
        identification=dict(data["identification"]) if isinstance(data.get("identification"), dict) else None,
        detection=tables["detection"],
    )


def load_preset(name_or_path: str | Path) -> Preset:
    """Load a shipped preset by name (``paper``, ``paper-literal``) or a TOML file by path.

    Raises
    ------
    UsageError
        Unknown preset name.
    InputError
        The file is missing, is not TOML, or has unknown or missing keys.
    """
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith(".toml") or path.exists()):
        path = presets_dir() / f"{text}.toml"
        if not path.is_file():
            raise UsageError(
                f"unknown preset {text!r} (shipped: {', '.join(available_presets())}; or give a path to a .toml file)"
            )
    data = read_toml(path, "preset file")
    return preset_from_dict(data, source=str(path) if path.parent != presets_dir() else path.stem)
