"""The paper's detector: an alarm while ``|δ̂| > μ`` (eq. 23).

The paper writes ``Ω̂ > μ``; the leakage term ``g_a·f_a`` changes sign with
``P_L``, so the magnitude is compared.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fdtde.detect.base import Detector

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual


class ThresholdDetector(Detector):
    """Statistic ``z = |δ̂|``; with calibration's μ this is the paper's detector."""

    name = "threshold"

    def statistic(self, res: Residual) -> np.ndarray:
        """``|δ̂|`` of the record [m/s³]."""
        return np.abs(res.delta_hat)
