"""Levant's second-order exact differentiator (SOED), eq. (18), in discrete time.

Continuous form (non-recursive; ``σ = z0 − f``, ``⌈a⌋^p = |a|^p·sign(a)``)::

    ż0 = −k1·L^{1/3}·⌈σ⌋^{2/3} + z1
    ż1 = −k2·L^{2/3}·⌈σ⌋^{1/3} + z2
    ż2 = −k3·L·sign(σ)

with ``(k1, k2, k3) = (2, 2.12, 1.1)``. The paper writes the recursive form,
``a1 = λ2·L^{1/3}, a2 = λ1·L^{1/2}, a3 = λ0·L`` with ``(λ2, λ1, λ0) = (2, 1.5, 1.1)``
(eq. 18 prints the exponent 2/3 on its second line, a typo: Levant's is 1/2).
Substituting the recursive inner terms gives the non-recursive form with
``k1 = λ2, k2 = λ1·√λ2, k3 = λ0``: the two are the same vector field, which
:func:`rhs_recursive` and :func:`rhs_nonrecursive` let a test check. ``L`` is a
Lipschitz constant of ``f''`` (a bound on the jerk, m/s³).

Discretization (the default, ``"implicit"``): backward (implicit) Euler of the
whole system, with the set-valued ``sign`` at zero, as proposed for sliding-mode
differentiators by Brogliato, Acary, Polyakov and Mojallizadeh; the outputs are
then formed as linear combinations of the states (Seeber, arXiv 2404.02770) so
that the scheme has no bias. Each step solves one scalar equation: with
``r = z0 + τ·z1 + τ²·z2 − f⁺`` and ``ρ = |r|/(τ³L)``, either ``ρ ≤ k3`` and
``σ⁺ = 0`` exactly (no chattering, no sign flipping), or ``σ⁺ = sign(r)·τ³L·ξ³``
with ``ξ > 0`` the root of ``ξ³ + k1ξ² + k2ξ + k3 = ρ`` (Newton from above,
monotone). Outputs ``ψ1 = z0, ψ2 = z1 + τ·z2/2, ψ3 = z2``: when ``σ⁺ = 0`` the
states are the backward differences of the samples, and that combination is exact
for any quadratic, so noise-free the differentiator is exact on ``t²`` after
convergence (tests/test_soed.py). Why not explicit Euler (``"euler"``, kept for
comparison): it switches ``sign(σ)`` every step and chatters with amplitude
``~k3·L·τ`` on ``ψ3`` even on noise-free data, which the TDE turns into a
residual several times the healthy one (measured in tests/test_soed.py).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numba as nb
import numpy as np

from fdtde._util.errors import UsageError

NONRECURSIVE_GAINS = (2.0, 2.12, 1.1)
RECURSIVE_GAINS = (2.0, 1.5, 1.1)  # (λ2, λ1, λ0) of a1, a2, a3 in eq. (18)

METHODS = {"implicit": 0, "euler": 1}

# Settings vector of the compiled kernels.
S_L, S_METHOD, S_K1, S_K2, S_K3 = range(5)
N_SETTINGS = 5


def rhs_nonrecursive(
    z: np.ndarray, f: float, L: float, gains: tuple[float, float, float] = NONRECURSIVE_GAINS
) -> np.ndarray:
    """Continuous-time vector field of the non-recursive form.

    Parameters
    ----------
    z : ndarray, shape (3,)
        Differentiator state.
    f : float
        The signal.
    L : float
        Lipschitz constant.
    gains : tuple of float
        ``(k1, k2, k3)``.

    Returns
    -------
    ndarray, shape (3,)
    """
    k1, k2, k3 = gains
    s = z[0] - f
    a = abs(s)
    sg = np.sign(s)
    return np.array(
        [-k1 * L ** (1 / 3) * a ** (2 / 3) * sg + z[1], -k2 * L ** (2 / 3) * a ** (1 / 3) * sg + z[2], -k3 * L * sg]
    )


def rhs_recursive(z: np.ndarray, f: float, L: float, gains: tuple[float, float, float] = RECURSIVE_GAINS) -> np.ndarray:
    """Continuous-time vector field of the recursive form of eq. (18).

    Parameters
    ----------
    z : ndarray, shape (3,)
        Differentiator state.
    f : float
        The signal.
    L : float
        Lipschitz constant.
    gains : tuple of float
        ``(λ0, λ1, λ2)`` (1.1, 1.5, 2 scaled as in the module docstring).

    Returns
    -------
    ndarray, shape (3,)
    """
    l2, l1, l0 = gains
    s0 = z[0] - f
    w0 = -l2 * L ** (1 / 3) * abs(s0) ** (2 / 3) * np.sign(s0) + z[1]
    s1 = z[1] - w0
    w1 = -l1 * L**0.5 * abs(s1) ** 0.5 * np.sign(s1) + z[2]
    return np.array([w0, w1, -l0 * L * np.sign(z[2] - w1)])


@nb.njit(cache=True, inline="always")
def _cubic_root(rho: float, k1: float, k2: float, k3: float) -> float:
    # Positive root of xi^3 + k1 xi^2 + k2 xi + k3 = rho (rho > k3): the cubic is
    # increasing and convex on xi > 0, so Newton from an upper bound decreases monotonically.
    xi = rho ** (1.0 / 3.0)
    for _ in range(60):
        g = ((xi + k1) * xi + k2) * xi + k3 - rho
        dg = (3.0 * xi + 2.0 * k1) * xi + k2
        step = g / dg
        xi -= step
        if step <= 1e-13 * xi:
            break
    return xi if xi > 0.0 else 0.0


@nb.njit(cache=True, inline="always")
def soed_step(z: np.ndarray, o: int, f: float, tau: float, st: np.ndarray):
    """Advance the SOED held in ``z[o:o+3]`` by one sample ``f`` taken ``tau`` after the last.

    Parameters
    ----------
    z : ndarray
        State vector holding the differentiator at offset ``o``; updated in place.
    o : int
        Offset.
    f : float
        New sample.
    tau : float
        Time since the previous sample [s].
    st : ndarray
        Settings (``Soed.settings()``).

    Returns
    -------
    tuple of float
        ``(ψ1, ψ2, ψ3)`` estimates of ``(f, f', f'')`` at the new sample.
    """
    L = st[S_L]
    k1 = st[S_K1]
    k2 = st[S_K2]
    k3 = st[S_K3]
    z0 = z[o]
    z1 = z[o + 1]
    z2 = z[o + 2]
    if st[S_METHOD] == 0.0:
        r = z0 + tau * z1 + tau * tau * z2 - f
        t3l = tau * tau * tau * L
        rho = abs(r) / t3l
        if rho <= k3:
            g0 = 0.0
            g1 = 0.0
            g2 = -r / (tau * tau * tau)
        else:
            xi = _cubic_root(rho, k1, k2, k3)
            sg = 1.0 if r > 0.0 else -1.0
            g0 = -sg * k1 * tau * tau * L * xi * xi
            g1 = -sg * k2 * tau * L * xi
            g2 = -sg * k3 * L
        z2 = z2 + tau * g2
        z1 = z1 + tau * (z2 + g1)
        z0 = z0 + tau * (z1 + g0)
        z[o] = z0
        z[o + 1] = z1
        z[o + 2] = z2
        return z0, z1 + 0.5 * tau * z2, z2
    # explicit Euler, non-recursive form, error taken at the new sample
    s = z0 - f
    a = abs(s)
    sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    c = a ** (1.0 / 3.0)
    z[o] = z0 + tau * (-k1 * L ** (1.0 / 3.0) * c * c * sg + z1)
    z[o + 1] = z1 + tau * (-k2 * (L * L) ** (1.0 / 3.0) * c * sg + z2)
    z[o + 2] = z2 - tau * k3 * L * sg
    return z[o], z[o + 1], z[o + 2]


@nb.njit(cache=True)
def _soed_run(f: np.ndarray, tau: float, st: np.ndarray, z_init: np.ndarray) -> np.ndarray:
    # f: (n, T); returns (n, T, 3). Sample 0 initialises z0 = f[0], z1 = z2 = 0 (or z_init).
    n, T = f.shape
    out = np.empty((n, T, 3))
    z = np.empty(3)
    for i in range(n):
        z[0] = f[i, 0]
        z[1] = z_init[i, 1]
        z[2] = z_init[i, 2]
        out[i, 0, 0] = z[0]
        out[i, 0, 1] = z[1] + (0.5 * tau * z[2] if st[S_METHOD] == 0.0 else 0.0)
        out[i, 0, 2] = z[2]
        for k in range(1, T):
            a, b, c = soed_step(z, 0, f[i, k], tau, st)
            out[i, k, 0] = a
            out[i, k, 1] = b
            out[i, k, 2] = c
    return out


class Differentiator(ABC):
    """Base class of online differentiators: ``reset``, ``step``, and whole-array ``run``."""

    @abstractmethod
    def reset(self, y0: np.ndarray) -> None:
        """Start ``n = len(y0)`` differentiators at the first samples ``y0``."""

    @abstractmethod
    def step(self, y: np.ndarray, dt: float) -> np.ndarray:
        """Feed one new sample per differentiator.

        Parameters
        ----------
        y : ndarray, shape (n,)
            New samples.
        dt : float
            Time since the previous sample [s].

        Returns
        -------
        ndarray, shape (n, 3)
            ψ = [f, f', f''] estimates.
        """

    @abstractmethod
    def run(self, y: np.ndarray, dt: float) -> np.ndarray:
        """Differentiate whole records.

        Parameters
        ----------
        y : ndarray, shape (T,) or (n, T)
            Uniformly sampled records.
        dt : float
            Sample period [s].

        Returns
        -------
        ndarray, shape (..., T, 3)
        """


class Soed(Differentiator):
    """Levant's second-order exact differentiator, eq. (18), sampled.

    Parameters
    ----------
    lipschitz : float
        ``L``, a bound on the jerk ``|f'''|`` of the signal [units of f per s³].
    discretization : {"implicit", "euler"}
        ``"implicit"`` (default, see the module docstring) or explicit Euler.
    gains : tuple of float
        Non-recursive gains ``(k1, k2, k3)``; default ``(2, 2.12, 1.1)``.
    """

    def __init__(
        self,
        *,
        lipschitz: float = 1.0,
        discretization: str = "implicit",
        gains: tuple[float, float, float] = NONRECURSIVE_GAINS,
    ) -> None:
        if not (lipschitz > 0 and math.isfinite(lipschitz)):
            raise UsageError(f"SOED Lipschitz constant must be positive, got {lipschitz}")
        if discretization not in METHODS:
            raise UsageError(f"unknown SOED discretization {discretization!r} (known: {', '.join(METHODS)})")
        if len(gains) != 3 or min(gains) <= 0:
            raise UsageError(f"SOED gains must be three positive numbers, got {gains}")
        self.lipschitz = float(lipschitz)
        self.discretization = discretization
        self.gains = tuple(float(g) for g in gains)
        self._z: np.ndarray | None = None

    def settings(self) -> np.ndarray:
        """Settings vector read by the compiled kernels."""
        st = np.empty(N_SETTINGS)
        st[S_L] = self.lipschitz
        st[S_METHOD] = METHODS[self.discretization]
        st[S_K1], st[S_K2], st[S_K3] = self.gains
        return st

    def to_dict(self) -> dict[str, object]:
        """Settings for provenance (logs, calibration files)."""
        return {
            "type": "soed",
            "lipschitz": self.lipschitz,
            "discretization": self.discretization,
            "gains": list(self.gains),
        }

    def reset(self, y0: np.ndarray) -> None:
        y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        self._z = np.zeros((y0.shape[0], 3))
        self._z[:, 0] = y0

    def step(self, y: np.ndarray, dt: float) -> np.ndarray:
        if self._z is None:
            raise UsageError("call reset() before step()")
        y = np.atleast_1d(np.asarray(y, dtype=float))
        st = self.settings()
        out = np.empty((y.shape[0], 3))
        for i in range(y.shape[0]):
            out[i] = soed_step(self._z[i], 0, float(y[i]), float(dt), st)
        return out

    def run(self, y: np.ndarray, dt: float) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        squeeze = y.ndim == 1
        f = np.ascontiguousarray(np.atleast_2d(y))
        out = _soed_run(f, float(dt), self.settings(), np.zeros((f.shape[0], 3)))
        return out[0] if squeeze else out
