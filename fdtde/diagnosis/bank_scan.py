"""The bank as a detector: every hypothesis's GLR score over a sliding window, for every sample.

The calibration's detector watches δ̂ alone; a friction increase or a chamber leaking to tank can
move the mechanics or chamber-rate residual by hundreds of healthy spreads while δ̂ stays inside its
band (the controller absorbs it). :func:`scan` therefore scores each fault hypothesis of
:mod:`fdtde.diagnosis.equations` on the window of ``scan_s`` ending at each sample, against the same
healthy segment and whitening as :func:`fdtde.diagnosis.bank.fit_bank`, and
:func:`first_change` returns the first time any *physical* hypothesis scores above the threshold
for ``bank_hold_s`` on end. The threshold is learned at calibration (:func:`threshold_from`):
``bank_margin`` times the highest held score over the healthy logs, each scanned from its own healthy
start to its end — so a calibration on long logs covers how far a log drifts from its first seconds.

For a hypothesis with whitened signature ``s`` (one column, its size) and whitened residual
change ``y``, both stacked over the equations, the window's ``GLR = b²/G`` with ``G = Σ s²`` and
``b = Σ s·y``; ``G`` and ``b`` of every window come from running sums, so a day-long log costs one
compiled pass per hypothesis (:mod:`fdtde.diagnosis.scan_kernel`), not a least-squares solve per window.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Mapping, Sequence
from typing import Any

import numba as nb
import numpy as np

from fdtde.diagnosis.scan_kernel import E as EQUATIONS
from fdtde.diagnosis.scan_kernel import any_weighted, score_into
from fdtde.diagnosis.settings import DEFAULT
from fdtde.diagnosis.signatures import signature_columns

# the window (scan_s), the hold (bank_hold_s), the threshold's margin on the highest held healthy
# score (bank_margin) and its floor (bank_floor: on a plant as clean as eq. 6 the healthy maxima
# are ~1) are DiagnosisSettings (fdtde.diagnosis.settings)


@nb.njit(cache=True)
def _minus_lagged(c: np.ndarray, n: int) -> None:  # pragma: no cover - compiled
    """``c[i] -= c[i - n]`` for ``i >= n``, in place: from the end, so every ``c[i - n]`` is still the original."""
    for i in range(c.shape[0] - 1, n - 1, -1):
        for j in range(c.shape[1]):
            c[i, j] -= c[i - n, j]


def _window_sums(x: np.ndarray, n: int) -> np.ndarray:
    """Sum over the ``n`` samples ending at each sample (fewer at the start), along axis 0.

    The cumulative sum minus itself ``n`` samples earlier (the same operations as the compiled scan's ring).
    """
    c = np.cumsum(x, axis=0)
    _minus_lagged(c, n)
    return c


def _parts(cols: Mapping[str, np.ndarray], name: str) -> tuple[list[tuple[np.ndarray, ...]], np.ndarray]:
    """Hypothesis ``name``'s signature columns per equation, and the weight that whitens them."""
    parts = getattr(cols, "parts", None)
    if parts is not None:  # fdtde.diagnosis.whitening's lazy mapping: unwhitened columns and W
        return parts(name)
    S = cols[name]  # already whitened: weight one (s·1.0 is s, bit for bit)
    return signature_columns({name: S}, name, slice(None)), np.ones(S.shape[:2])


def scan(
    y: np.ndarray,
    cols: Mapping[str, np.ndarray],
    n_eff_per_sample: float,
    window: int,
    physical: dict[str, tuple[float, float]],
    judged: np.ndarray | None = None,
    min_share: float = 0.5,
) -> np.ndarray:
    """Best physical hypothesis score of the window ending at each sample.

    One compiled pass per hypothesis (:func:`fdtde.diagnosis.scan_kernel.score_into`): no
    temporaries of the stretch's length beside the inputs.

    Parameters
    ----------
    y : ndarray, shape (T, E)
        Whitened residual change per equation (E = 4, :data:`fdtde.diagnosis.equations.EQUATIONS`).
    cols : dict of str to ndarray, shape (T, E, k)
        Whitened signature of each hypothesis: its size, and for ``k = 2`` a free nuisance column
        (the external leak's chamber level), both fitted per window. The lazy mapping of
        :func:`fdtde.diagnosis.whitening.apply_whitening` gives them unwhitened with their weight.
    n_eff_per_sample : float
        Effective samples per time sample (AR(1)-corrected, summed over the equations).
    window : int
        Window length [samples].
    physical : dict of str to (float, float)
        Open interval of physical sizes per hypothesis.
    judged : ndarray, shape (T, E), optional
        1 where an equation's sample may be judged, 0 where it may not (outside the model's range);
        default all.
    min_share : float
        An equation counts in a window only where at least this share of its samples are judged
        (a window mostly outside the range is not judged on the few samples left in it).

    Returns
    -------
    ndarray, shape (T,)
        The best score (``-inf`` where no hypothesis is physical or no equation counts).
    """
    T, E = y.shape
    if E != EQUATIONS:
        raise ValueError(f"the scan takes the {EQUATIONS} residual equations, got {E}")
    best = np.full(T, -np.inf)
    n = np.minimum(np.arange(1, T + 1), window) * n_eff_per_sample
    pen = np.log(np.maximum(n, 2.0))
    judged = np.ones((T, E)) if judged is None else np.ascontiguousarray(judged, dtype=float)
    active = (_window_sums(judged, window) >= min_share * window).astype(float)  # (T, E)
    if not np.any(active):
        return best
    y = np.ascontiguousarray(y, dtype=float)
    for name in cols:
        columns, weight = _parts(cols, name)
        if len(columns) > 2:
            raise ValueError(f"{name}: one or two signature columns (size, nuisance), not {len(columns)}")
        weight = np.ascontiguousarray(weight, dtype=float)
        if not any_weighted(columns[0], weight):
            continue
        two = len(columns) == 2 and any_weighted(columns[1], weight)
        lo, hi = physical[name]
        score_into(best, y, judged, active, weight, columns[0], columns[-1], two, window, pen, float(lo), float(hi))
    return best


def held_max(time: np.ndarray, score: np.ndarray, hold_s: float = DEFAULT.bank_hold_s) -> float:
    """Highest level ``score`` stays above for ``hold_s`` on end.

    Parameters
    ----------
    time, score : ndarray, shape (T,)
    hold_s : float

    Returns
    -------
    float
    """
    tau = float(np.median(np.diff(time))) if time.size > 1 else 1.0
    need = max(1, int(round(hold_s / tau)))
    if score.size < need:
        return float(np.max(score, initial=-np.inf))
    if np.isnan(score).any():  # every sample is in a window: NaN, as the windows' minima give it
        return float("nan")
    return float(_max_of_window_minima(np.ascontiguousarray(score, dtype=float), need))


@nb.njit(cache=True)
def _max_of_window_minima(x: np.ndarray, n: int) -> float:  # pragma: no cover - compiled
    """``sliding_window_view(x, n).min(axis=1).max()`` for ``x`` without NaN, in O(T): a queue of candidates."""
    q = np.empty(x.shape[0], np.int64)  # indices of increasing values, the window's minimum first
    head, tail = 0, 0
    best = -np.inf
    for i in range(x.shape[0]):
        while tail > head and x[q[tail - 1]] >= x[i]:
            tail -= 1
        q[tail] = i
        tail += 1
        if q[head] <= i - n:
            head += 1
        if i >= n - 1 and x[q[head]] > best:
            best = x[q[head]]
    return best


@dataclass(frozen=True)
class BankThreshold:
    """The bank's own change threshold, learned on healthy logs (stored in the calibration as ``bank``).

    Attributes
    ----------
    threshold : float
        The held score that is a change.
    healthy_max : float
        The highest held score of the healthy logs.
    n_runs : int
        Healthy logs it was learned on.
    margin : float
        The factor on ``healthy_max`` (the threshold is at least the settings' ``bank_floor``).
    """

    threshold: float
    healthy_max: float
    n_runs: int
    margin: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the attributes by name."""
        return {
            "threshold": self.threshold,
            "healthy_max": self.healthy_max,
            "n_runs": self.n_runs,
            "margin": self.margin,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> BankThreshold | None:
        """The bank threshold of a calibration file (None: none learned; ``runs`` of old files read as ``n_runs``).

        Parameters
        ----------
        d : dict or None

        Returns
        -------
        BankThreshold or None
        """
        if not d:
            return None
        return cls(
            float(d["threshold"]), float(d["healthy_max"]), int(d.get("n_runs", d.get("runs", 0))), float(d["margin"])
        )


def threshold_from(
    healthy_max: Sequence[float | None], margin: float = DEFAULT.bank_margin, floor: float = DEFAULT.bank_floor
) -> BankThreshold | None:
    """The bank's threshold from the held maxima of healthy logs: ``margin`` times the highest, at least ``floor``.

    Parameters
    ----------
    healthy_max : list of float
        :func:`fdtde.diagnosis.bank.bank_healthy_max` of each healthy log.
    margin, floor : float
        :class:`~fdtde.diagnosis.settings.DiagnosisSettings` ``bank_margin`` and ``bank_floor``.

    Returns
    -------
    BankThreshold or None
        None when there is no log to learn from.
    """
    vals = [float(v) for v in healthy_max if v is not None and np.isfinite(v)]
    if not vals:
        return None
    top = max(vals)
    return BankThreshold(threshold=max(margin * top, floor), healthy_max=top, n_runs=len(vals), margin=margin)


def first_change(
    time: np.ndarray, score: np.ndarray, start: int, *, threshold: float, hold_s: float = DEFAULT.bank_hold_s
) -> float | None:
    """First time at or after sample ``start`` where ``score`` stays above ``threshold`` for ``hold_s``.

    Parameters
    ----------
    time, score : ndarray, shape (T,)
    start : int
        First sample a window may end at (a full window after the healthy segment).
    threshold, hold_s : float

    Returns
    -------
    float or None
        The time the hold began, or None.
    """
    tau = float(np.median(np.diff(time))) if time.size > 1 else 1.0
    need = max(1, int(round(hold_s / tau)))
    above = score[start:] > threshold
    if above.size < need:
        return None
    run = np.convolve(above.astype(np.int32), np.ones(need, np.int32), mode="valid")
    hit = np.flatnonzero(run == need)
    return float(time[start + hit[0]]) if hit.size else None


__all__ = ["BankThreshold", "first_change", "held_max", "scan", "threshold_from"]
