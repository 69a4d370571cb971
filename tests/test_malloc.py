"""The command line's allocator settings (fdtde/_util/malloc.py): set on glibc, left alone when asked."""

from __future__ import annotations

import subprocess
import sys

import pytest

CODE = "from fdtde._util.malloc import tune_malloc; print(tune_malloc())"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_set_on_glibc_and_left_alone_when_asked(monkeypatch):
    import os

    env = {
        k: v for k, v in os.environ.items() if k not in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_ARENA_MAX", "FDTDE_MALLOC")
    }
    run = lambda **e: subprocess.run(  # noqa: E731
        [sys.executable, "-c", CODE], capture_output=True, text=True, env=dict(env, **e), check=True
    ).stdout.strip()
    assert run() == "True"
    assert run(FDTDE_MALLOC="default") == "False"
    assert run(MALLOC_ARENA_MAX="4") == "False"  # the environment's own choice wins
    assert run(MALLOC_TRIM_THRESHOLD_="131072") == "False"
