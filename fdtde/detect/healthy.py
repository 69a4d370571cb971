"""Healthy records for fitting, read again for every pass a fit needs: calibration in bounded memory.

A detector's :meth:`~fdtde.detect.base.Detector.fit`, the envelope and the threshold need
quantiles, least squares and maxima over every healthy sample. :class:`HealthyRecords` gives
them the records as residual chunks, one record after the other, as many times as they ask: a
quantile takes two passes (:func:`fdtde._util.exact_quantile.exact_quantiles`), a least-squares
fit one (:class:`NormalSums`). A record already in memory is one chunk; a log read chunk by chunk
(:func:`fdtde.io.chunks.open_log`) has its residual computed again on each pass unless it is
short enough to keep (:data:`KEEP_SAMPLES`). Every fit gives the same result however the records
are cut (tests/test_calibrate_chunks.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from fdtde.detect.envelope import ConditionState, conditions_chunk

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import Residual
    from fdtde.io.chunks import LogChunks
    from fdtde.model.params import Preset

#: a log's residual is kept between passes when it has at most this many samples (~160 MB)
KEEP_SAMPLES = 1 << 21
#: rows per block of the normal equations (a fixed cut: the sums do not depend on the chunks)
BLOCK_ROWS = 1 << 16


class LogResiduals:
    """The residual of one log, chunk by chunk, computed afresh on every pass (or kept when short).

    Parameters
    ----------
    log : LogChunks
        The log.
    model : Preset
        The model.
    estimator : ResidualEstimator
        SOED and ψ3 settings.
    path : str, optional
        Named in errors.
    """

    def __init__(self, log: "LogChunks", model: "Preset", estimator: "ResidualEstimator", *,
                 path: str | None = None) -> None:
        self.log, self.model, self.estimator, self.path = log, model, estimator, path
        self.samples: int | None = None
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.passes = 0
        self._kept: list | None = None
        self._raw: list | None = None

    def raw(self) -> "LogChunks":
        """The log's samples, as chunks: those kept from the last pass when short, else read again.

        Returns
        -------
        LogChunks
        """
        from dataclasses import replace
        if self._raw is None:
            return self.log
        kept = self._raw
        return replace(self.log, streamed=False, _chunks=lambda: iter(kept), _between=None)

    def __iter__(self) -> Iterator["Residual"]:
        if self._kept is not None:
            yield from self._kept
            return
        from fdtde.estimation.residual import ResidualStream
        self.passes += 1
        rs, cond = ResidualStream(self.model, self.estimator, path=self.path), ConditionState()
        kept: list | None = []
        raw: list = []
        n = 0
        for chunk in self.log:
            res = rs.push(chunk)
            res.cond = conditions_chunk(res.time, res.psi[:, 1], cond)
            if res.time.size and self.t_first is None:
                self.t_first = float(res.time[0])
            if res.time.size:
                self.t_last = float(res.time[-1])
            n += res.time.size
            if kept is not None:
                kept = kept if n <= KEEP_SAMPLES else None
                if kept is not None:
                    kept.append(res)
                    raw.append(chunk)
            yield res
        self.samples = n
        self._kept = kept
        self._raw = raw if kept is not None else None


class HealthyRecords:
    """Healthy residual records as chunks, re-read for each pass.

    Parameters
    ----------
    records : sequence
        One iterable of :class:`~fdtde.estimation.residual.Residual` chunks per record, which can
        be iterated again (a list, or a :class:`LogResiduals`).
    """

    def __init__(self, records: Sequence[Iterable["Residual"]]) -> None:
        self.records = list(records)
        self._first: list | None = None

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

        The first pass's values are kept for the second while they hold at most
        :data:`KEEP_SAMPLES` samples (a filter run on short records is not run twice); beyond
        that, ``fn`` is evaluated again.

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
                memo = []                       # a first pass (again): keep its values afresh
            held = 0
            for res, state in self.chunks():
                v = fn(res, state)
                if k == 0 and memo is not None:
                    held += res.time.size
                    memo = memo if held <= KEEP_SAMPLES else None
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


def healthy_quantile(healthy: "HealthyRecords | Sequence[Residual]", fn: Callable[["Residual", dict], np.ndarray],
                     q: float) -> float:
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
    from fdtde._util.exact_quantile import exact_quantiles
    h = HealthyRecords.of(healthy)
    got = exact_quantiles(h.values(lambda r, st: {"v": fn(r, st)}), {"v": [q]})["v"]
    return float("nan") if got is None else got[0]


class NormalSums:
    """``Fᵀ F`` and ``Fᵀ d`` summed over fixed blocks of :data:`BLOCK_ROWS` rows, for least squares.

    The rows are cut into blocks by their position in the whole sequence, not by the chunks they
    arrive in, so the sums (and the fit) are the same however the records are cut.

    Parameters
    ----------
    k : int
        Number of features.
    """

    def __init__(self, k: int) -> None:
        self.ata = np.zeros((k, k))
        self.atb = np.zeros(k)
        self.n = 0
        self._buf = np.empty((BLOCK_ROWS, k))
        self._y = np.empty(BLOCK_ROWS)
        self._fill = 0

    def add(self, F: np.ndarray, d: np.ndarray) -> None:
        """Append rows ``F (m, k)`` with targets ``d (m,)``.

        Parameters
        ----------
        F : ndarray, shape (m, k)
        d : ndarray, shape (m,)
        """
        a = 0
        while a < len(d):
            take = min(BLOCK_ROWS - self._fill, len(d) - a)
            self._buf[self._fill:self._fill + take] = F[a:a + take]
            self._y[self._fill:self._fill + take] = d[a:a + take]
            self._fill += take
            a += take
            if self._fill == BLOCK_ROWS:
                self._flush()

    def _flush(self) -> None:
        B, y = self._buf[:self._fill], self._y[:self._fill]
        self.ata += B.T @ B
        self.atb += B.T @ y
        self.n += self._fill
        self._fill = 0

    def solve(self, ridge_per_row: float) -> np.ndarray:
        """The least-squares coefficients with a ridge of ``ridge_per_row`` times the row count.

        Parameters
        ----------
        ridge_per_row : float

        Returns
        -------
        ndarray, shape (k,)
        """
        if self._fill:
            self._flush()
        k = self.atb.size
        return np.linalg.solve(self.ata + ridge_per_row * self.n * np.eye(k), self.atb)
