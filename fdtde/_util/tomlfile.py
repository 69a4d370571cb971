"""Read a user's TOML file (presets, gains, signal maps) with fdtde's one-line errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from fdtde._util.errors import InputError


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parsed TOML of ``path``; ``what`` names the file kind in the error ("gains file").

    Raises
    ------
    InputError
        Missing file, not UTF-8, or not valid TOML.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such {what}", path=path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not a valid TOML file ({exc})", path=path) from None
