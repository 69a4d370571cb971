"""The controller interface shared by simulation and replay.

A controller is a small object holding validated gains and naming a compiled
kernel with one fixed signature, so the batched simulator (and the replay of a
log) swaps controllers by name::

    u = kernel(cs, g, p, psi1, psi2, psi3, dhat, pl, yd, yd1, yd2, yd3, tau)

``cs`` is the controller's state vector (updated in place), ``g`` its gains
vector, ``p`` the packed model parameters the controller assumes, ``ψ`` and δ̂
from :func:`fdtde.estimation.lumped_tde.residual_step`, ``pl`` the measured load
pressure, ``yd..yd3`` the reference and its first three derivatives, ``tau`` the
control period. The kernel returns the saturated command [V].

Kernels are reached through :func:`fdtde.control.dispatch.controller_step` by an
integer ``kernel_id`` rather than passed as function objects: Numba caches compiled
code only for the former, so every process would otherwise recompile the loop.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from fdtde._util.errors import UsageError


def check_positive(owner: str, obj: Any, names: tuple[str, ...]) -> None:
    """Raise :class:`UsageError` unless every named field of ``obj`` is finite and > 0.

    Parameters
    ----------
    owner : str
        Who the gains belong to, for the message.
    obj : object
        The gains dataclass.
    names : tuple of str
        Fields to check.
    """
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise UsageError(f"{owner} gain {name} must be a positive number, got {v!r}")


class Controller(ABC):
    """Base class: validated gains, a state size, a kernel id, provenance."""

    #: registry name (``pid``, ``bctde``, ``ftc``, ...)
    name: str = "controller"
    #: index of the kernel in :func:`fdtde.control.dispatch.controller_step`
    kernel_id: int = -1
    #: names of the state slots a simulator may record, by index
    state_names: tuple[str, ...] = ()
    #: the gains dataclass instance
    gains: Any = None

    @property
    def state_size(self) -> int:
        """Length of the per-run state vector."""
        return len(self.state_names)

    @abstractmethod
    def gains_vector(self) -> np.ndarray:
        """Gains packed for the kernel."""

    def initial_state(self) -> np.ndarray:
        """State vector of one run at ``t = 0`` (zeros unless a controller says otherwise)."""
        return np.zeros(self.state_size)

    def to_dict(self) -> dict[str, Any]:
        """Name and gains, written into every log's metadata."""
        return {"name": self.name, "gains": dataclasses.asdict(self.gains)}
