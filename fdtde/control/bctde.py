"""Backstepping control with its own time-delay estimation (BCTDE), Appendix B, eq. (41)-(42).

TDE (41) of the two lumped terms, from the delayed known dynamics::

    d̂1_k = ψ3_{k−1} − (g_a·P_{L,k−1} − g_b·ψ2_{k−1})
    d̂2_k = (P_{L,k} − P_{L,k−1})/τ − (−h_b·P_{L,k−1} − h_c·ψ2_{k−1} + h_a·√(P_s − P_{L,k−1}·sign u_{k−1})·u_{k−1})

Backstepping (42) with ``e1 = x1 − y_d``, ``x2d = ẏ_d − k_b1·e1``, ``e2 = x2 − x2d``,
``x3d = (ẋ2d + g_b·x2 − d̂1 − k_b2·e2 − e1)/g_a``, ``e3 = x3 − x3d`` and
``u = (ẋ3d + h_b·x3 + h_c·x2 − d̂2 − k_b3·e3 − g_a·e2) / (h_a·√(P_s − x3·sign u))``.

Three departures from the printed (42), each a sign or symbol slip that the
Lyapunov design ``V = Σ e_i²/2`` fixes: ``+g_b·x2`` in ``x3d`` (the paper prints
``−``), ``h_b·x3 + h_c·x2`` in ``u`` (printed ``h_b·x2``), and the cross term
``−g_a·e2`` (printed ``−e2``; ``ė2`` contains ``g_a·e3``). ``ẋ3d`` is the backward
difference of ``x3d`` over one period (zero on the first sample); ``x2 = ψ2`` from
the SOED and ``ẋ2(t − t_d) = ψ3_{k−1}``, the estimator's acceleration: a difference
``(ψ2_k − ψ2_{k−1})/τ`` there differentiates the quantized position once more and,
through ``ẋ3d``, again, which made the command chatter at 7 V RMS (measured).
The command saturates at ``±u_max``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from fdtde.control.base import Controller, check_positive
from fdtde.estimation.fbl import valve_gain
from fdtde.model.params import I_GA, I_GB, I_HB, I_HC, I_UMAX

G_KB1, G_KB2, G_KB3, G_TDE = range(4)
C_D1, C_D2, C_X3D, C_PSI2, C_PL, C_U, C_STARTED, C_PSI3 = range(8)


@nb.njit(cache=True, error_model="numpy")
def bctde_kernel(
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
    """One control period of the BCTDE (eq. 41-42).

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
    ga = p[I_GA]
    gb = p[I_GB]
    started = cs[C_STARTED] != 0.0
    if started:
        x2p = cs[C_PSI2]
        x3p = cs[C_PL]
        up = cs[C_U]
        us = 1.0 if up > 0.0 else (-1.0 if up < 0.0 else 0.0)
        d1 = cs[C_PSI3] - (ga * x3p - gb * x2p)
        d2 = (pl - x3p) / tau - (-p[I_HB] * x3p - p[I_HC] * x2p + valve_gain(x3p, us, p) * up)
    else:
        d1 = 0.0
        d2 = 0.0
    cs[C_D1] = d1
    cs[C_D2] = d2
    if g[G_TDE] == 0.0:  # ablation: estimate, but do not compensate
        d1 = 0.0
        d2 = 0.0
    kb1 = g[G_KB1]
    e1 = psi1 - yd
    de1 = psi2 - yd1
    x2d = yd1 - kb1 * e1
    dx2d = yd2 - kb1 * de1
    e2 = psi2 - x2d
    x3d = (dx2d + gb * psi2 - d1 - g[G_KB2] * e2 - e1) / ga
    dx3d = (x3d - cs[C_X3D]) / tau if started else 0.0
    e3 = pl - x3d
    num = dx3d + p[I_HB] * pl + p[I_HC] * psi2 - d2 - g[G_KB3] * e3 - ga * e2
    us = 1.0 if num > 0.0 else (-1.0 if num < 0.0 else 0.0)
    u = num / valve_gain(pl, us, p)
    umax = p[I_UMAX]
    if u > umax:
        u = umax
    elif u < -umax:
        u = -umax
    cs[C_X3D] = x3d
    cs[C_PSI2] = psi2
    cs[C_PSI3] = psi3
    cs[C_PL] = pl
    cs[C_U] = u
    cs[C_STARTED] = 1.0
    return u


@dataclass(frozen=True)
class BctdeGains:
    """Backstepping gains (defaults: the paper's, Section IV).

    Attributes
    ----------
    kb1, kb2, kb3 : float
        Gains of the three backstepping steps [1/s].
    """

    kb1: float = 15.0
    kb2: float = 100.0
    kb3: float = 20.0

    def __post_init__(self) -> None:
        check_positive("BCTDE", self, ("kb1", "kb2", "kb3"))


class Bctde(Controller):
    """Backstepping + TDE comparison controller (eq. 41-42).

    Parameters
    ----------
    gains : BctdeGains, optional
        Defaults are the paper's.
    use_tde : bool
        False gives the ablation without the TDE compensation (``d̂1 = d̂2 = 0`` in the law).
    """

    name = "bctde"
    kernel_id = 2
    state_names = ("d1_hat", "d2_hat", "x3d", "prev_psi2", "prev_pl", "prev_u", "started", "prev_psi3")

    def __init__(self, *, gains: BctdeGains | None = None, use_tde: bool = True) -> None:
        self.gains = gains or BctdeGains()
        self.use_tde = bool(use_tde)
        if not self.use_tde:
            self.name = "bctde-notde"

    def gains_vector(self) -> np.ndarray:
        g = self.gains
        return np.array([g.kb1, g.kb2, g.kb3, 1.0 if self.use_tde else 0.0], dtype=float)

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["use_tde"] = self.use_tde
        return d
