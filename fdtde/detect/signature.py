"""CUSUM along the leak's signature: ``cusum-leak``, which a wider or offset residual does not drive.

``cusum-normalized`` accumulates ``|z| − ν`` with ``z = (δ̂ − m(x)) / s(x)``
(:mod:`fdtde.detect.operating_point`). ``|z|`` grows with *anything* that widens or shifts the
healthy residual, and a CUSUM turns a small persistent excess into a linear climb: measured on
a bench variant the calibration never saw (``datasets/presets/bench-variant.toml``; docs/detection.md,
"Why the CUSUM and leakage statistics drifted"), a day whose residual is 1.5–2.5× wider than the
calibration days' (a larger pressure-sensor bias, colder oil, a motion profile the calibration
lacked) has ``|z| > ν`` 38–75 % of the time instead of 7–14 % — a climb to 5.6e4 in 300 s and dozens
of false alarms per hour, with no leak.

An internal leak does not widen the residual: it *moves* it, in a known direction. Its flow
``C_t·√|P_L|·sign(P_L)`` enters δ with ``φ = −g_a·h_d·√|P_L|·sign(P_L)`` (eq. 7, Appendix A), so
it pushes ``z`` towards ``−sign(P_L)``, with a weight ``√|P_L|``. ``cusum-leak`` accumulates the
component of ``z`` along that direction,

``ζ = z · w / w_scale``,  ``w = −sign(P_L)·√(|P_L| / 10 MPa)``,  ``g_k = max(0, g_{k−1} + ζ_k − ν)``,

with ``w_scale`` the median of ``|w|`` and ``ν`` the healthy ``quantile`` of ``ζ`` on the calibration
records. A wider healthy residual only widens ``ζ`` around zero (no drift); a constant offset of
the day (a sensor bias) averages out wherever ``P_L`` changes sign. What it does not reject: on a
log whose ``P_L`` keeps one sign (a constant external load), an offset along ``−sign(P_L)`` is
indistinguishable from a leak (the bias/leak confusion of docs/bench-logs.md) and is accumulated
like one (the real rig, a loaded pump: 6 false alarms in 20 runs when a load level is held out).
Nor does it reject a change of viscous friction: in a move ``P_L`` follows the velocity, so oil
warmer than the calibration's reads partly as a leak (its sensitivity on the held-out variant).
Other faults are seen as far as they project on the leak's direction; naming them is the diagnosis
bank's job (docs/diagnosis.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.detect.normalized import NormalizedCusumDetector
from fdtde.detect.records import HealthyRecords
from fdtde.estimation.residual import Residual

#: load pressure scale of the leak direction's weight [Pa]
P_WEIGHT = 1e7


def leak_direction(p_l: np.ndarray) -> np.ndarray:
    """``w = −sign(P_L)·√(|P_L| / P_WEIGHT)``: where, and how strongly, a leak moves δ̂.

    Parameters
    ----------
    p_l : ndarray
        Load pressure [Pa].

    Returns
    -------
    ndarray
        Same shape, dimensionless.
    """
    return -np.sign(p_l) * np.sqrt(np.abs(p_l) / P_WEIGHT)


class LeakCusumDetector(NormalizedCusumDetector):
    """CUSUM of ``ζ − ν``, ``ζ`` the normalized residual along the leak's direction (module docstring).

    Parameters
    ----------
    smooth_s : float
        Causal moving average on ``δ̂ − m(x)`` [s].
    quantile : float
        Healthy quantile of ``ζ`` used as ``ν``.
    nu : float, optional
        Fitted reference level.
    w_scale : float, optional
        Fitted median of ``|w|`` (the leak direction's size) on the healthy records.
    model : dict, optional
        A fitted :class:`~fdtde.detect.operating_point.OperatingPointModel` (``to_dict``).
    """

    name = "cusum-leak"

    def __init__(
        self,
        *,
        smooth_s: float = 0.05,
        quantile: float = 0.9,
        nu: float | None = None,
        w_scale: float | None = None,
        model: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(smooth_s=smooth_s, quantile=quantile, nu=nu, model=model)
        if w_scale is not None and not w_scale > 0:
            raise UsageError(f"cusum-leak w_scale must be > 0, got {w_scale}")
        self.w_scale = None if w_scale is None else float(w_scale)

    def increments(self, res: Residual, state: dict | None = None) -> np.ndarray:
        """``ζ`` of one record (or the next chunk of one, with its ``state``).

        Parameters
        ----------
        res : Residual
            One residual record; it must carry the load pressure.
        state : dict, optional
            The record's state (:meth:`Detector.start`) when it comes in chunks.

        Returns
        -------
        ndarray, shape (T,)
        """
        if self.w_scale is None:
            raise UsageError("cusum-leak detector used before fit()")
        if res.p_l is None:
            raise UsageError("cusum-leak needs the load pressure: the log has no chamber pressures")
        return self.normalized(res, state) * (leak_direction(res.p_l) / self.w_scale)

    def _fit_more(self, healthy: HealthyRecords, settle_s: float) -> None:
        """``w_scale``: the median ``|w|`` of the healthy records (exact, however they are cut)."""
        from fdtde.detect.records import healthy_quantile

        def size(r: Residual, st: dict) -> np.ndarray:
            if r.p_l is None:
                raise UsageError("cusum-leak needs the load pressure: a healthy log has no chamber pressures")
            return np.abs(leak_direction(r.p_l[r.time >= settle_s]))

        scale = healthy_quantile(healthy, size, 0.5)
        if not scale > 0:
            raise UsageError("cusum-leak: the healthy records hold no load pressure to learn the leak direction from")
        self.w_scale = float(scale)

    def params(self) -> dict[str, Any]:
        """``smooth_s``, ``quantile``, the fitted ``nu``, ``w_scale`` and operating-point model."""
        return {**super().params(), "w_scale": self.w_scale}
