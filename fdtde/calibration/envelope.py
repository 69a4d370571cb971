"""The operating envelope a calibration saw, learned from its healthy records.

What the envelope holds and how a later log is judged outside it is
:mod:`fdtde.detect.conditions`; this module learns it, in two passes over the records.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

import numpy as np

from fdtde._util.exact_quantile import exact_quantiles
from fdtde.detect.conditions import (
    CONDITIONS,
    ENVELOPE_QUANTILE,
    MARGIN,
    QUANTITIES,
    Envelope,
    conditions,
    envelope_columns,
)
from fdtde.detect.records import HealthyRecords
from fdtde.estimation.residual import SETTLE_S, Residual

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual


def learn_envelope(residuals: "Sequence[Residual] | HealthyRecords", *, settle_s: float = SETTLE_S) -> Envelope:
    """The operating envelope of healthy residuals.

    Parameters
    ----------
    residuals : sequence of Residual or HealthyRecords
        The calibration's healthy records (read twice: exact quantiles in bounded memory).
    settle_s : float
        Samples before this time [s] are not used.

    Returns
    -------
    Envelope
        Low and high bounds of ``speed_m_s``, ``acceleration_m_s2``, ``load_pressure_pa``,
        ``command_v``, and the share of samples at rest and breaking away.
    """
    h = HealthyRecords.of(residuals)
    key = ("envelope", float(settle_s))
    if key not in h.memo:  # the same records' envelope for every detector calibrated on them (auto's folds)
        h.memo[key] = _learn(h, settle_s)
    return h.memo[key]


def _learn(h: HealthyRecords, settle_s: float) -> Envelope:
    n, seen = [0], dict.fromkeys(CONDITIONS, 0)

    def passes(k: int):
        for r, _ in h.chunks():
            keep = r.time >= settle_s
            if k == 0:  # the conditions' shares, counted on the first pass
                n[0] += int(np.count_nonzero(keep))
                cond = conditions(r)
                for c in CONDITIONS:
                    seen[c] += int(np.count_nonzero(cond[c][keep]))
            cols = envelope_columns(r)
            yield {key: cols[key][keep] for key in QUANTITIES}

    qs = exact_quantiles(passes, dict.fromkeys(QUANTITIES, [ENVELOPE_QUANTILE, 1 - ENVELOPE_QUANTILE]))
    bounds: dict[str, Any] = {}
    for key in QUANTITIES:
        got = qs[key]
        if got is None:
            continue
        lo, hi = got
        pad = MARGIN * (hi - lo)
        bounds[key] = (float(lo - pad), float(hi + pad))
    return Envelope(**bounds, conditions={c: seen[c] / n[0] if n[0] else 0.0 for c in CONDITIONS})
