"""Whitening of the residual equations against a healthy segment, and the bank's least-squares fit.

:func:`whitening` learns, per equation, what a healthy segment says (its nuisance regression on
``[1, ẏ, tanh(ẏ/friction_v)]``, its spread, its autocorrelation); :func:`apply_whitening` removes it
from another stretch — of the same log (:func:`fdtde.diagnosis.bank.fit_bank`) or of another log of
the same bench (:mod:`fdtde.diagnosis.separation`) — and divides by the spread; :func:`fit_whitened`
fits every fault hypothesis, one size for all stretches, and scores it (GLR with a BIC penalty).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.diagnosis.equations import EQUATIONS
from fdtde.diagnosis.settings import DEFAULT, DiagnosisSettings
from fdtde.diagnosis.signatures import signature_columns, signatures
from fdtde.model.faults import UNITS

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.diagnosis.equations import EquationResiduals
    from fdtde.model.params import EhaParams

#: the chamber-level equation's column: it detects, it does not isolate (fit_bank)
LEVEL = EQUATIONS.index("chamber_level")

PHYSICAL = {
    "internal-leakage": (0.0, np.inf),
    "external-leakage": (0.0, np.inf),
    "valve-gain-loss": (0.0, 1.0),
    "supply-pressure-drop": (0.0, 1.0),
    "friction-increase": (0.0, np.inf),
    "pressure-sensor-bias": (-np.inf, np.inf),
    "position-sensor-drift": (-np.inf, np.inf),
}


def nuisance(res: EquationResiduals, sl: slice, friction_v: float) -> np.ndarray:
    """What a healthy bench adds to the model, per sample of ``sl``: ``[1, ẏ, tanh(ẏ/friction_v)]``.

    Parameters
    ----------
    res : EquationResiduals
        The log's residual equations.
    sl : slice
        Its samples.
    friction_v : float
        Speed scale of the Coulomb term [m/s].

    Returns
    -------
    ndarray, shape (n, 3)
    """
    v = res.v[sl]
    return np.column_stack([np.ones_like(v), v, np.tanh(v / friction_v)])


def _ar1_factor(e: np.ndarray) -> float:
    if e.size < 3:
        return 1.0
    rho = float(np.corrcoef(e[:-1], e[1:])[0, 1])
    rho = min(max(rho, 0.0), 0.999)
    return (1.0 - rho) / (1.0 + rho)


@dataclass(frozen=True)
class Whitening:
    """What a healthy segment says about each residual equation (:func:`whitening`).

    Attributes
    ----------
    coef : ndarray, shape (E, 3)
        The segment's nuisance regression per equation (:func:`nuisance`'s columns).
    sd : ndarray, shape (E,)
        Its residual spread (floored).
    ar1 : ndarray, shape (E,)
        The AR(1) effective-sample factor of each equation.
    active : ndarray of bool, shape (E,)
        Equations the log has (eq. 6's logs have no chamber equations).
    """

    coef: np.ndarray
    sd: np.ndarray
    ar1: np.ndarray
    active: np.ndarray


def whitening(res: EquationResiduals, base: slice, settings: DiagnosisSettings = DEFAULT) -> Whitening:
    """The healthy segment ``base``'s nuisance regression, spread and autocorrelation per equation.

    Parameters
    ----------
    res : EquationResiduals
        :func:`~fdtde.diagnosis.equations.residual_equations` of the log.
    base : slice
        The healthy segment.
    settings : DiagnosisSettings
        The bank's settings (``sd_floor``, ``friction_v``).

    Returns
    -------
    Whitening
    """
    Xb = nuisance(res, base, settings.friction_v)
    E = len(EQUATIONS)
    coef, sd, ar1, active = np.zeros((E, Xb.shape[1])), np.ones(E), np.ones(E), np.zeros(E, dtype=bool)
    for j in range(E):
        rb = res.r[base, j]
        coef[j], *_ = np.linalg.lstsq(Xb, rb, rcond=None)
        eb = rb - Xb @ coef[j]
        # a piston at rest makes a residual all but constant (the position is quantized): floor the
        # spread at settings.sd_floor of the equation's robust scale over the whole log
        full = res.r[:, j]
        floor = settings.sd_floor * 1.4826 * float(np.median(np.abs(full - np.median(full))))
        sd[j] = max(float(np.std(eb)), floor) or 1.0
        active[j] = bool(np.any(full))  # an equation the log cannot have (eq. 6's chamber rate): inactive
        if active[j]:
            ar1[j] = _ar1_factor(eb / sd[j])
    return Whitening(coef, sd, ar1, active)


class _Whitened(Mapping):
    """Whitened signatures made when asked for, one at a time (a scan over a long stretch holds one, not seven)."""

    def __init__(self, sigs: Mapping[str, np.ndarray], sl: slice, W: np.ndarray) -> None:
        self._sigs, self._sl, self._W = sigs, sl, W

    def __getitem__(self, name: str) -> np.ndarray:
        return self._sigs[name][self._sl] * self._W[:, :, None]

    def parts(self, name: str) -> tuple[list[tuple[np.ndarray, ...]], np.ndarray]:
        """Signature ``name`` before whitening, per column and equation, and its weight: ``self[name] = s·W``.

        What the compiled scan takes (:mod:`fdtde.diagnosis.scan_kernel`): it whitens sample by sample.
        """
        return signature_columns(self._sigs, name, self._sl), self._W

    def __iter__(self) -> Iterator[str]:
        return iter(self._sigs)

    def __len__(self) -> int:
        return len(self._sigs)


def apply_whitening(
    w: Whitening,
    res: EquationResiduals,
    sl: slice,
    sigs: Mapping[str, np.ndarray],
    settings: DiagnosisSettings = DEFAULT,
    *,
    lazy: bool = False,
) -> tuple[np.ndarray, Mapping[str, np.ndarray], float]:
    """Residual change and signatures of ``res`` over ``sl``, whitened by ``w`` (:func:`whiten`).

    ``res`` may be another log of the same bench than the one ``w`` was learned on (a separation
    experiment recorded after the alarm, :mod:`fdtde.diagnosis.separation`).

    Parameters
    ----------
    w : Whitening
        The healthy segment's regression and spreads.
    res : EquationResiduals
        The log judged.
    sl : slice
        Its samples judged.
    sigs : dict
        :func:`~fdtde.diagnosis.signatures.signatures` of ``res``.
    settings : DiagnosisSettings
        The bank's settings.
    lazy : bool
        Whiten each signature when ``cols`` is asked for it (the same values; memory for one at a
        time: the bank's scan over a calibration's long stretches).

    Returns
    -------
    y : ndarray, shape (n, E)
    cols : mapping of str to ndarray, shape (n, E, k)
    n_eff_per_sample : float
    """
    Xw = nuisance(res, sl, settings.friction_v)
    n = sl.stop - sl.start
    E = len(EQUATIONS)
    y = np.zeros((n, E))
    W = np.zeros((n, E))
    c_sum = 0.0
    for j in range(E):
        if not w.active[j]:
            continue
        # per sample: the healthy spread, and where the equation's model error grows with the
        # operating point (res.model_error), that too
        W[:, j] = np.sqrt(w.ar1[j]) / np.sqrt(w.sd[j] ** 2 + res.model_error[sl, j] ** 2)
        y[:, j] = (res.r[sl, j] - Xw @ w.coef[j]) * W[:, j]
        c_sum += float(w.ar1[j])
    if lazy:
        return y, _Whitened(sigs, sl, W), c_sum
    cols = {name: s[sl] * W[:, :, None] for name, s in sigs.items()}
    return y, cols, c_sum


def whiten(
    res: EquationResiduals,
    plant: EhaParams,
    base: slice,
    sl: slice,
    sigs: Mapping[str, np.ndarray] | None = None,
    settings: DiagnosisSettings = DEFAULT,
    *,
    lazy: bool = False,
):
    """Residual change and signatures over ``sl``, whitened against the healthy segment ``base``.

    Per equation: the healthy segment's nuisance regression is removed, and the result and every
    signature divided by the healthy spread (floored; with the equation's per-sample model error
    added) and multiplied by the square root of the AR(1) effective-sample factor
    (:func:`whitening`, then :func:`apply_whitening`).

    Parameters
    ----------
    res : EquationResiduals
        :func:`~fdtde.diagnosis.equations.residual_equations` of the log.
    plant : EhaParams
        The model.
    base, sl : slice
        Sample ranges: healthy, and judged.
    sigs : dict, optional
        :func:`~fdtde.diagnosis.signatures.signatures` of ``res``, when already computed.
    settings : DiagnosisSettings
        The bank's settings (``sd_floor``, ``friction_v``).
    lazy : bool
        As :func:`apply_whitening`.

    Returns
    -------
    y : ndarray, shape (n, E)
    cols : mapping of str to ndarray, shape (n, E, k)
    n_eff_per_sample : float
    """
    sigs = sigs if sigs is not None else signatures(res, plant)
    return apply_whitening(whitening(res, base, settings), res, sl, sigs, settings, lazy=lazy)


def fit_whitened(
    parts: list[tuple[np.ndarray, Mapping[str, np.ndarray]]], n_eff: float, settings: DiagnosisSettings = DEFAULT
) -> list[dict[str, Any]]:
    """Fit every hypothesis, one size for all ``parts``, to whitened residual changes (unsorted).

    Parameters
    ----------
    parts : list of (y, cols)
        :func:`apply_whitening`'s ``y`` and ``cols`` of each stretch fitted together (one window of
        one log, or a window and a separation experiment, :mod:`fdtde.diagnosis.separation`).
    n_eff : float
        Effective sample count of all parts (the BIC penalty's ``n``).
    settings : DiagnosisSettings
        The bank's settings (``ci_z``).

    Returns
    -------
    list of dict
        Per hypothesis ``fault, size, size_ci95, unit, score, explained, physical``.
    """
    ys: list[np.ndarray] = []
    stacks: dict[str, list[np.ndarray]] = {}
    for yw, colw in parts:
        # the chamber level detects (bank_scores) but does not isolate: it moves by megapascals under a
        # supply drop or a leak to tank, and its weight would drown the equations that tell those two
        # apart (a 0.4 supply drop then scored within 0.5 % of a leak); the bias is named by the others
        yw[:, LEVEL] = 0.0
        ys.append(yw.T.ravel())
        for name, cw in colw.items():
            cw[:, LEVEL, :] = 0.0
            stacks.setdefault(name, []).append(np.concatenate([cw[:, j, :] for j in range(cw.shape[1])], axis=0))
    y = np.concatenate(ys)
    ssr0 = float(y @ y)
    out = []
    for name, blocks in stacks.items():
        S = np.concatenate(blocks, axis=0)
        keep = np.any(S != 0.0, axis=0)
        if not keep[0]:
            continue
        S = S[:, keep]
        theta, *_ = np.linalg.lstsq(S, y, rcond=None)
        e = y - S @ theta
        glr = ssr0 - float(e @ e)
        cov = np.linalg.pinv(S.T @ S)
        se = float(np.sqrt(max(cov[0, 0], 0.0)))
        size = float(theta[0])
        lo, hi = PHYSICAL[name]
        physical = lo < size < hi
        if name == "friction-increase":  # reported as the factor k
            z = settings.ci_z
            size, lo_ci, hi_ci = 1.0 + size, 1.0 + size - z * se, 1.0 + size + z * se
        else:
            lo_ci, hi_ci = size - settings.ci_z * se, size + settings.ci_z * se
        out.append(
            {
                "fault": name,
                "size": size,
                "size_ci95": [lo_ci, hi_ci],
                "unit": UNITS[name],
                "score": glr - S.shape[1] * np.log(max(n_eff, 2.0)),
                "explained": glr / ssr0 if ssr0 else 0.0,
                "physical": bool(physical),
            }
        )
    return out


def judged(
    res: EquationResiduals, sl: slice, motion: np.ndarray, plant: EhaParams, settings: DiagnosisSettings
) -> np.ndarray:
    """Per sample of ``sl`` and equation, 1.0 where the bank may judge it (else 0.0).

    The mechanics need only ``motion`` (a saturated command still says what the friction does); the
    hydraulics and the chamber equations also the valve in its range: not saturated
    (``settings.saturation`` of ``u_max``) and enough pressure drop across the metering land
    (``settings.valve_min_drop`` of the supply), where the orifice model holds.

    Parameters
    ----------
    res : EquationResiduals
        The log's residual equations.
    sl : slice
        Its samples.
    motion : ndarray of bool
        Where the motion is judged (per sample of ``sl``).
    plant : EhaParams
        The model (``P_s``, ``u_max``).
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    ndarray, shape (n, 4)
    """
    valve = (res.sq[sl] ** 2 > settings.valve_min_drop * plant.P_s) & (
        np.abs(res.u_e[sl]) < settings.saturation * plant.u_max
    )
    return np.column_stack([motion, motion & valve, motion & valve, motion & valve]).astype(float)
