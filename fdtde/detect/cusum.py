"""A one-sided CUSUM on the magnitude of the TDE residual.

``g_k = max(0, g_{k−1} + |δ̂_k| − ν)``: it accumulates the excess of ``|δ̂|`` over a
reference level ``ν`` learned from healthy records (their ``quantile`` of ``|δ̂|``,
default the 0.9 quantile), so a small persistent rise, such as a leak's, builds up
where a fixed threshold on ``|δ̂|`` would need it to exceed the healthy peaks.
"""

from __future__ import annotations

from typing import Any
from collections.abc import Sequence

import numba as nb
import numpy as np

from fdtde.detect.base import Detector, Score
from fdtde.detect.records import HealthyRecords
from fdtde.estimation.residual import SETTLE_S, Residual
from fdtde._util.errors import UsageError


@nb.njit(cache=True, nogil=True)
def cusum(x: np.ndarray, nu: float, g0: float = 0.0) -> np.ndarray:
    """``g_k = max(0, g_{k−1} + x_k − ν)`` with ``g_{−1} = g0`` (0 at a record's start).

    Parameters
    ----------
    x : ndarray
        Input sequence.
    nu : float
        Reference level.
    g0 : float
        The statistic before ``x[0]``: the last value of the record's previous chunk.

    Returns
    -------
    ndarray
    """
    g = np.empty_like(x)
    acc = g0
    for k in range(x.shape[0]):
        acc = acc + x[k] - nu
        if acc < 0.0:
            acc = 0.0
        g[k] = acc
    return g


class CusumDetector(Detector):
    """CUSUM of ``|δ̂| − ν``.

    Parameters
    ----------
    quantile : float
        Healthy quantile of ``|δ̂|`` used as the reference ``ν`` by :meth:`fit`.
    nu : float, optional
        Reference level [m/s³], when known (skips fitting).
    """

    name = "cusum"
    resets_at = 0.0

    def __init__(self, *, quantile: float = 0.9, nu: float | None = None) -> None:
        if not 0.0 < quantile < 1.0:
            raise UsageError(f"cusum quantile must be in (0, 1), got {quantile}")
        self.quantile = float(quantile)
        self.nu = None if nu is None else float(nu)

    def fit(self, healthy: "Sequence[Residual] | HealthyRecords", *, settle_s: float = SETTLE_S) -> "CusumDetector":
        """Set ``ν`` to the healthy ``quantile`` of ``|δ̂|`` after ``settle_s``; returns ``self``.

        The records are residuals or :class:`~fdtde.detect.records.HealthyRecords`.
        """
        from fdtde.detect.records import healthy_quantile

        self.nu = healthy_quantile(healthy, lambda r, st: np.abs(r.delta_hat[r.time >= settle_s]), self.quantile)
        return self

    def statistic(self, res: Residual) -> np.ndarray:
        """The CUSUM ``g`` of ``|δ̂| − ν`` [m/s³·samples]."""
        return self.score(res).statistic

    def score_chunk(self, res: Residual, state: dict) -> Score:
        """The CUSUM of the next chunk of a record, continuing from ``state`` (:meth:`Detector.score_chunk`)."""
        if self.nu is None:
            raise UsageError("cusum detector used before fit()")
        g = cusum(np.ascontiguousarray(np.abs(res.delta_hat)), self.nu, state.get("g", 0.0))
        if g.size:
            state["g"] = float(g[-1])
        return Score(statistic=g)

    def params(self) -> dict[str, Any]:
        """``quantile`` and the fitted ``nu``."""
        return {"quantile": self.quantile, "nu": self.nu}
