"""A bucket's reports: the local mirror filled from the bucket on its first run, and the files a run changed put back.

The pages are written locally (atomically, then swapped in) and only then put, one object each;
what was put is kept in the mirror's :data:`PUSHED` manifest, so a run killed during its puts has
them made by the next run.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from fdtde._util.location import Remote


#: in a bucket's local mirror: each file's size and modification time when it was last put to the bucket
PUSHED = ".pushed.json"


def files_state(root: Path) -> dict[str, list[int]]:
    """Every file below ``root`` (by relative name) with its size and modification time."""
    return {
        f.relative_to(root).as_posix(): [f.stat().st_size, f.stat().st_mtime_ns]
        for f in root.rglob("*")
        if f.is_file() and f.name != PUSHED and not f.name.endswith(".tmp")
    }


def push(root: Path, bucket: Remote, *, skip: Path | None = None) -> int:
    """Put the files below ``root`` that the bucket does not have as they are now (same relative keys).

    What was put is kept in ``root/.pushed.json`` (written after the puts), so a run killed before or
    during its puts has them made by the next run.

    Parameters
    ----------
    root : Path
        The local mirror.
    bucket : Remote
        The bucket's reports prefix.
    skip : Path, optional
        A file put last whatever its state (the run's own log, still being written).

    Returns
    -------
    int
        Files put.
    """
    manifest = root / PUSHED
    try:
        pushed = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        pushed = {}
    skipped = skip.relative_to(root).as_posix() if skip is not None and skip.is_relative_to(root) else None
    n = 0
    now = files_state(root)
    for rel, state in sorted(now.items()):
        if pushed.get(rel) == state or rel == skipped:
            continue
        (bucket / rel).upload(root / rel)
        pushed[rel] = state
        n += 1
    if skipped is not None and skipped in now:
        (bucket / skipped).upload(root / skipped)  # the run's log, up to here
    tmp = manifest.with_name(PUSHED + ".tmp")
    tmp.write_text(json.dumps(pushed, sort_keys=True), encoding="utf-8")
    tmp.replace(manifest)
    return n


def pull(bucket: Remote, root: Path) -> None:
    """Fill a new local mirror with what the bucket's reports prefix holds (figures, earlier nights).

    Parameters
    ----------
    bucket : Remote
        The bucket's reports prefix.
    root : Path
        The mirror to create (filled beside it, then renamed).
    """
    tmp = root.with_name(root.name + ".pulling")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    if bucket.exists():
        for key in bucket.fs.find(bucket.key):
            rel = key[len(bucket.key.rstrip("/")) + 1 :]
            dest = tmp / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            bucket.fs.get_file(key, str(dest))
    (tmp / PUSHED).write_text(json.dumps(files_state(tmp), sort_keys=True), encoding="utf-8")
    tmp.replace(root)
