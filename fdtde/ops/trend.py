"""Forecast of the leakage trend across nights: when will Ĉ_t reach the maintenance limit?

Rules (docs/nightly.md):

* A log already at or above the limit is reported as such ("limit exceeded in LOG on
  NIGHT"); nothing is forecast.
* The forecast line is fitted only over the trailing stretch of nights where the nightly
  median of Ĉ_t does not fall (a monotone trend), and after the last abrupt step inside it
  (a jump of more than :data:`STEP_SIGMAS` times the logs' σ(Ĉ_t) and more than half the
  stretch's whole rise): a repaired seal or a new leak starts a new trend.
* It needs at least :data:`MIN_POINTS` logs over two nights and a rising slope; the page
  says how many logs and nights it rests on.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

MIN_POINTS = 3
STEP_SIGMAS = 4.0


@dataclass(frozen=True)
class Forecast:
    """What the trend says about the maintenance limit.

    Attributes
    ----------
    text : str
        One sentence for the trend page.
    exceeded : tuple of (str, str), optional
        ``(log, night)`` of the first log at or above the limit.
    reach_day : float, optional
        Day (since the first night) the fitted line reaches the limit.
    first_night : str, optional
        First night of the stretch the line was fitted over.
    points : int
        Logs the fit rests on.
    nights : int
        Nights the fit rests on.
    slope, intercept : float, optional
        The fitted line, Ĉ_t per day and at day 0.
    """

    text: str
    exceeded: tuple[str, str] | None = None
    reach_day: float | None = None
    first_night: str | None = None
    points: int = 0
    nights: int = 0
    slope: float | None = None
    intercept: float | None = None


def forecast(
    nights: Sequence[str], logs: Sequence[str], x: np.ndarray, c: np.ndarray, sd: np.ndarray, limit: float
) -> Forecast:
    """Apply the rules of the module docstring.

    Parameters
    ----------
    nights : sequence of str
        Night (``YYYY-MM-DD``) of each log, in processing order.
    logs : sequence of str
        Name of each log.
    x : ndarray
        Day of each log since the first night.
    c, sd : ndarray
        Ĉ_t and σ(Ĉ_t) of each log [m³/(s·Pa½)].
    limit : float
        The maintenance limit of Ĉ_t.

    Returns
    -------
    Forecast
    """
    if len(c) == 0:
        return Forecast(text="No log yet.")
    over = np.flatnonzero(c >= limit)
    if over.size:
        i = int(over[0])
        return Forecast(
            text=f"Limit exceeded in {logs[i]} on {nights[i]}: Ĉ_t = {c[i]:.3g} against the "
            f"maintenance limit {limit:.3g}. Maintenance is due; no forecast.",
            exceeded=(logs[i], nights[i]),
        )
    order = sorted(set(nights))
    med = np.array([np.median(c[[n == k for n in nights]]) for k in order])
    start = len(order) - 1
    while start > 0 and med[start - 1] <= med[start]:
        start -= 1
    noise = float(np.median(sd)) if len(sd) else 0.0
    rise = med[-1] - med[start]
    for j in range(len(order) - 1, start, -1):  # the last abrupt step starts a new trend
        jump = med[j] - med[j - 1]
        if jump > STEP_SIGMAS * noise and jump > 0.5 * rise and j - 1 >= start:
            start = j
            break
    keep = np.isin(np.asarray(nights), order[start:])
    n_pts, n_nights = int(keep.sum()), len(order) - start
    rests = f"{n_pts} log(s) over {n_nights} night(s) since {order[start]}"
    if n_pts < MIN_POINTS or n_nights < 2:
        return Forecast(
            text=f"No forecast: the current monotone stretch of Ĉ_t has {rests}; at least "
            f"{MIN_POINTS} logs over 2 nights are needed.",
            first_night=order[start],
            points=n_pts,
            nights=n_nights,
        )
    k, b = np.polyfit(x[keep], c[keep], 1)
    if not k > 0:
        return Forecast(
            text=f"No rising trend of Ĉ_t over the current stretch ({rests}).",
            first_night=order[start],
            points=n_pts,
            nights=n_nights,
            slope=float(k),
            intercept=float(b),
        )
    reach = float((limit - b) / k)
    day0 = _dt.date.fromisoformat(order[0])
    when = day0 + _dt.timedelta(days=int(np.floor(reach)))
    return Forecast(
        text=f"At the trend of the last {rests} (a line fitted to those logs only), Ĉ_t "
        f"reaches the maintenance limit {limit:.3g} about {reach:.1f} days after "
        f"{order[0]} (around {when.isoformat()}).",
        reach_day=reach,
        first_night=order[start],
        points=n_pts,
        nights=n_nights,
        slope=float(k),
        intercept=float(b),
    )
