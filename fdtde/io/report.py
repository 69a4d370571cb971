"""How a log was read: the map, the resampling, what salvage recovered."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class LoadReport:
    """How a log was read: the map, the resampling, and what salvage recovered."""

    path: str
    map: str | None = None
    ingest: dict[str, Any] = field(default_factory=dict)
    salvage: dict[str, Any] = field(default_factory=dict)

    @property
    def lossy(self) -> bool:
        """True when salvage had to drop data."""
        return bool(self.salvage.get("lossy"))
