"""The history database: one row per processed log, in SQLite (standard library).

Schema versions are kept in ``PRAGMA user_version`` and applied in order by
:data:`MIGRATIONS`, so a database written by an older fdtde is upgraded in place.
Each log is recorded in one transaction: a crash leaves either the whole row or none.
"""

from __future__ import annotations

import dataclasses
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Iterable, Mapping

from fdtde._util.errors import InputError

#: statements that bring the schema from version i to i + 1
MIGRATIONS: list[list[str]] = [
    [
        """CREATE TABLE logs (
            id INTEGER PRIMARY KEY,
            sha256 TEXT NOT NULL UNIQUE,
            path TEXT NOT NULL,
            night TEXT NOT NULL,
            processed_at TEXT NOT NULL,
            status TEXT NOT NULL CHECK (status IN ('ok', 'rejected')),
            reason TEXT,
            t_start_s REAL, t_end_s REAL,
            calibration_sha256 TEXT, detector TEXT, mu REAL,
            alarms INTEGER, first_alarm_s REAL,
            ct_hat REAL, ct_hat_std REAL,
            rms_error_mm REAL, rms_effort_v REAL,
            healthy_level REAL
        )""",
        "CREATE INDEX logs_night ON logs (night)",
    ],
    [  # 2: alarms raised outside the calibration's operating envelope, and how much of the log is outside
        "ALTER TABLE logs ADD COLUMN alarms_outside INTEGER",
        "ALTER TABLE logs ADD COLUMN outside_fraction REAL",
    ],
    [  # 3: the diagnosis of a log with an alarm (fdtde.diagnosis.bank): fault, size, unit
        "ALTER TABLE logs ADD COLUMN diagnosis TEXT",
        "ALTER TABLE logs ADD COLUMN diagnosis_size REAL",
        "ALTER TABLE logs ADD COLUMN diagnosis_unit TEXT",
    ],
    [  # 4: the bench a log came from (a fleet's nightly.toml names several; '' for a single bench)
        "ALTER TABLE logs ADD COLUMN bench TEXT",
    ],
    [  # 5: how much of the log the calibration's model explains, and whether much worse than calibration's
        "ALTER TABLE logs ADD COLUMN model_fit_r2 REAL",
        "ALTER TABLE logs ADD COLUMN model_fit_worse INTEGER",
    ],
]
SCHEMA_VERSION = len(MIGRATIONS)


@dataclass(frozen=True)
class HistoryRow:
    """One log's row: what the nightly recorded of it (the ``logs`` table's columns, SI units).

    A rejected log has ``status == "rejected"`` and its ``reason``; a processed one its numbers.
    """

    sha256: str
    path: str
    night: str
    processed_at: str
    status: str
    reason: str | None = None
    t_start_s: float | None = None
    t_end_s: float | None = None
    calibration_sha256: str | None = None
    detector: str | None = None
    mu: float | None = None
    alarms: int | None = None
    first_alarm_s: float | None = None
    #: the leak-size estimate Ĉ_t [m³/(s·Pa½)] and its σ
    ct_hat: float | None = None
    ct_hat_std: float | None = None
    rms_error_mm: float | None = None
    rms_effort_v: float | None = None
    #: the detector statistic's healthy level, in units of μ (a drift towards 1 means recalibrate)
    healthy_level: float | None = None
    #: alarms raised outside the calibration's operating envelope, and the share of the log outside it
    alarms_outside: int | None = None
    outside_fraction: float | None = None
    diagnosis: str | None = None
    diagnosis_size: float | None = None
    diagnosis_unit: str | None = None
    #: the bench of a fleet ('' or None for a single bench)
    bench: str | None = None
    model_fit_r2: float | None = None
    model_fit_worse: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """The row as a dict of its columns."""
        return dataclasses.asdict(self)


#: the table's columns, in order: :class:`HistoryRow`'s fields
COLUMNS = tuple(f.name for f in dataclasses.fields(HistoryRow))


class History:
    """Open (creating or upgrading) the history database at ``path``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None, timeout=10.0)
            version = self.db.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise InputError(f"not a history database ({exc})", path=self.path) from None
        if version > SCHEMA_VERSION:
            raise InputError(f"written by a newer fdtde (schema {version} > {SCHEMA_VERSION})", path=self.path)
        self.db.execute("PRAGMA journal_mode=WAL")
        for v in range(version, SCHEMA_VERSION):
            self.db.execute("BEGIN IMMEDIATE")
            try:
                for stmt in MIGRATIONS[v]:
                    self.db.execute(stmt)
                self.db.execute(f"PRAGMA user_version = {v + 1}")
                self.db.execute("COMMIT")
            except BaseException:
                self.db.execute("ROLLBACK")
                raise

    @property
    def version(self) -> int:
        """Schema version of the open database."""
        return int(self.db.execute("PRAGMA user_version").fetchone()[0])

    def has(self, sha256: str) -> bool:
        """Whether a log with this content was already recorded."""
        return self.db.execute("SELECT 1 FROM logs WHERE sha256 = ?", (sha256,)).fetchone() is not None

    def record(self, row: HistoryRow | Mapping[str, Any]) -> None:
        """Insert one log's row in its own transaction (a dict's unknown keys are refused)."""
        if not isinstance(row, HistoryRow):
            unknown = set(row) - set(COLUMNS)
            if unknown:
                raise ValueError(f"unknown history columns {sorted(unknown)}")
            row = HistoryRow(**row)
        values = row.to_dict()
        cols = [c for c in COLUMNS if values[c] is not None]
        self.db.execute("BEGIN IMMEDIATE")
        try:
            self.db.execute(
                f"INSERT INTO logs ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})", [values[c] for c in cols]
            )
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise

    def rows(self, where: str = "", params: Iterable[Any] = ()) -> list[HistoryRow]:
        """Rows, oldest first.

        Parameters
        ----------
        where : str
            An SQL condition with ``?`` parameters.
        params : iterable
            Its parameters.

        Returns
        -------
        list of HistoryRow
        """
        cur = self.db.execute(
            f"SELECT {', '.join(COLUMNS)} FROM logs {('WHERE ' + where) if where else ''} ORDER BY night, id",
            tuple(params),
        )
        return [HistoryRow(*r) for r in cur.fetchall()]

    def close(self) -> None:
        """Close the connection."""
        self.db.close()
