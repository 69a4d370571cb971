"""The history database: one row per processed log, in SQLite (standard library).

Schema versions are kept in ``PRAGMA user_version`` and applied in order by
:data:`MIGRATIONS`, so a database written by an older fdtde is upgraded in place.
Each log is recorded in one transaction: a crash leaves either the whole row or none.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any
from collections.abc import Iterable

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
COLUMNS = (
    "sha256",
    "path",
    "night",
    "processed_at",
    "status",
    "reason",
    "t_start_s",
    "t_end_s",
    "calibration_sha256",
    "detector",
    "mu",
    "alarms",
    "first_alarm_s",
    "ct_hat",
    "ct_hat_std",
    "rms_error_mm",
    "rms_effort_v",
    "healthy_level",
    "alarms_outside",
    "outside_fraction",
    "diagnosis",
    "diagnosis_size",
    "diagnosis_unit",
    "bench",
    "model_fit_r2",
    "model_fit_worse",
)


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

    def record(self, row: dict[str, Any]) -> None:
        """Insert one log's row in its own transaction (unknown keys are refused)."""
        unknown = set(row) - set(COLUMNS)
        if unknown:
            raise ValueError(f"unknown history columns {sorted(unknown)}")
        cols = [c for c in COLUMNS if c in row]
        self.db.execute("BEGIN IMMEDIATE")
        try:
            self.db.execute(
                f"INSERT INTO logs ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})", [row[c] for c in cols]
            )
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise

    def rows(self, where: str = "", params: Iterable[Any] = ()) -> list[dict[str, Any]]:
        """Rows as dictionaries, oldest first.

        Parameters
        ----------
        where : str
            An SQL condition with ``?`` parameters.
        params : iterable
            Its parameters.

        Returns
        -------
        list of dict
        """
        cur = self.db.execute(
            f"SELECT {', '.join(COLUMNS)} FROM logs {('WHERE ' + where) if where else ''} ORDER BY night, id",
            tuple(params),
        )
        return [dict(zip(COLUMNS, r)) for r in cur.fetchall()]

    def close(self) -> None:
        """Close the connection."""
        self.db.close()
