"""Which fault an alarm is, and how big: equation residuals, fault signatures, the bank and its scan.

Three residual equations of a log (:mod:`fdtde.diagnosis.equations`: mechanics, hydraulics,
chamber rate), the signature each fault leaves in them (:mod:`fdtde.diagnosis.signatures`), the
bank of signature regressions that names and sizes a fault (:mod:`fdtde.diagnosis.bank`, on the
whitened equations of :mod:`fdtde.diagnosis.whitening`), its own change detection
(:mod:`fdtde.diagnosis.bank_scan`), which faults the sensors can tell apart
(:mod:`fdtde.diagnosis.isolability`) and the joint fit with a separation experiment's log
(:mod:`fdtde.diagnosis.separation`).
"""

from __future__ import annotations

from fdtde.diagnosis.bank import diagnose
from fdtde.diagnosis.result import Diagnosis
from fdtde.diagnosis.equations import EQUATIONS, EquationResiduals, equation_residuals
from fdtde.diagnosis.signatures import signatures

__all__ = ["EQUATIONS", "Diagnosis", "EquationResiduals", "diagnose", "equation_residuals", "signatures"]
