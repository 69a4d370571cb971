"""Scenarios: reference trajectory, duration and fault, by name.

``healthy``: matched and mismatched disturbances, no fault (the paper's scenario 1).
``leak-abrupt``: plus the leakage of eq. (4) with ``α = 8``, ``C_t0 = 2.5e-8``,
onset 6 s (scenario 2). ``leak-incipient``: the same size growing with ``α = 0.2``
(time constant 5 s). The reference is ``20·sin(0.2πt − π/2)`` mm for 30 s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math
from dataclasses import dataclass, field, replace


from fdtde._util.errors import UsageError
from fdtde.model.fault import LeakageFault
from fdtde.sim.references import Reference, SineReference, make_reference  # noqa: F401 (SineReference re-exported)

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Sequence
    from fdtde.model.faults import FaultSpec


@dataclass(frozen=True)
class Scenario:
    """A named simulated experiment.

    Attributes
    ----------
    name : str
        Its name.
    fault : LeakageFault
        The internal leak (``ct0 = 0``: none).
    duration_s : float
        Length [s].
    reference : Reference
        The reference profile.
    faults : tuple of FaultSpec
        The other faults of :mod:`fdtde.model.faults`, at most one of each kind.
    """

    name: str
    fault: LeakageFault
    duration_s: float = 30.0
    reference: Reference = field(default_factory=SineReference)
    faults: tuple = ()

    @property
    def healthy(self) -> bool:
        """True when no fault has a size."""
        return self.fault.healthy and all(f.size == f.neutral for f in self.faults)

    def fault_specs(self) -> list:
        """Every fault as a :class:`~fdtde.model.faults.FaultSpec` (the internal leak included), for metadata."""
        from fdtde.model.faults import FaultSpec

        out = (
            []
            if self.fault.healthy
            else [FaultSpec("internal-leakage", self.fault.ct0, self.fault.alpha, self.fault.onset_s)]
        )
        return out + [f for f in self.faults if f.size != f.neutral]

    def __post_init__(self) -> None:
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise UsageError(f"duration must be positive, got {self.duration_s}")

    def to_dict(self) -> dict[str, object]:
        """Plain dictionary for metadata."""
        return {
            "name": self.name,
            "duration_s": self.duration_s,
            "reference": self.reference.to_dict(),
            "fault": self.fault.to_dict(),
            "faults": [f.to_dict() for f in self.fault_specs()],
            "healthy": self.healthy,
        }


PAPER_CT0 = 2.5e-8
SCENARIOS = {
    "healthy": LeakageFault(onset_s=6.0, alpha=8.0, ct0=0.0),
    "leak-abrupt": LeakageFault(onset_s=6.0, alpha=8.0, ct0=PAPER_CT0),
    "leak-incipient": LeakageFault(onset_s=6.0, alpha=0.2, ct0=PAPER_CT0),
}


def make_scenario(
    name: str,
    *,
    duration_s: float | None = None,
    ct0: float | None = None,
    alpha: float | None = None,
    onset_s: float | None = None,
    profile: str = "sine",
    profile_seed: int = 0,
) -> Scenario:
    """Scenario by name, with optional overrides of the fault and the duration.

    Parameters
    ----------
    name : str
        ``healthy``, ``leak-abrupt`` or ``leak-incipient``.
    duration_s : float, optional
        Seconds (default 30).
    ct0, alpha, onset_s : float, optional
        Leak size, evolution rate, onset.
    profile : str
        Reference profile (:func:`fdtde.sim.references.make_reference`): ``sine`` (the paper's),
        ``multisine``, ``trapezoid``, ``pick-and-place`` or ``csv:FILE``.
    profile_seed : int
        Seed of a pick-and-place profile.

    Returns
    -------
    Scenario

    Raises
    ------
    UsageError
        Unknown name, a fault given to ``healthy``, or invalid numbers.
    """
    if name not in SCENARIOS:
        raise UsageError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
    fault = SCENARIOS[name]
    if name == "healthy" and ct0 not in (None, 0.0):
        raise UsageError("scenario 'healthy' has no fault; use leak-abrupt or leak-incipient with --ct0")
    changes = {k: v for k, v in (("ct0", ct0), ("alpha", alpha), ("onset_s", onset_s)) if v is not None}
    fault = replace(fault, **changes) if changes else fault
    duration_s = 30.0 if duration_s is None else duration_s
    return Scenario(
        name=name,
        fault=fault,
        duration_s=duration_s,
        reference=make_reference(profile, duration_s=duration_s, seed=profile_seed),
    )


def fault_scenario(
    specs: Sequence[FaultSpec], *, duration_s: float = 30.0, profile: str = "sine", profile_seed: int = 0
) -> Scenario:
    """A scenario with any faults of :mod:`fdtde.model.faults` (one or several at once).

    Parameters
    ----------
    specs : sequence of FaultSpec
        The faults; ``internal-leakage`` becomes the scenario's :class:`LeakageFault`.
    duration_s : float
        Length [s].
    profile : str
        Reference profile (:func:`make_scenario`).
    profile_seed : int
        Seed of a pick-and-place profile.

    Returns
    -------
    Scenario
    """
    from fdtde.model.faults import fault_array

    fault_array(specs)  # refuses a kind given twice
    leak = next((s for s in specs if s.name == "internal-leakage"), None)
    fault = (
        LeakageFault(onset_s=leak.onset_s, alpha=leak.alpha, ct0=leak.size)
        if leak is not None
        else LeakageFault(ct0=0.0)
    )
    others = tuple(s for s in specs if s.name != "internal-leakage")
    name = "+".join(s.name for s in specs) or "healthy"
    return Scenario(
        name=name,
        fault=fault,
        duration_s=duration_s,
        faults=others,
        reference=make_reference(profile, duration_s=duration_s, seed=profile_seed),
    )
