"""The stretch of a long log that identification reads: bounded memory for a log of any length.

Identification holds its windows' design matrices (about 560 bytes a sample: a 6 h log at 200 Hz
took 2.4 GiB and 3.5 min). Its estimates stop improving long before: their 95 % intervals shrink
as 1/√samples, and what limits them on a bench is the model, not the noise
(docs/bench-logs.md). A log of more than :data:`MAX_SAMPLES` samples is therefore identified on one
stretch of :data:`MAX_SAMPLES` consecutive samples: the one whose command varies most (the largest
standard deviation of ``u`` after the estimator's settling time), found in one pass that holds two
stretches at most. The result says which stretch (``settings["stretch"]``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.io.chunks import LogChunks
    from fdtde.io.run import Run

#: samples of the longest stretch identified at once (30 min at 200 Hz, 6 min at 1 kHz)
MAX_SAMPLES = 360_000


def identification_stretch(
    log: "LogChunks", *, max_samples: int | None = None, settle_s: float = SETTLE_S
) -> tuple["Run", dict[str, Any] | None]:
    """The log itself when short; else its stretch of ``max_samples`` samples whose command varies most.

    Parameters
    ----------
    log : LogChunks
        The log, read once, chunk by chunk.
    max_samples : int, optional
        Default :data:`MAX_SAMPLES`.
    settle_s : float
        A stretch's first ``settle_s`` of samples are left out of its score (and of the
        identification: the estimator starts afresh on it).

    Returns
    -------
    run : Run
        What to identify.
    stretch : dict or None
        None for the whole log; else ``t0_s``, ``t1_s`` (the stretch), ``log_s`` (the log's span),
        ``stretches`` (how many were compared), ``u_std`` (its score) and ``chosen_by``.
    """
    cap = int(max_samples or MAX_SAMPLES)
    best: Run | None = None
    best_score, count, first_t, last_t = -np.inf, 0, None, None
    for part in log.stretches(cap):
        if not len(part):
            continue
        count += 1
        first_t = float(part.time[0]) if first_t is None else first_t
        last_t = float(part.time[-1])
        if count == 1 and len(part) < cap:
            return part, None  # the whole log fits
        if len(part) < cap and best is not None:
            continue  # a short last stretch: not compared with the full ones
        u = np.asarray(part["u"], dtype=float)[part.time >= part.time[0] + settle_s]
        u = u[np.isfinite(u)]
        score = float(np.std(u)) if u.size > 1 else -np.inf
        if best is None or score > best_score:
            best, best_score = part, score
    if best is None:
        raise ValueError("an empty log")  # open_log refuses one before this
    if count == 1:
        return best, None
    return best, {
        "t0_s": float(best.time[0]),
        "t1_s": float(best.time[-1]),
        "log_s": float(last_t - first_t) if last_t is not None and first_t is not None else 0.0,
        "stretches": count,
        "u_std": best_score,
        "chosen_by": f"the largest standard deviation of u among {count} stretches of {cap} samples",
    }
