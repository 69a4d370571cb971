"""Exact quantiles of data that are seen chunk by chunk, in memory independent of their number.

``np.quantile`` sorts all values at once; a day of samples at 1 kHz does not fit. Two passes give
the same values without holding the data:

1. a histogram of the values over :data:`BITS`-bit bins of their order-preserving bit pattern
   (sign, exponent and the mantissa's top bits: every bin spans 1/256 of its magnitude, whatever
   the data's range, so no range is needed in advance) finds the bin of each rank the quantile
   interpolates between;
2. the second pass keeps the values of those bins only (as distinct values with counts), which
   gives the order statistics themselves.

The result is ``np.quantile``'s (method ``linear``) bit for bit (tests/test_exact_quantile.py),
whatever the cut into chunks. Non-finite values are left out.

Data that fit in :data:`KEEP` values (a calibration's short logs, each of its held-out folds) are
kept as they come on the first pass and given to ``np.quantile`` itself: the same values, without
the histogram and without the second pass.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

#: bits of a float64's order-preserving pattern that make its bin
BITS = 20
_SHIFT = np.uint64(64 - BITS)
_SIGN = np.uint64(1 << 63)
#: values whose bins are held before they are counted (8 MB of bins)
PENDING = 1 << 20
#: values of all quantities together kept on the first pass, to skip the second (32 MB)
KEEP = 1 << 22


def _bins(x: np.ndarray) -> np.ndarray:
    """Order-preserving bin of each finite float64 value (``-0.0`` and ``0.0`` share none: both are zero)."""
    u = np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)
    key = np.where(u & _SIGN, ~u, u | _SIGN)
    return (key >> _SHIFT).astype(np.intp)


def _lerp(a: float, b: float, t: float) -> float:
    """NumPy's interpolation between neighbouring order statistics (``numpy.lib._function_base_impl._lerp``)."""
    d = b - a
    return float(b - d * (1 - t)) if t >= 0.5 else float(a + d * t)


class _Quantity:
    def __init__(self, qs: Sequence[float]) -> None:
        self.qs = [float(q) for q in qs]
        self.counts = np.zeros(1 << BITS, dtype=np.int64)
        self.n = 0
        self.parts: list[tuple[np.ndarray, np.ndarray]] = []
        # bins of chunks not yet counted: many small chunks (many short logs) share one full-length bincount
        self._pending: list[np.ndarray] = []
        self._pending_n = 0

    def count(self, x: np.ndarray) -> None:
        if x.size:
            x = x + 0.0  # -0.0 is 0.0: one bin
            self._pending.append(_bins(x))
            self._pending_n += x.size
            self.n += x.size
            if self._pending_n >= PENDING:
                self._flush()

    def _flush(self) -> None:
        if self._pending:
            self.counts += np.bincount(np.concatenate(self._pending), minlength=self.counts.size)
            self._pending, self._pending_n = [], 0

    def plan(self) -> None:
        """Ranks each quantile needs, their bins, and how many values lie below each bin."""
        self._flush()
        n = self.n
        self.ranks = []
        for q in self.qs:
            v = np.float64(n - 1) * np.float64(q)
            lo = int(np.floor(v)) if v < n - 1 else n - 1
            lo = max(lo, 0)
            self.ranks.append((lo, min(lo + 1, n - 1), float(v - np.floor(v)) if v < n - 1 else 0.0))
        below = np.concatenate([[0], np.cumsum(self.counts)])
        need = {r for lo, hi, _ in self.ranks for r in (lo, hi)}
        self.want = np.zeros(self.counts.size, dtype=bool)
        for r in need:
            self.want[int(np.searchsorted(below, r, side="right")) - 1] = True
        self.below = below
        self.counts = np.zeros(0, dtype=np.int64)  # 8 MB freed before the second pass

    def collect(self, x: np.ndarray) -> None:
        if x.size:
            x = x + 0.0
            sel = x[self.want[_bins(x)]]
            if sel.size:
                self.parts.append(np.unique(sel, return_counts=True))

    def values(self) -> list[float] | None:
        if self.n == 0:
            return None
        vals = np.concatenate([p[0] for p in self.parts])
        cnts = np.concatenate([p[1] for p in self.parts])
        uniq, inv = np.unique(vals, return_inverse=True)
        cum = np.cumsum(np.bincount(inv, weights=cnts).astype(np.int64))
        ubins = _bins(uniq)
        return [_lerp(self._at(lo, uniq, ubins, cum), self._at(hi, uniq, ubins, cum), t) for lo, hi, t in self.ranks]

    def _at(self, rank: int, uniq: np.ndarray, ubins: np.ndarray, cum: np.ndarray) -> float:
        """The value of 0-based ``rank``: its bin's values were all collected, those before it partly."""
        b = int(np.searchsorted(self.below, rank, side="right")) - 1
        j = int(np.searchsorted(ubins, b, side="left"))
        k = (int(cum[j - 1]) if j else 0) + rank - int(self.below[b])
        return float(uniq[int(np.searchsorted(cum, k, side="right"))])


def exact_quantiles(
    passes: Callable[[int], Iterable[Mapping[str, np.ndarray]]], quantiles: Mapping[str, Sequence[float]]
) -> dict[str, list[float] | None]:
    """Quantiles of several quantities whose values come in chunks, exactly, in two passes.

    Parameters
    ----------
    passes : callable
        ``passes(k)`` for pass ``k`` (0, then 1) yields, chunk by chunk, a mapping from a quantity's
        name to its values in the chunk; both passes must yield the same values.
    quantiles : mapping
        Name of a quantity to the quantiles wanted (in [0, 1]).

    Returns
    -------
    dict
        Name to the list of quantiles (``np.quantile``'s values, method ``linear``), or None for a
        quantity without a finite value.
    """
    qty = {k: _Quantity(qs) for k, qs in quantiles.items()}
    kept: dict[str, list[np.ndarray]] | None = {k: [] for k in qty}
    n_kept = 0
    for chunk in passes(0):
        for k, q in qty.items():
            x = np.asarray(chunk[k], dtype=np.float64).ravel()
            x = x[np.isfinite(x)]
            if kept is not None:
                kept[k].append(x + 0.0)
                n_kept += x.size
                if n_kept > KEEP:  # too many to keep: count what was kept, then every chunk as it comes
                    for kk, parts in kept.items():
                        for part in parts:
                            qty[kk].count(part)
                    kept = None
            else:
                q.count(x)
    if kept is not None:  # every value in hand: np.quantile's own, no second pass
        out: dict[str, list[float] | None] = {}
        for k, q in qty.items():
            x = np.concatenate(kept[k]) if kept[k] else np.empty(0)
            out[k] = [float(v) for v in np.quantile(x, q.qs)] if x.size else None
        return out
    for q in qty.values():
        if q.n:
            q.plan()
    for chunk in passes(1):
        for k, q in qty.items():
            if q.n:
                x = np.asarray(chunk[k], dtype=np.float64).ravel()
                q.collect(x[np.isfinite(x)])
    return {k: q.values() for k, q in qty.items()}
