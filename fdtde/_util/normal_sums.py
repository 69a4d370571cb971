"""Least squares over rows that arrive in chunks, summed over a fixed cut of blocks."""

from __future__ import annotations

import numpy as np

#: rows per block of the normal equations (a fixed cut: the sums do not depend on the chunks)
BLOCK_ROWS = 1 << 16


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
            self._buf[self._fill : self._fill + take] = F[a : a + take]
            self._y[self._fill : self._fill + take] = d[a : a + take]
            self._fill += take
            a += take
            if self._fill == BLOCK_ROWS:
                self._flush()

    def _flush(self) -> None:
        B, y = self._buf[: self._fill], self._y[: self._fill]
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
