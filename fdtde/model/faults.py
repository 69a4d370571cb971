"""The EHA's common faults beyond the internal leak, for both plants (docs/model.md, "Faults").

Each fault appears at ``T_m`` and grows with the paper's profile ``1 − e^{−α(t − T_m)}`` to its
size (eq. 4 for the internal leak, which stays :class:`~fdtde.model.fault.LeakageFault`):

=========================  ======================================  ==============================
name                       what it changes                         size (unit)
=========================  ======================================  ==============================
``internal-leakage``       ``C_t·√|P_L|`` across the piston        ``C_t0`` [m³/(s·Pa½)]
``external-leakage``       ``C_e·√(P1 − P_t)`` out of chamber 1    ``C_e`` [m³/(s·Pa½)]
``valve-gain-loss``        the valve's flow gain × (1 − f)         ``f`` [1] (fraction lost)
``supply-pressure-drop``   ``P_s`` × (1 − f)                       ``f`` [1] (fraction lost)
``friction-increase``      viscous and Coulomb friction × k         ``k`` [1] (factor, > 1)
``pressure-sensor-bias``   the P1 reading + b                      ``b`` [Pa]
``position-sensor-drift``  the y reading + r·∫profile dt           ``r`` [m/s]
=========================  ======================================  ==============================

On eq. (6), whose state is ``P_L`` alone, chamber 1 is ``P1 = (P_s + P_L)/2`` and its volume half
the total, so an external leak adds ``−(h_d/2)·C_e·√P1`` to ``Ṗ_L``; friction scales ``g_b``,
``k_f`` and ``f_c``. On the bench plant each acts on its own physical term
(:mod:`fdtde.model.bench`). The compiled loops read a ``(K, 3)`` array per run, row ``k`` the
``[onset, α, size]`` of :data:`KINDS` ``[k]`` (size 0: absent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

import numba as nb
import numpy as np

from fdtde._util.errors import UsageError
from fdtde.model.params import I_FC, I_GB, I_HA, I_HD, I_KF, I_PS

#: the faults the loops inject beside the internal leak, in their array order
KINDS = (
    "external-leakage",
    "valve-gain-loss",
    "supply-pressure-drop",
    "friction-increase",
    "pressure-sensor-bias",
    "position-sensor-drift",
)
K_EXT, K_GAIN, K_SUPPLY, K_FRICTION, K_PBIAS, K_YDRIFT = range(len(KINDS))
ALL = ("internal-leakage",) + KINDS
UNITS = {
    "internal-leakage": "m^3/(s Pa^0.5)",
    "external-leakage": "m^3/(s Pa^0.5)",
    "valve-gain-loss": "1",
    "supply-pressure-drop": "1",
    "friction-increase": "1",
    "pressure-sensor-bias": "Pa",
    "position-sensor-drift": "m/s",
}
#: (least, largest) physical size of each fault
BOUNDS = {
    "internal-leakage": (0.0, 1e-6),
    "external-leakage": (0.0, 1e-6),
    "valve-gain-loss": (0.0, 0.9),
    "supply-pressure-drop": (0.0, 0.9),
    "friction-increase": (1.0, 20.0),
    "pressure-sensor-bias": (-5e6, 5e6),
    "position-sensor-drift": (-1e-3, 1e-3),
}


@dataclass(frozen=True)
class FaultSpec:
    """One fault: which, how big, how fast, from when.

    Parameters
    ----------
    name : str
        One of :data:`ALL`.
    size : float
        Final size in the unit of :data:`UNITS`.
    alpha : float
        Evolution rate α [1/s] of ``1 − e^{−α(t − T_m)}``.
    onset_s : float
        Onset ``T_m`` [s]; negative: the fault was there before the log began.
    """

    name: str
    size: float
    alpha: float = 8.0
    onset_s: float = 6.0

    def __post_init__(self) -> None:
        if self.name not in ALL:
            raise UsageError(f"unknown fault {self.name!r} (known: {', '.join(ALL)})")
        lo, hi = BOUNDS[self.name]
        if not (math.isfinite(self.size) and lo <= self.size <= hi):
            raise UsageError(f"{self.name} size must be in [{lo:g}, {hi:g}] {UNITS[self.name]}, got {self.size}")
        if not (self.alpha > 0 and math.isfinite(self.alpha)):
            raise UsageError(f"fault alpha must be positive, got {self.alpha}")
        if not math.isfinite(self.onset_s) or (self.name == "internal-leakage" and self.onset_s < 0):
            raise UsageError(f"fault onset must be a finite time [s] (>= 0 for internal-leakage), got {self.onset_s}")

    @property
    def neutral(self) -> float:
        """The size meaning "no fault" (1 for a friction factor, else 0)."""
        return 1.0 if self.name == "friction-increase" else 0.0

    def to_dict(self) -> dict[str, float | str]:
        """Ground truth for a log's metadata."""
        return {
            "fault": self.name,
            "size": self.size,
            "unit": UNITS[self.name],
            "alpha": self.alpha,
            "onset_s": self.onset_s,
        }


def fault_array(specs: Sequence[FaultSpec]) -> np.ndarray:
    """The ``(K, 3)`` array of :data:`KINDS` the loops read (the internal leak is not in it).

    Parameters
    ----------
    specs : sequence of FaultSpec
        Faults, at most one of each kind.

    Returns
    -------
    ndarray, shape (len(KINDS), 3)
        ``[onset, α, size − neutral]`` per kind; zeros where absent.

    Raises
    ------
    UsageError
        A kind given twice.
    """
    out = np.zeros((len(KINDS), 3))
    out[:, 1] = 1.0
    seen = set()
    for s in specs:
        if s.name in seen:
            raise UsageError(f"fault {s.name} given twice")
        seen.add(s.name)
        if s.name == "internal-leakage":
            continue
        out[KINDS.index(s.name)] = [s.onset_s, s.alpha, s.size - s.neutral]
    return out


@nb.njit(cache=True, inline="always")
def level(t: float, f: np.ndarray, k: int) -> float:
    """Size of fault ``k`` at ``t`` beyond its neutral value: ``size·(1 − e^{−α(t − T_m)})``.

    Parameters
    ----------
    t : float
        Time [s].
    f : ndarray, shape (K, 3)
        :func:`fault_array`.
    k : int
        Kind index.

    Returns
    -------
    float
    """
    size = f[k, 2]
    if size == 0.0 or t < f[k, 0]:
        return 0.0
    return -math.expm1(-f[k, 1] * (t - f[k, 0])) * size


@nb.njit(cache=True, inline="always")
def drift_offset(t: float, f: np.ndarray) -> float:
    """Offset of the position reading at ``t``: the drift rate integrated over its profile [m].

    Parameters
    ----------
    t : float
        Time [s].
    f : ndarray, shape (K, 3)
        :func:`fault_array`.

    Returns
    -------
    float
    """
    rate = f[K_YDRIFT, 2]
    if rate == 0.0 or t < f[K_YDRIFT, 0]:
        return 0.0
    a = f[K_YDRIFT, 1]
    s = t - f[K_YDRIFT, 0]
    return rate * (s + math.expm1(-a * s) / a)


@nb.njit(cache=True)
def any_active(f: np.ndarray) -> bool:
    """True when a ``(K, 3)`` array from :func:`fault_array` holds a fault.

    Parameters
    ----------
    f : ndarray, shape (K, 3)
        One run's faults.

    Returns
    -------
    bool
    """
    for k in range(f.shape[0]):
        if f[k, 2] != 0.0:
            return True
    return False


@nb.njit(cache=True, inline="always")
def apply_eq6(p: np.ndarray, p0: np.ndarray, f: np.ndarray, t: float) -> float:
    """Set the faulty parameters of eq. (6) at ``t`` in ``p`` from the healthy ``p0``.

    Parameters
    ----------
    p : ndarray
        Packed parameters of the run, updated in place (valve gain, supply, friction).
    p0 : ndarray
        The healthy packed parameters.
    f : ndarray, shape (K, 3)
        :func:`fault_array`.
    t : float
        Time [s].

    Returns
    -------
    float
        The external leak coefficient ``C_e(t)``.
    """
    p[I_HA] = p0[I_HA] * (1.0 - level(t, f, K_GAIN))
    p[I_PS] = p0[I_PS] * (1.0 - level(t, f, K_SUPPLY))
    fr = 1.0 + level(t, f, K_FRICTION)
    p[I_GB] = p0[I_GB] * fr
    p[I_KF] = p0[I_KF] * fr
    p[I_FC] = p0[I_FC] * fr
    return level(t, f, K_EXT)


@nb.njit(cache=True, inline="always")
def external_leak_rate(x3: float, ce: float, p: np.ndarray) -> float:
    """``Ṗ_L`` of an external leak out of chamber 1 on eq. (6): ``−(h_d/2)·C_e·√P1``, ``P1 = (P_s + P_L)/2``.

    Parameters
    ----------
    x3 : float
        Load pressure [Pa].
    ce : float
        External leak coefficient [m³/(s·Pa½)].
    p : ndarray
        Packed parameters.

    Returns
    -------
    float
        [Pa/s]
    """
    if ce == 0.0:
        return 0.0
    p1 = 0.5 * (p[I_PS] + x3)
    return -0.5 * p[I_HD] * ce * math.sqrt(p1 if p1 > 0.0 else 0.0)
