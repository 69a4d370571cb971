"""PID controller of Appendix B, eq. (40): ``u = K_p·e + K_d·ė + K_i·∫e``.

``e = y_d − ψ1`` in metres, ``ė = ẏ_d − ψ2`` from the SOED, so the gains are in
V/m, V·s/m and V/(m·s). Anti-windup: conditional integration (clamping): the
integral is frozen while the command is saturated at ``±u_max`` and the error
would drive it further into saturation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from fdtde._util.errors import UsageError
from fdtde.control.base import Controller, check_positive
from fdtde.model.params import I_UMAX

G_KP, G_KI, G_KD = range(3)
C_INT = 0


@nb.njit(cache=True, error_model="numpy")
def pid_kernel(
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
    """One control period of the PID (eq. 40).

    Parameters
    ----------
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
    e = yd - psi1
    integral = cs[C_INT] + e * tau
    u = g[G_KP] * e + g[G_KD] * (yd1 - psi2) + g[G_KI] * integral
    umax = p[I_UMAX]
    if u > umax:
        u = umax
        if e < 0.0:
            cs[C_INT] = integral
    elif u < -umax:
        u = -umax
        if e > 0.0:
            cs[C_INT] = integral
    else:
        cs[C_INT] = integral
    return u


@dataclass(frozen=True)
class PidGains:
    """PID gains (defaults: the paper's Ziegler-Nichols tuning, Section IV).

    Attributes
    ----------
    kp : float
        Proportional gain [V/m].
    ki : float
        Integral gain [V/(m·s)].
    kd : float
        Derivative gain [V·s/m].
    """

    kp: float = 120.0
    ki: float = 20.0
    kd: float = 0.001

    def __post_init__(self) -> None:
        check_positive("PID", self, ("kp",))
        for name in ("ki", "kd"):  # 0 is a P (or PI, PD) controller, e.g. a rig's proportional position loop
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v >= 0 and v < float("inf")):
                raise UsageError(f"PID gain {name} must be a number >= 0, got {v!r}")


class Pid(Controller):
    """The paper's PID comparison controller (eq. 40).

    Parameters
    ----------
    gains : PidGains, optional
        Defaults are the paper's.
    """

    name = "pid"
    kernel_id = 1
    state_names = ("integral_e1",)

    def __init__(self, *, gains: PidGains | None = None) -> None:
        self.gains = gains or PidGains()

    def gains_vector(self) -> np.ndarray:
        g = self.gains
        return np.array([g.kp, g.ki, g.kd], dtype=float)
