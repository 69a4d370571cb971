"""Threshold and CUSUM detectors on the operating-point-normalized residual.

Both learn :class:`~fdtde.detect.operating_point.OperatingPointModel` from the healthy records at
calibration and work on ``z = (δ̂ − m(x)) / s(x)`` instead of ``δ̂``: ``threshold-normalized``
alarms while ``|z| > μ`` (an adaptive threshold ``|δ̂ − m(x)| > μ·s(x)`` in the residual's own
units), ``cusum-normalized`` accumulates ``|z| − ν``. The paper's ``threshold`` and the plain
``cusum`` are unchanged beside them.
"""

from __future__ import annotations

from typing import Any
from collections.abc import Sequence

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.detect.base import Detector, Score
from fdtde.detect.cusum import cusum
from fdtde.detect.operating_point import OperatingPointModel, moving_state
from fdtde.detect.records import HealthyRecords
from fdtde.estimation.residual import SETTLE_S, Residual


class NormalizingDetector(Detector):
    """Base of the detectors on the operating-point-normalized residual ``z`` (module docstring).

    Parameters
    ----------
    smooth_s : float
        Causal moving average on ``δ̂ − m(x)`` [s].
    model : dict, optional
        A fitted :class:`OperatingPointModel` (``to_dict``), as a calibration file records it.
    """

    def __init__(self, *, smooth_s: float = 0.05, model: dict[str, Any] | None = None) -> None:
        if not smooth_s >= 0:
            raise UsageError(f"{self.name}: smooth_s must be >= 0, got {smooth_s}")
        self.smooth_s = float(smooth_s)
        self.model = None if model is None else OperatingPointModel.from_dict(model)

    def _fit_model(self, healthy: "Sequence[Residual] | HealthyRecords", settle_s: float) -> None:
        self.model = OperatingPointModel.fit(healthy, smooth_s=self.smooth_s, settle_s=settle_s)

    def normalized(self, res: Residual, state: dict | None = None) -> np.ndarray:
        """``z`` of one record (see :mod:`fdtde.detect.operating_point`).

        Parameters
        ----------
        res : Residual
            One residual record, or the next chunk of one.
        state : dict, optional
            The record's state (:meth:`Detector.start`) when it comes in chunks.

        Returns
        -------
        ndarray, shape (T,)
        """
        if self.model is None:
            raise UsageError(f"{self.name} detector used before fit()")
        if state is None:
            return self.model.normalize(res)
        if "ma" not in state:
            state["ma"] = moving_state(self.model.window(res, self.model.smooth_s))
        return self.model.normalize(res, state["ma"])

    def params(self) -> dict[str, Any]:
        """``smooth_s`` and the fitted operating-point model."""
        return {"smooth_s": self.smooth_s, "model": None if self.model is None else self.model.to_dict()}


class NormalizedThresholdDetector(NormalizingDetector):
    """Statistic ``|z|``: the paper's threshold test on the operating-point-normalized residual.

    Parameters
    ----------
    smooth_s : float
        Causal moving average on ``δ̂ − m(x)`` [s].
    model : dict, optional
        A fitted :class:`OperatingPointModel` (``to_dict``), as a calibration file records it.
    """

    name = "threshold-normalized"

    def fit(
        self, healthy: "Sequence[Residual] | HealthyRecords", *, settle_s: float = SETTLE_S
    ) -> "NormalizedThresholdDetector":
        """Learn ``m(x)`` and ``s(x)`` from healthy records; returns ``self``."""
        self._fit_model(healthy, settle_s)
        return self

    def statistic(self, res: Residual) -> np.ndarray:
        """``|z|`` (dimensionless: healthy spreads at that operating point)."""
        return self.score(res).statistic

    def score_chunk(self, res: Residual, state: dict) -> Score:
        """``|z|`` of the next chunk of a record (:meth:`Detector.score_chunk`)."""
        return Score(statistic=np.abs(self.normalized(res, state)))


class NormalizedCusumDetector(NormalizingDetector):
    """CUSUM of ``|z| − ν`` with ``ν`` the healthy ``quantile`` of ``|z|``.

    Parameters
    ----------
    smooth_s : float
        Causal moving average on ``δ̂ − m(x)`` [s].
    quantile : float
        Healthy quantile of ``|z|`` used as ``ν``.
    nu : float, optional
        Fitted reference level.
    model : dict, optional
        A fitted :class:`OperatingPointModel` (``to_dict``).
    """

    name = "cusum-normalized"
    resets_at = 0.0

    def __init__(
        self,
        *,
        smooth_s: float = 0.05,
        quantile: float = 0.9,
        nu: float | None = None,
        model: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(smooth_s=smooth_s, model=model)
        if not 0.0 < quantile < 1.0:
            raise UsageError(f"{self.name} quantile must be in (0, 1), got {quantile}")
        self.quantile = float(quantile)
        self.nu = None if nu is None else float(nu)

    def increments(self, res: Residual, state: dict | None = None) -> np.ndarray:
        """What the CUSUM accumulates before ``ν`` is taken off: ``|z|`` (a subclass may say otherwise).

        Parameters
        ----------
        res : Residual
            One residual record, or the next chunk of one.
        state : dict, optional
            The record's state (:meth:`Detector.start`) when it comes in chunks.

        Returns
        -------
        ndarray, shape (T,)
        """
        return np.abs(self.normalized(res, state))

    def _fit_more(self, healthy: HealthyRecords, settle_s: float) -> None:
        """What a subclass learns after ``m(x)``, ``s(x)`` and before ``ν`` (nothing here)."""

    def fit(
        self, healthy: "Sequence[Residual] | HealthyRecords", *, settle_s: float = SETTLE_S
    ) -> "NormalizedCusumDetector":
        """Learn ``m(x)``, ``s(x)`` and ``ν`` from healthy records; returns ``self``."""
        from fdtde.detect.records import healthy_quantile

        h = HealthyRecords.of(healthy)
        self._fit_model(h, settle_s)
        self._fit_more(h, settle_s)
        self.nu = healthy_quantile(h, lambda r, st: self.increments(r, st)[r.time >= settle_s], self.quantile)
        return self

    def statistic(self, res: Residual) -> np.ndarray:
        """The CUSUM of the increments less ``ν``."""
        return self.score(res).statistic

    def score_chunk(self, res: Residual, state: dict) -> Score:
        """The CUSUM of the next chunk of a record (:meth:`Detector.score_chunk`)."""
        if self.nu is None:
            raise UsageError(f"{self.name} detector used before fit()")
        g = cusum(np.ascontiguousarray(self.increments(res, state)), self.nu, state.get("g", 0.0))
        if g.size:
            state["g"] = float(g[-1])
        return Score(statistic=g)

    def params(self) -> dict[str, Any]:
        """``smooth_s``, ``quantile``, the fitted ``nu`` and operating-point model."""
        return {**super().params(), "quantile": self.quantile, "nu": self.nu}
