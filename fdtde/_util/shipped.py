"""Where the shipped data lives: ``datasets/`` in a checkout, ``fdtde/_data/`` in a wheel."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def shipped_dir(kind: str) -> Path:
    """Folder of shipped ``kind`` (``presets`` or ``samples``), installed or in a checkout."""
    packaged = resources.files("fdtde") / "_data" / kind
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "datasets" / kind


def sample_logs() -> dict[str, Path]:
    """The shipped sample MCAP logs by name (see ``datasets/make_samples.py``).

    Returns
    -------
    dict of str to Path
        ``healthy-1``, ``healthy-2`` (30 s, paper preset, FTC) and ``leak-5e-8`` (abrupt leak at 6 s).
    """
    return {p.stem: p for p in sorted(shipped_dir("samples").glob("*.mcap"))}
