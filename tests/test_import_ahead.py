"""`import_ahead`: modules imported on a thread, a failing one left for the real import to report."""

from __future__ import annotations

import importlib
import sys

import pytest

from fdtde._util.ahead import import_ahead


def test_modules_are_imported_on_the_thread(tmp_path, monkeypatch):
    (tmp_path / "fdtde_probe_a.py").write_text("import threading\nWHERE = threading.current_thread().name\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "fdtde_probe_a", raising=False)
    import_ahead("fdtde_probe_a").join(10)
    assert sys.modules["fdtde_probe_a"].WHERE == "fdtde-import"


def test_a_failing_import_stops_quietly_and_fails_where_it_is_needed(tmp_path, monkeypatch):
    (tmp_path / "fdtde_probe_bad.py").write_text("raise ImportError('probe: broken on purpose')\n")
    (tmp_path / "fdtde_probe_after.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for m in ("fdtde_probe_bad", "fdtde_probe_after"):
        monkeypatch.delitem(sys.modules, m, raising=False)
    th = import_ahead("fdtde_probe_bad", "fdtde_probe_after")
    th.join(10)
    assert not th.is_alive()
    assert "fdtde_probe_bad" not in sys.modules and "fdtde_probe_after" not in sys.modules  # stopped at the first
    with pytest.raises(ImportError, match="broken on purpose"):
        importlib.import_module("fdtde_probe_bad")
