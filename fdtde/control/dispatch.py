"""One compiled entry point to every controller kernel, chosen by ``kernel_id``.

The simulator and the replay call :func:`controller_step`; a new controller adds
its kernel here and its class to :data:`fdtde.control.CONTROLLERS`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from fdtde.control.bctde import bctde_kernel
from fdtde.control.ftc import ftc_kernel
from fdtde.control.pid import pid_kernel


@nb.njit(cache=True, error_model="numpy")
def controller_step(
    kernel_id: int,
    cs: np.ndarray,
    g: np.ndarray,
    p: np.ndarray,
    psi1: float,
    psi2: float,
    psi3: float,
    dhat: float,
    pl: float,
    yd: float,
    yd1: float,
    yd2: float,
    yd3: float,
    tau: float,
) -> float:
    """Run the kernel ``kernel_id`` (0 FTC, 1 PID, 2 BCTDE) for one control period.

    Parameters
    ----------
    kernel_id : int
        Which controller (``Controller.kernel_id``).
    cs : ndarray
        Controller state, updated in place.
    g : ndarray
        Gains vector (``Controller.gains_vector()``).
    p : ndarray
        Packed model parameters the controller assumes.
    psi1, psi2, psi3 : float
        Position, velocity and acceleration estimates ψ.
    dhat : float
        TDE residual δ̂ [m/s³].
    pl : float
        Load pressure [Pa].
    yd, yd1, yd2, yd3 : float
        Reference and its first three derivatives.
    tau : float
        Sample period [s].

    Returns
    -------
    float
        The valve command u [V], saturated.
    """
    if kernel_id == 0:
        return ftc_kernel(cs, g, p, psi1, psi2, psi3, dhat, pl, yd, yd1, yd2, yd3, tau)
    if kernel_id == 1:
        return pid_kernel(cs, g, p, psi1, psi2, psi3, dhat, pl, yd, yd1, yd2, yd3, tau)
    return bctde_kernel(cs, g, p, psi1, psi2, psi3, dhat, pl, yd, yd1, yd2, yd3, tau)
