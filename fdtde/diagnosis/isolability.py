"""Which faults the logged sensors (y, P1, P2, u) can tell apart: structurally, and on a given log.

**Structural** (from the model's structure alone): each fault enters a set of the four residual
equations of :mod:`fdtde.diagnosis.equations` (its column of the fault signature matrix). A fault
entering none is not detectable; two faults with different sets are structurally isolable; two
with the same set can only be told apart by the *shape* of their signatures over time, which
depends on how the log excites the actuator.

**On a log**: the cosine between two faults' whitened signatures (the three equations stacked,
each divided by its healthy spread) says how alike they look on that log; above
:data:`ALIKE` they are not isolable there.

The Linköping Fault Diagnosis Toolbox (``faultdiagnosistoolbox``) computes the structural part for
any model by Dulmage–Mendelsohn decomposition; for these seven faults in three equations the
signature matrix *is* the structural model, so we write it down rather than depend on it (it also
analyses structure only, not the shape on a log; docs/diagnosis.md).
"""

from __future__ import annotations

from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.diagnosis.equations import EQUATIONS
from fdtde.model.faults import ALL

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.diagnosis.equations import EquationResiduals
    from fdtde.model.params import EhaParams

#: the fault signature matrix: equations each fault enters (docs/diagnosis.md)
FSM: dict[str, tuple[str, ...]] = {
    "internal-leakage": ("hydraulics",),
    "external-leakage": ("hydraulics", "chamber_rate", "chamber_level"),
    "valve-gain-loss": ("hydraulics",),
    "supply-pressure-drop": ("hydraulics", "chamber_rate", "chamber_level"),
    "friction-increase": ("mechanics",),
    "pressure-sensor-bias": ("mechanics", "hydraulics", "chamber_rate", "chamber_level"),
    "position-sensor-drift": ("mechanics", "hydraulics"),
}
#: on eq. (6) P1 + P2 is P_s by construction: there are no chamber equations
ALIKE = 0.99


def structural(two_chambers: bool = True) -> dict[str, Any]:
    """Fault signature matrix and pairwise structural isolability.

    Parameters
    ----------
    two_chambers : bool
        Chamber pressures are states (a bench); False for eq. (6), where ``P1 + P2 = P_s``.

    Returns
    -------
    dict
        ``matrix`` (fault → equations), ``pairs`` (``[a, b, verdict]``), ``equations``.
    """
    fsm = {f: tuple(e for e in eqs if two_chambers or not e.startswith("chamber")) for f, eqs in FSM.items()}
    pairs = []
    for a, b in combinations(ALL, 2):
        sa, sb = set(fsm[a]), set(fsm[b])
        verdict = "isolable" if sa != sb else "only by signature shape"
        pairs.append([a, b, verdict])
    return {"equations": list(EQUATIONS), "matrix": {f: list(v) for f, v in fsm.items()}, "pairs": pairs}


def on_log(res: EquationResiduals, plant: EhaParams, base: slice, win: slice) -> list[list[Any]]:
    """Cosine of each pair's whitened size signatures over ``win`` of a log.

    Parameters
    ----------
    res : EquationResiduals
        :func:`~fdtde.diagnosis.equations.residual_equations` of the log.
    plant : EhaParams
        The model.
    base, win : slice
        Healthy segment (for the spreads) and the window judged.

    Returns
    -------
    list of [str, str, float, str]
        ``[a, b, |cos|, "isolable" | "not isolable on this log"]``.
    """
    from fdtde.diagnosis.signatures import signatures

    sig = signatures(res, plant)
    sd = np.array([float(np.std(res.r[base, j])) or 1.0 for j in range(len(EQUATIONS))])
    vec = {f: (s[win, :, 0] / sd).ravel() for f, s in sig.items()}
    out = []
    for a, b in combinations(ALL, 2):
        va, vb = vec[a], vec[b]
        na, nb = float(np.linalg.norm(va)), float(np.linalg.norm(vb))
        c = abs(float(va @ vb)) / (na * nb) if na > 0 and nb > 0 else 0.0
        out.append([a, b, c, "not isolable on this log" if c > ALIKE else "isolable"])
    return out
