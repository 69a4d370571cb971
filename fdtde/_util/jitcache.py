"""Point Numba's on-disk cache at a folder keyed by a hash of fdtde's source.

Numba invalidates a cached function only when *its own* file changes, not when a
function it calls changes (numba issue 6845): after an edit or an upgrade the
closed loop would run stale controller code. Keying the cache folder by the hash
of every source file of the package makes any change start a fresh cache.
Called by the ``fdtde`` command (:func:`fdtde.cli.main`) before any compiled module is imported;
the library never calls it on import. A script may call :func:`fdtde.configure_jit_cache` first.

Numba itself is not imported here (it costs ~0.3 s, and ``fdtde --help`` must not pay it): when it is
not loaded yet, ``NUMBA_CACHE_DIR`` is set for it to read at its own import, and the user's original
base is kept in ``FDTDE_NUMBA_CACHE_BASE`` so child processes (workers, subprocesses) key the same
folder instead of nesting a second one inside it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

#: where the user's own cache base is kept once NUMBA_CACHE_DIR points at the keyed folder
BASE_ENV = "FDTDE_NUMBA_CACHE_BASE"


def source_hash() -> str:
    """SHA-1 of the package's Python sources (names and contents), 16 hex digits."""
    root = Path(__file__).resolve().parents[1]  # the fdtde package
    h = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    """Point Numba's cache at ``<base>/fdtde-<hash>`` if that folder is writable (module docstring).

    Sets ``NUMBA_CACHE_DIR`` (and ``FDTDE_NUMBA_CACHE_BASE``, read by child processes) and removes
    cache folders of other fdtde sources unused for 30 days. Call it before the first compiled
    function runs.
    """
    import sys

    base = (
        os.environ.get(BASE_ENV)
        or os.environ.get("NUMBA_CACHE_DIR")
        or os.path.join(
            os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "fdtde", "numba"
        )
    )
    target = Path(base) / f"fdtde-{source_hash()}"
    try:
        target.mkdir(parents=True, exist_ok=True)
        probe = target / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError:
        return  # keep Numba's default locations
    os.environ[BASE_ENV] = base
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    numba = sys.modules.get("numba")
    if numba is not None:  # already imported by the caller: it has read its config
        numba.config.CACHE_DIR = str(target)
    _prune(target)


def _prune(current: Path, days: float = 30.0) -> None:
    """Remove cache folders of other fdtde sources not touched for ``days`` (best effort)."""
    import shutil
    import time

    limit = time.time() - days * 86400.0
    try:
        for d in current.parent.glob("fdtde-*"):
            if d != current and d.is_dir() and d.stat().st_mtime < limit:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


def cache_is_cold(dispatcher: object) -> bool | None:
    """True when a cached Numba function has nothing on disk yet (its first call compiles it).

    Parameters
    ----------
    dispatcher : numba dispatcher
        An ``@njit(cache=True)`` function.

    Returns
    -------
    bool or None
        None when it cannot be told (not a cached dispatcher, another Numba layout).
    """
    try:
        index = dispatcher._cache._cache_file._index_path  # type: ignore[attr-defined]
    except AttributeError:
        return None
    return not os.path.exists(index)
