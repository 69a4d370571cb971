"""Controllers behind one interface (:class:`fdtde.control.base.Controller`), by name.

Names: ``pid`` (eq. 40), ``bctde`` (eq. 41-42) and its ablation ``bctde-notde``,
``ftc`` (eq. 24-38) and its ablations ``ftc-notde`` (no TDE compensation) and
``ftc-fixed`` (a fixed robust gain η instead of the adaptive η̂).

Gains come from the dataclass defaults (the paper's) or a TOML file, one table per
controller family; an ablation reads its family's table and then its own::

    [pid]
    kp = 120.0
    [ftc]
    varpi = 40.0
    [ftc-fixed]
    eta0 = 2.0
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from fdtde.control.base import Controller
from fdtde.control.bctde import Bctde, BctdeGains
from fdtde.control.ftc import Ftc, FtcGains
from fdtde.control.pid import Pid, PidGains
from fdtde._util.tomlfile import read_toml
from fdtde._util.errors import InputError, UsageError

#: fixed robust gain of ``ftc-fixed`` [m/s³]: about the RMS TDE error of a healthy run
#: (2.1 measured, tests/test_tde.py), the bound D that Assumption 2 asks η to exceed
FIXED_ETA = 2.0

_FAMILY: dict[str, tuple[str, Any]] = {
    "pid": ("pid", PidGains),
    "bctde": ("bctde", BctdeGains),
    "bctde-notde": ("bctde", BctdeGains),
    "ftc": ("ftc", FtcGains),
    "ftc-notde": ("ftc", FtcGains),
    "ftc-fixed": ("ftc", FtcGains),
}
CONTROLLERS: tuple[str, ...] = tuple(_FAMILY)
PAPER_CONTROLLERS = ("pid", "bctde", "ftc")


def _gains(name: str, config: dict[str, Any], source: str) -> Any:
    family, cls = _FAMILY[name]
    values: dict[str, Any] = {"eta0": FIXED_ETA} if name == "ftc-fixed" else {}
    for table in dict.fromkeys((family, name)):
        values.update(config.get(table, {}))
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise InputError(
            f"unknown gain(s) {', '.join(unknown)} for {name} (known: {', '.join(sorted(known))})", path=source
        )
    try:
        return cls(**{k: float(v) for k, v in values.items()})
    except (TypeError, ValueError) as exc:
        raise InputError(f"gains of {name}: {exc}", path=source) from None
    except UsageError as exc:
        raise UsageError(f"{source}: {exc}") from None


def make_controller(name: str, config: dict[str, Any] | None = None, source: str = "defaults") -> Controller:
    """Return the controller called ``name``, with gains from ``config`` (parsed TOML) or defaults.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    config : dict, optional
        Parsed gains TOML (tables per controller).
    source : str
        Where the gains came from, recorded in the controller's metadata.

    Returns
    -------
    Controller

    Raises
    ------
    UsageError
        Unknown name (the message lists the known ones) or gains that violate the
        design conditions (non-positive gains, ϖ ≤ 0, Γ ≤ 0).
    InputError
        Unknown or non-numeric keys in the gains file.
    """
    if name not in _FAMILY:
        raise UsageError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    g = _gains(name, config or {}, source)
    if name == "pid":
        return Pid(gains=g)
    if name.startswith("bctde"):
        return Bctde(gains=g, use_tde=name == "bctde")
    return Ftc(gains=g, use_tde=name != "ftc-notde", adaptive=name != "ftc-fixed")


def load_gains(path: str | Path) -> dict[str, Any]:
    """Parse a gains TOML file, refusing tables that name no controller."""
    path = Path(path)
    config = read_toml(path, "gains file")
    unknown = sorted(k for k in config if k not in _FAMILY or not isinstance(config[k], dict))
    if unknown:
        raise InputError(f"unknown table(s) {', '.join(unknown)} (known: {', '.join(CONTROLLERS)})", path=path)
    for name in CONTROLLERS:  # validate every table now, before any work
        make_controller(name, config, str(path))
    return config


def parse_controller_list(text: str) -> list[str]:
    """``"pid,bctde,ftc"`` -> names, refusing unknown or repeated ones."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError("no controller named")
    for n in names:
        if n not in _FAMILY:
            raise UsageError(f"unknown controller {n!r} (known: {', '.join(CONTROLLERS)})")
    if len(set(names)) != len(names):
        raise UsageError(f"controller named twice in {text!r}")
    return names


__all__ = [
    "CONTROLLERS",
    "PAPER_CONTROLLERS",
    "Controller",
    "Ftc",
    "FtcGains",
    "Pid",
    "PidGains",
    "Bctde",
    "BctdeGains",
    "make_controller",
    "load_gains",
    "parse_controller_list",
]
