"""The controller interface shared by simulation and replay.

A controller is a small object holding validated gains and a compiled ``kernel``
with one fixed signature, so the batched simulator (and, later, the replay of a
log) can swap controllers by name::

    u = kernel(cs, g, p, psi1, psi2, psi3, dhat, pl, yd, yd1, yd2, yd3, tau)

``cs`` is the controller's state vector (updated in place), ``g`` its gains
vector, ``p`` the packed model parameters the controller assumes, ``ψ`` and δ̂
from :func:`fdtde.estimation.lumped_tde.residual_step`, ``pl`` the measured load
pressure, ``yd..yd3`` the reference and its first three derivatives, ``tau`` the
control period. The kernel returns the saturated command [V].
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable

import numpy as np


class Controller(ABC):
    """Base class: validated gains, a state size, a compiled kernel, provenance."""

    name: str = "controller"
    #: names of the state slots a simulator may record, by index
    state_names: tuple[str, ...] = ()

    @property
    def state_size(self) -> int:
        """Length of the per-run state vector."""
        return len(self.state_names)

    @abstractmethod
    def gains_vector(self) -> np.ndarray:
        """Gains packed for the kernel."""

    @abstractmethod
    def kernel(self) -> Callable[..., float]:
        """The compiled step function (see the module docstring)."""

    @abstractmethod
    def initial_state(self) -> np.ndarray:
        """State vector of one run at ``t = 0``."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Name and gains, written into every log's metadata."""
