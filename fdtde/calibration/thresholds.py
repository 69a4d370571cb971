"""Thresholds from healthy window maxima: the max-margin, quantile and pot (GPD tail) rules.

See :mod:`fdtde.calibration.result` for what each method means and when to use it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde._util.errors import CalibrationError

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.calibration.result import CalibrationSettings

#: the pot method refuses a tail fit heavier than this GPD shape (above 0.5 the tail's variance is
#: infinite; measured: every calibration of reports/robustness on the bench plant has at most 0.40,
#: those the held-out bench variant refuses 0.78-1.35, with levels 5-48x beyond every healthy value)
MAX_GPD_SHAPE = 0.5
#: the pot method needs at least this many window maxima above its quantile level
MIN_EXCEEDANCES = 30


def window_maxima(
    time: np.ndarray, values: np.ndarray, window_s: float, start: float, *, period: float | None = None
) -> np.ndarray:
    """Maxima of ``values`` over complete non-overlapping windows starting at ``start``.

    Parameters
    ----------
    time : ndarray
        Sample times [s].
    values : ndarray
        The statistic.
    window_s : float
        Window [s].
    start : float
        Start of the first window [s].
    period : float, optional
        The sample period [s], when the caller knows it (many records of the same times); default
        the median step of ``time``.

    Returns
    -------
    ndarray
    """
    if period is None:
        period = float(np.median(np.diff(time))) if time.size > 1 else window_s
    tau = float(period)
    return WindowMaxima(window_s, start).push(time, values).result(tau)


class WindowMaxima:
    """:func:`window_maxima` of a record that comes in chunks (the same values however it is cut).

    Parameters
    ----------
    window_s : float
        Window [s].
    start : float
        Start of the first window [s].
    """

    def __init__(self, window_s: float, start: float) -> None:
        self.window_s, self.start = float(window_s), float(start)
        self._max = np.full(0, -np.inf)
        self._t_last: float | None = None

    def push(self, time: np.ndarray, values: np.ndarray) -> "WindowMaxima":
        """Add the next chunk's samples.

        Parameters
        ----------
        time, values : ndarray, shape (T,)

        Returns
        -------
        WindowMaxima
            ``self``.
        """
        keep = time >= self.start
        t, v = time[keep], values[keep]
        if t.size == 0:
            return self
        idx = np.floor((t - self.start) / self.window_s + 1e-9).astype(np.int64)
        top = int(idx[-1]) + 1
        if top > self._max.size:
            self._max = np.concatenate([self._max, np.full(max(top - self._max.size, self._max.size), -np.inf)])
        steps = np.diff(idx)
        if steps.size and steps.min() >= 0:  # time-ordered (every log): each window's samples are one run
            first = np.flatnonzero(np.concatenate([[True], steps > 0]))
            at = idx[first]
            self._max[at] = np.maximum(self._max[at], np.maximum.reduceat(v, first))
        else:
            np.maximum.at(self._max, idx, v)
        self._t_last = float(t[-1])
        return self

    def result(self, period: float) -> np.ndarray:
        """Maxima of the complete windows, given the record's sample period [s].

        Parameters
        ----------
        period : float

        Returns
        -------
        ndarray
        """
        if self._t_last is None:
            return np.empty(0)
        n_full = int(math.floor((self._t_last - self.start + period) / self.window_s + 1e-9))
        out = np.full(max(n_full, 0), -np.inf)
        m = min(out.size, self._max.size)
        out[:m] = self._max[:m]
        return out


def pot_threshold(maxima: np.ndarray, *, target_per_window: float, quantile: float) -> tuple[float, dict]:
    """Level exceeded by a window maximum with probability ``target_per_window`` (GPD tail fit).

    Parameters
    ----------
    maxima : ndarray
        Healthy window maxima of the statistic.
    target_per_window : float
        Exceedance probability per window.
    quantile : float
        Level above which maxima are fitted.

    Returns
    -------
    tuple
        The level and the fit's parameters.

    Raises
    ------
    CalibrationError
        Fewer than :data:`MIN_EXCEEDANCES` window maxima above the ``quantile`` level.
    """
    from scipy.stats import genpareto

    u = float(np.quantile(maxima, quantile))
    exc = maxima[maxima > u] - u
    if exc.size < MIN_EXCEEDANCES:
        raise CalibrationError(
            f"pot needs at least {MIN_EXCEEDANCES} window maxima above the "
            f"{quantile:g} quantile; the inputs give {exc.size} "
            f"({maxima.size} windows): add healthy data"
        )
    p_u = exc.size / maxima.size
    if target_per_window >= p_u:
        return float(np.quantile(maxima, 1.0 - target_per_window)), {"u": u, "p_u": p_u, "fit": "empirical"}
    shape, _, scale = genpareto.fit(exc, floc=0.0)
    level = u + float(genpareto.ppf(1.0 - target_per_window / p_u, shape, loc=0.0, scale=scale))
    return level, {
        "u": u,
        "p_u": p_u,
        "gpd_shape": float(shape),
        "gpd_scale": float(scale),
        "exceedances": int(exc.size),
    }


def tail_refusal(fit: dict[str, Any], wmax: np.ndarray, level: float, target_far_per_hour: float) -> str | None:
    """Why a peaks-over-threshold level cannot be trusted, or None: a tail heavier than :data:`MAX_GPD_SHAPE`.

    A tail this heavy (infinite variance) is a mixture — rare healthy events far above the rest,
    which the fit extrapolates without bound — and its level is no false-alarm rate. The one rule
    for calibrations (:func:`threshold_from_maxima` refuses) and sweeps (which mark the level).

    Parameters
    ----------
    fit : dict
        :func:`pot_threshold`'s fit (``gpd_shape``).
    wmax : ndarray
        The window maxima it was fitted on.
    level : float
        The level it gave (with any margin).
    target_far_per_hour : float
        The rate asked for.

    Returns
    -------
    str or None
    """
    shape = fit.get("gpd_shape")
    if shape is None or not shape > MAX_GPD_SHAPE:
        return None
    top = float(np.max(wmax))
    return (
        f"pot: the healthy window maxima have a heavy tail (GPD shape {shape:.2f} > {MAX_GPD_SHAPE:g}: rare "
        f"events far above the rest); the level for {target_far_per_hour:g} false alarms per hour, "
        f"{level:.4g}, lies {level / top:.3g}x beyond the largest healthy value {top:.4g} and is not trusted"
    )


def threshold_from_maxima(
    method: str, s: "CalibrationSettings", peaks: list[float], wmax: np.ndarray, healthy_s: float
) -> tuple[float, dict[str, Any]]:
    """μ and the expected false-alarm information from run peaks and window maxima of ``z``.

    Parameters
    ----------
    method : str
        Calibration method.
    s : CalibrationSettings
        Its settings.
    peaks : list of float
        Per-run maxima.
    wmax : ndarray
        Window maxima.
    healthy_s : float
        Healthy signal after settling [s].

    Returns
    -------
    tuple
        ``(mu, expected)``.
    """
    expected: dict[str, Any] = {}
    margin, window_s = s.resolved()
    if method == "max-margin":
        if healthy_s < s.min_healthy_s:
            raise CalibrationError(
                f"max-margin needs at least {s.min_healthy_s:g} s of healthy signal "
                f"after the first {s.settle_s:g} s; got {healthy_s:.1f} s"
            )
        mu = margin * max(peaks)
        expected["note"] = (
            "above every healthy sample seen; the false-alarm rate is not "
            "estimated by this method (use quantile or pot, and more healthy data)"
        )
    elif method == "quantile":
        need = int(math.ceil(1.0 / (1.0 - s.quantile) - 1e-9))
        if wmax.size < need:
            raise CalibrationError(
                f"quantile q = {s.quantile:g} needs at least {need} windows of "
                f"{window_s:g} s; the inputs give {wmax.size}"
            )
        mu = margin * float(np.quantile(wmax, s.quantile))
        p_exceed = float(np.mean(wmax > mu))
        expected.update(
            window_exceedance=p_exceed,
            far_per_hour=p_exceed * 3600.0 / window_s,
            note="fraction of healthy calibration windows above mu, as a rate",
        )
    else:
        p = s.target_far_per_hour * window_s / 3600.0
        try:
            level, fit = pot_threshold(wmax, target_per_window=p, quantile=s.pot_quantile)
        except CalibrationError as exc:  # say it in hours of healthy data
            need_h = MIN_EXCEEDANCES / (1.0 - s.pot_quantile) * window_s / 3600.0
            base = exc.message.replace(": add healthy data", "")
            raise CalibrationError(
                f"{base}; the inputs hold {healthy_s / 3600.0:.2f} h of healthy signal and pot "
                f"needs about {need_h:.2f} h (windows of {window_s:g} s): add "
                f"{max(0.0, need_h - healthy_s / 3600.0):.2f} h of healthy logs"
            ) from None
        refusal = tail_refusal(fit, wmax, margin * level, s.target_far_per_hour)
        if refusal:
            raise CalibrationError(
                refusal + ": find the events (fdtde residual), take another detector "
                '(--detector auto; detector="auto" in Python) or --method max-margin (method="max-margin")'
            )
        mu = margin * level
        expected.update(
            far_per_hour=s.target_far_per_hour,
            window_exceedance=p,
            fit=fit,
            note="generalized Pareto tail of healthy window maxima",
        )
    if not (math.isfinite(mu) and mu > 0):
        raise CalibrationError(f"calibration gave mu = {mu}; the healthy statistic is all zero or invalid")
    return float(mu), expected
