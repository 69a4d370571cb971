"""A separation experiment's log fitted together with the log whose alarm the bank could not isolate.

When two hypotheses explain a log's change alike (``Diagnosis.indistinguishable``), a second log of
the same bench, recorded after the alarm on an experiment that moves it differently
(:mod:`fdtde.experiments.separation`, ``fdtde excite --separate A,B``), may tell them apart: a fault
has one size, and its signature's shape differs between the two motions by a different amount for
each hypothesis. :func:`joint_candidates` whitens the separation log by the *first* log's healthy
segment (same bench, same day: its nuisance regression and spreads), keeps the samples where the
model applies (moving, the valve in range, after the loop's start), and fits every hypothesis with
one size to the first log's window and the separation log together.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.detect.conditions import V_HOLD
from fdtde.diagnosis.whitening import apply_whitening, fit_whitened, judged, whitening
from fdtde.diagnosis.settings import DEFAULT, DiagnosisSettings
from fdtde.diagnosis.signatures import signatures

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.diagnosis.equations import EquationResiduals
    from fdtde.model.params import EhaParams


def model_applies(res: EquationResiduals, plant: EhaParams, start_s: float, settings: DiagnosisSettings) -> np.ndarray:
    """Per sample and equation, 1.0 where a separation log is judged (else 0.0).

    After ``start_s`` and moving (``|ẏ| ≥ V_HOLD``: at rest static friction holds any load), the valve
    in range for the hydraulics and chamber equations (:func:`fdtde.diagnosis.whitening.judged`) —
    as the bank judges a log after its alarm, without its healthy segment's velocity range (the
    experiment moves differently by design).

    Parameters
    ----------
    res : EquationResiduals
        The separation log's residual equations.
    plant : EhaParams
        The model.
    start_s : float
        Samples before this time are not judged (the loop's start) [s].
    settings : DiagnosisSettings
        ``valve_min_drop``, ``saturation``.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    whole = slice(0, res.time.size)
    return judged(res, whole, (res.time >= start_s) & (np.abs(res.v) >= V_HOLD), plant, settings)


def joint_candidates(
    res: EquationResiduals,
    plant: EhaParams,
    base: slice,
    win: slice,
    sigs: dict,
    separation: EquationResiduals,
    *,
    start_s: float,
    damping: float | None = None,
    settings: DiagnosisSettings = DEFAULT,
) -> list[dict[str, Any]]:
    """Every hypothesis fitted with one size to ``win`` of a log and to a separation log.

    Parameters
    ----------
    res : EquationResiduals
        The first log (with its alarm).
    plant : EhaParams
        The model.
    base, win : slice
        Its healthy segment and its window after the alarm.
    sigs : dict
        Its signatures.
    separation : EquationResiduals
        The separation experiment's residual equations.
    start_s : float
        The separation log is judged from this time on [s].
    damping : float, optional
        The damping the first log's healthy segment measured (the separation log's signatures use it).
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    list of dict
        :func:`fdtde.diagnosis.bank.fit_bank`'s candidates, best first, plus ``separation_samples``.
    """
    w = whitening(res, base, settings)
    y1, c1, n1 = apply_whitening(w, res, win, sigs, settings)
    whole = slice(0, separation.time.size)
    y2, c2, n2 = apply_whitening(w, separation, whole, signatures(separation, plant, damping=damping), settings)
    keep = model_applies(separation, plant, start_s, settings)
    y2 = y2 * keep
    c2 = {k: v * keep[:, :, None] for k, v in c2.items()}
    judged = int(np.count_nonzero(keep[:, 1]))
    n_eff = n1 * (win.stop - win.start) + n2 * judged
    out = fit_whitened([(y1, c1), (y2, c2)], n_eff, settings)
    out.sort(key=lambda c: (c["physical"], c["score"]), reverse=True)
    for c in out:
        c["separation_samples"] = judged
    return out
