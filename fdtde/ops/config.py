"""``nightly.toml``, typed: one bench's :class:`NightlyConfig`, a fleet's :class:`FleetConfig`, and their reader.

The keys a file may hold are the configuration classes' own fields (a bench's: ``inbox``,
``calibration``, ``preset``, ``map``, ``maintenance_limit_ct``; the file's: those, ``reports``,
``history``, ``log_file``, ``scheduler`` and ``benches``); an unknown key, a missing one or a value
of the wrong type is refused with the file's name. Relative paths are relative to the file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdtde._util.errors import InputError
from fdtde._util.location import Remote, as_path, is_url
from fdtde._util.tomlfile import read_toml

#: the log files an inbox is read for
LOG_SUFFIXES = (".mcap", ".csv", ".mat", ".tdms")


@dataclass(frozen=True)
class NightlyConfig:
    """One bench's configuration; relative paths are relative to the configuration file.

    ``reports`` is where this bench's night and trend pages go (the configuration's ``reports`` for
    a single bench, ``reports/NAME`` in a fleet); ``bench`` is its name (``""`` for a single bench).
    """

    inbox: Path | Remote
    reports: Path
    history: Path
    calibration: Path
    preset: str
    map: Path | None
    maintenance_limit_ct: float
    log_file: Path
    bench: str = ""


@dataclass(frozen=True)
class FleetConfig:
    """``nightly.toml``: the benches, and the history, reports folder and log they share."""

    benches: tuple[NightlyConfig, ...]
    reports: Path
    history: Path
    log_file: Path
    scheduler: str | None = None
    #: the bucket the reports go to (``reports`` is then its local mirror)
    reports_url: Remote | None = None

    @property
    def is_fleet(self) -> bool:
        """The configuration names its benches (``[benches.NAME]``)."""
        return bool(self.benches and self.benches[0].bench)


#: what a ``[benches.NAME]`` table may set: a bench's own fields (its reports, history and log are the file's)
BENCH_KEYS = frozenset(f.name for f in dataclasses.fields(NightlyConfig)) - {"reports", "history", "log_file", "bench"}
#: what the file may set at its top: a bench's keys (its defaults, or the single bench), and the shared ones
KEYS = BENCH_KEYS | {"reports", "history", "log_file", "scheduler", "benches"}
#: keys whose values are text (paths, URLs, names)
_TEXT = ("inbox", "calibration", "preset", "map", "reports", "history", "log_file", "scheduler")


def _check_types(t: dict[str, Any], path: Path, where: str = "") -> None:
    for k in _TEXT:
        if k in t and not isinstance(t[k], str):
            raise InputError(f"{where}{k} must be a string, got {type(t[k]).__name__}", path=path)
    v = t.get("maintenance_limit_ct")
    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
        raise InputError(f"{where}maintenance_limit_ct must be a number, got {type(v).__name__}", path=path)


def load_config(path: str | Path) -> FleetConfig:
    """Read and validate ``nightly.toml`` (one bench, or ``[benches.NAME]`` tables of a fleet)."""
    path = Path(path)
    d = read_toml(path, "nightly configuration")
    unknown = sorted(set(d) - KEYS)
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(KEYS))})", path=path)
    _check_types(d, path)
    fleet = d.get("benches")
    need = {"reports", "history"} | (set() if fleet else {"inbox", "calibration"})
    missing = sorted(need - set(d))
    if missing:
        raise InputError(f"missing key(s) {', '.join(missing)}", path=path)
    base = path.resolve().parent

    def rel(v: str) -> Path:
        return (base / v).resolve()

    def place(v: str) -> Path | Remote:
        return as_path(v) if is_url(v) else rel(v)

    history = rel(d["history"])
    reports_url = as_path(d["reports"]) if is_url(d["reports"]) else None
    if isinstance(reports_url, Remote):
        mirror = "".join(c if c.isalnum() or c in "-_." else "_" for c in reports_url.url)
        reports = history.parent / ".nightly-reports" / mirror
    else:
        reports = rel(d["reports"])
    log_file = rel(d["log_file"]) if d.get("log_file") else reports / "nightly.log"

    def bench(name: str, t: dict, where: Path) -> NightlyConfig:
        lacking = sorted({"inbox", "calibration"} - set(t))
        if lacking:
            raise InputError(
                f"{'bench ' + repr(name) + ': ' if name else ''}missing key(s) {', '.join(lacking)}", path=path
            )
        limit = float(t.get("maintenance_limit_ct", d.get("maintenance_limit_ct", 2e-8)))
        if not (limit > 0 and math.isfinite(limit)):
            raise InputError("maintenance_limit_ct must be positive", path=path)
        return NightlyConfig(
            inbox=place(t["inbox"]),
            reports=where,
            history=history,
            calibration=rel(t["calibration"]),
            preset=str(t.get("preset", d.get("preset", "paper"))),
            map=rel(t["map"]) if t.get("map") else None,
            maintenance_limit_ct=limit,
            log_file=log_file,
            bench=name,
        )

    scheduler = str(d["scheduler"]) if d.get("scheduler") else None
    if not fleet:
        return FleetConfig(
            benches=(bench("", d, reports),),
            reports=reports,
            history=history,
            log_file=log_file,
            scheduler=scheduler,
            reports_url=reports_url,  # type: ignore[arg-type]
        )
    if not isinstance(fleet, dict) or not all(isinstance(t, dict) for t in fleet.values()):
        raise InputError("benches must be tables: [benches.NAME] with inbox, calibration, ...", path=path)
    benches = []
    for name, t in fleet.items():
        bad = sorted(set(t) - BENCH_KEYS)
        if bad:
            raise InputError(
                f"bench {name!r}: unknown key(s) {', '.join(bad)} (known: {', '.join(sorted(BENCH_KEYS))})", path=path
            )
        _check_types(t, path, f"bench {name!r}: ")
        if not name or name in ("fleet", ".figures") or "/" in name:
            raise InputError(f"bench name {name!r} is not usable as a folder name", path=path)
        benches.append(bench(name, t, reports / name))
    return FleetConfig(
        benches=tuple(benches),
        reports=reports,
        history=history,
        log_file=log_file,
        scheduler=scheduler,
        reports_url=reports_url,  # type: ignore[arg-type]
    )
