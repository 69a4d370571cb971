"""The history database: schema version, migrations, one transaction per log, no duplicates."""

from __future__ import annotations

import sqlite3

import pytest

from fdtde._util.errors import InputError
from fdtde.ops.history import SCHEMA_VERSION, History


def _row(sha, night="2026-12-14", **kw):
    return {"sha256": sha, "path": f"/inbox/{sha}.mcap", "night": night, "processed_at": "t", "status": "ok", **kw}


def test_create_record_and_reopen(tmp_path):
    h = History(tmp_path / "h.sqlite")
    assert h.version == SCHEMA_VERSION
    h.record(_row("a", alarms=2, ct_hat=2.4e-8, ct_hat_std=1e-9))
    h.record(_row("b", night="2026-12-15", status="rejected", reason="truncated"))
    assert h.has("a") and not h.has("c")
    h.close()
    h = History(tmp_path / "h.sqlite")
    rows = h.rows()
    assert [r.sha256 for r in rows] == ["a", "b"]
    assert rows[0].ct_hat == 2.4e-8 and rows[1].reason == "truncated"
    assert [r.sha256 for r in h.rows("status = ?", ["ok"])] == ["a"]


def test_a_log_is_recorded_once_and_a_failed_insert_leaves_nothing(tmp_path):
    h = History(tmp_path / "h.sqlite")
    h.record(_row("a"))
    with pytest.raises(sqlite3.IntegrityError):
        h.record(_row("a"))
    with pytest.raises(sqlite3.IntegrityError):
        h.record(_row("x", status="maybe"))
    with pytest.raises(ValueError):
        h.record(_row("y", colour="red"))
    assert [r.sha256 for r in h.rows()] == ["a"]


def test_migrates_an_older_database_and_refuses_a_newer_one(tmp_path):
    p = tmp_path / "old.sqlite"
    sqlite3.connect(p).close()  # version 0: empty
    assert History(p).version == SCHEMA_VERSION
    q = tmp_path / "new.sqlite"
    db = sqlite3.connect(q)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.close()
    with pytest.raises(InputError, match="newer fdtde"):
        History(q)
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(InputError, match="not a history database"):
        History(tmp_path / "junk.sqlite")


def test_a_version_1_history_is_upgraded_in_place(tmp_path):
    from fdtde.ops.history import MIGRATIONS

    db = sqlite3.connect(tmp_path / "old.sqlite")
    for stmt in MIGRATIONS[0]:
        db.execute(stmt)
    db.execute("PRAGMA user_version = 1")
    db.execute(
        "INSERT INTO logs (sha256, path, night, processed_at, status, alarms) "
        "VALUES ('a', 'p', '2026-12-01', 't', 'ok', 1)"
    )
    db.commit()
    db.close()
    h = History(tmp_path / "old.sqlite")
    assert h.version == SCHEMA_VERSION == 5
    row = h.rows()[0]
    assert row.alarms == 1 and row.alarms_outside is None and row.diagnosis is None and row.bench is None
    assert row.model_fit_r2 is None and row.model_fit_worse is None
    h.record(
        _row(
            "b",
            alarms=2,
            alarms_outside=1,
            outside_fraction=0.07,
            diagnosis="external-leakage",
            diagnosis_size=3e-8,
            diagnosis_unit="m^3/(s Pa^0.5)",
        )
    )
    got = h.rows("sha256 = ?", ["b"])[0]
    assert got.alarms_outside == 1 and got.diagnosis == "external-leakage" and got.diagnosis_size == 3e-8
