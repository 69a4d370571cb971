"""The paper's fault-tolerant controller: FBL + adaptive integral sliding mode + TDE.

Eq. (24)-(38):

* errors ``e_i = ψ_id − ψ_i`` (24), integral sliding surface
  ``s = k0∫e1 + k1·e1 + k2·e2 + e3`` (26) with pole-placement gains
  ``k0 = ϖ³, k1 = 3ϖ², k2 = 3ϖ`` (27)-(28);
* ``v* = ⃛y_d + k0·e1 + k1·e2 + k2·e3 + k_s·s + η̂·sat(s/ε) − δ̂`` (30)-(32), (37);
* adaptive gain ``η̂̇ = |s|/Γ`` outside the dead zone ``|s| > ε_d`` (33), (38),
  integrated by forward Euler at the control period;
* ``u = (v* − L_φ³ξ) / L_φL_φ²ξ`` (34), saturated at ``±u_max``.

Eq. (33) is written ``Γ⁻¹|s|`` in the paper and used with ``Γ = 80``; the
defaults here follow it. ``ε`` and ``ε_d`` are not given in the paper. The defaults
``ε = 0.5``, ``ε_d = 0.25`` m/s² sit above the healthy sliding variable (99th
percentile of ``|s|`` about 0.2 m/s² with the default estimator, paper preset),
so that the gain adapts to faults and start-up transients, not to sensor noise
(tests/test_ftc.py). The integral of ``e1`` is frozen
while the command is saturated and the error would drive it further (conditional
integration anti-windup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from fdtde.control.base import Controller, check_positive
from fdtde._util.errors import UsageError
from fdtde.estimation.fbl import invert
from fdtde.model.params import I_UMAX

G_K0, G_K1, G_K2, G_KS, G_GAMMA, G_EPS, G_EPSD, G_ETA0, G_TDE, G_ADAPT, G_LPF = range(11)
C_INT, C_ETA, C_S, C_DF = range(4)


@nb.njit(cache=True, error_model="numpy")
def ftc_kernel(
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
    """One control period of the FTC (eq. 24-38); see the module docstring.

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
    e1 = yd - psi1
    e2 = yd1 - psi2
    e3 = yd2 - psi3
    integral = cs[C_INT] + e1 * tau
    s = g[G_K0] * integral + g[G_K1] * e1 + g[G_K2] * e2 + e3
    eta = cs[C_ETA]
    if g[G_ADAPT] != 0.0 and abs(s) > g[G_EPSD]:
        eta += tau * abs(s) / g[G_GAMMA]
    sat = s / g[G_EPS]
    if sat > 1.0:
        sat = 1.0
    elif sat < -1.0:
        sat = -1.0
    dh = dhat
    if g[G_LPF] > 0.0:  # optional first-order low-pass of the TDE compensation
        dh = cs[C_DF] + (1.0 - math.exp(-2.0 * math.pi * g[G_LPF] * tau)) * (dhat - cs[C_DF])
        cs[C_DF] = dh
    v_star = yd3 + g[G_K0] * e1 + g[G_K1] * e2 + g[G_K2] * e3 + g[G_KS] * s + eta * sat - g[G_TDE] * dh
    u = invert(v_star, psi2, pl, p)
    umax = p[I_UMAX]
    saturated = False
    if u > umax:
        u = umax
        saturated = e1 > 0.0
    elif u < -umax:
        u = -umax
        saturated = e1 < 0.0
    if not saturated:
        cs[C_INT] = integral
    cs[C_ETA] = eta
    cs[C_S] = s
    return u


@dataclass(frozen=True)
class FtcGains:
    """Gains of the proposed FTC (defaults: the paper's Section IV).

    Attributes
    ----------
    varpi : float
        Triple pole ``ϖ`` of (27) [1/s].
    k_s : float
        Reaching gain ``k_s`` of ``v_z = k_s·s``.
    gamma : float
        Adaptation parameter ``Γ`` of (33).
    epsilon : float
        Boundary layer ``ε`` of (37) [m/s²].
    epsilon_d : float
        Dead zone ``ε_d`` of (38) [m/s²].
    eta0 : float
        Initial adaptive gain ``η̂(0)`` [m/s³].
    dhat_lowpass_hz : float
        Cut-off of a first-order low-pass on the TDE compensation ``v_ide`` [Hz]; 0 (the paper's)
        applies δ̂ unfiltered. Not in the paper: benches with a command delay or a damping the
        model lacks need it (docs/model.md).
    """

    varpi: float = 40.0
    k_s: float = 5.5
    gamma: float = 80.0
    epsilon: float = 0.5
    epsilon_d: float = 0.25
    eta0: float = 0.0
    dhat_lowpass_hz: float = 0.0

    def __post_init__(self) -> None:
        check_positive("FTC", self, ("varpi", "k_s", "gamma", "epsilon", "epsilon_d"))
        if not (math.isfinite(self.eta0) and self.eta0 >= 0):
            raise UsageError(f"FTC gain eta0 must be >= 0, got {self.eta0}")
        if not (math.isfinite(self.dhat_lowpass_hz) and self.dhat_lowpass_hz >= 0):
            raise UsageError(f"FTC dhat_lowpass_hz must be >= 0, got {self.dhat_lowpass_hz}")


class Ftc(Controller):
    """The proposed FTC of eq. (24)-(38), and its two ablations.

    Parameters
    ----------
    gains : FtcGains
        Validated gains; defaults are the paper's.
    use_tde : bool
        False drops the TDE compensation ``v_ide = −δ̂`` (ablation ``ftc-notde``).
    adaptive : bool
        False holds ``η̂ = eta0`` fixed instead of adapting it (ablation ``ftc-fixed``).
    """

    name = "ftc"
    kernel_id = 0
    state_names = ("integral_e1", "eta_hat", "s", "dhat_f")

    def __init__(self, *, gains: FtcGains | None = None, use_tde: bool = True, adaptive: bool = True) -> None:
        self.gains = gains or FtcGains()
        self.use_tde = bool(use_tde)
        self.adaptive = bool(adaptive)
        if not (self.use_tde and self.adaptive):
            self.name = "ftc" + ("" if self.use_tde else "-notde") + ("" if self.adaptive else "-fixed")

    def gains_vector(self) -> np.ndarray:
        g = self.gains
        w = g.varpi
        v = np.empty(11)
        v[G_K0], v[G_K1], v[G_K2] = w**3, 3 * w**2, 3 * w
        v[G_KS], v[G_GAMMA], v[G_EPS], v[G_EPSD], v[G_ETA0] = (g.k_s, g.gamma, g.epsilon, g.epsilon_d, g.eta0)
        v[G_TDE] = 1.0 if self.use_tde else 0.0
        v[G_ADAPT] = 1.0 if self.adaptive else 0.0
        v[G_LPF] = g.dhat_lowpass_hz
        return v

    def initial_state(self) -> np.ndarray:
        cs = np.zeros(self.state_size)
        cs[C_ETA] = self.gains.eta0
        return cs

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        w = self.gains.varpi
        d["gains"].update(k0=w**3, k1=3 * w**2, k2=3 * w)
        d.update(use_tde=self.use_tde, adaptive=self.adaptive)
        return d
