"""Healthy records a detector is fitted on, read again for every pass a fit needs.

A detector's :meth:`~fdtde.detect.base.Detector.fit`, the envelope and the threshold need
quantiles, least squares and maxima over every healthy sample. :class:`HealthyRecords` gives
them the records as residual chunks, one record after the other, as many times as they ask: a
quantile takes two passes (:func:`fdtde._util.exact_quantile.exact_quantiles`), a least-squares
fit one (:class:`fdtde._util.normal_sums.NormalSums`). Where the records come from (logs read
again chunk by chunk) is calibration's business (:mod:`fdtde.calibration.healthy`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any
from collections.abc import Callable, Iterable, Iterator, Sequence

import numpy as np

from fdtde._util.exact_quantile import exact_quantiles

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual

#: a record is kept between passes when it has at most this many samples (~160 MB of residual)
KEEP_SAMPLES = 1 << 21
#: a quantile's first-pass values are kept for its second pass while they take at most this many bytes
#: (a 6 h log at 200 Hz: the leak sizer's 35 MB, the envelope's 140 MB; a day at 1 kHz is evaluated again)
KEEP_VALUE_BYTES = 256 << 20


class HealthyRecords:
    """Healthy residual records as chunks, re-read for each pass.

    Parameters
    ----------
    records : sequence
        One iterable of :class:`~fdtde.estimation.residual.Residual` chunks per record, which can
        be iterated again (a list, or a :class:`HealthyLog`).
    """

    def __init__(self, records: Sequence[Iterable["Residual"]]) -> None:
        self.records = list(records)
        self._first: list | None = None
        #: fits of these very records that several detectors share, by what they depend on (the envelope,
        #: the normalized detectors' operating-point model: ``auto``'s fold learns each once, not per detector)
        self.memo: dict[Any, Any] = {}

    @classmethod
    def of(cls, healthy: "HealthyRecords | Sequence[Residual]") -> "HealthyRecords":
        """``healthy`` itself, or residuals in memory as records of one chunk each.

        Parameters
        ----------
        healthy : HealthyRecords or sequence of Residual

        Returns
        -------
        HealthyRecords
        """
        return healthy if isinstance(healthy, HealthyRecords) else cls([[r] for r in healthy])

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[Iterable["Residual"]]:
        return iter(self.records)

    def chunks(self) -> Iterator[tuple["Residual", dict[str, Any]]]:
        """One pass: every chunk of every record with its record's state (a new dict per record)."""
        for rec in self.records:
            state: dict[str, Any] = {}
            for res in rec:
                yield res, state

    def values(self, fn: Callable[["Residual", dict[str, Any]], dict[str, np.ndarray]]) -> Callable[[int], Iterator]:
        """What :func:`~fdtde._util.exact_quantile.exact_quantiles` takes: ``fn(chunk, state)`` on every pass.

        The first pass's values are kept for the second while they take at most
        :data:`KEEP_VALUE_BYTES` (the records' residual is then not computed again, nor a filter
        run twice); beyond that, ``fn`` is evaluated again. The values are the same either way.

        Parameters
        ----------
        fn : callable
            Values of each quantity in a chunk; ``state`` is the record's (new on each pass).

        Returns
        -------
        callable
        """
        memo: list | None = []

        def passes(k: int) -> Iterator:
            nonlocal memo
            if k > 0 and memo is not None:
                yield from memo
                return
            if k == 0:
                memo = []  # a first pass (again): keep its values afresh
            held = 0
            for res, state in self.chunks():
                v = fn(res, state)
                if k == 0 and memo is not None:
                    held += sum(np.asarray(x).nbytes for x in v.values())
                    memo = memo if held <= KEEP_VALUE_BYTES else None
                    if memo is not None:
                        memo.append(v)
                yield v

        return passes

    def first_chunks(self) -> list["Residual"]:
        """Each record's first chunk (read once)."""
        if self._first is None:
            out = []
            for rec in self.records:
                it = iter(rec)
                out.append(next(it))
                close = getattr(it, "close", None)
                if close is not None:
                    close()
            self._first = out
        return self._first


def healthy_quantile(
    healthy: "HealthyRecords | Sequence[Residual]", fn: Callable[["Residual", dict], np.ndarray], q: float
) -> float:
    """The ``q`` quantile of ``fn(chunk, state)`` over every healthy chunk, exactly (two passes).

    Parameters
    ----------
    healthy : HealthyRecords or sequence of Residual
    fn : callable
        Values of a chunk (``state``: the record's, new on each pass).
    q : float

    Returns
    -------
    float
        NaN when no value is finite.
    """
    h = HealthyRecords.of(healthy)
    got = exact_quantiles(h.values(lambda r, st: {"v": fn(r, st)}), {"v": [q]})["v"]
    return float("nan") if got is None else got[0]
