"""Per-signal limits learned from healthy windows: noise floor and ceiling, spike size, physical range.

A reading whose sample-to-sample noise falls below :attr:`SignalLimits.noise_floor` holds one value
(a dead or stuck sensor); above :attr:`SignalLimits.noise_ceiling` its noise changed; a sample
further than :attr:`SignalLimits.spike_limit` from the median of its neighbours is a spike (or a
drop-out); a window mean below ``low − margin`` is below the range the healthy logs covered by more
than the sensor's healthy spread (a pressure below the circuit's floor: tank, or a pump circuit's
charge level), and one above ``high + margin_high`` grossly above it (a quarter of the healthy span:
a pressure's upper side carries the load, which a later log may raise). Every limit comes from the
healthy windows with a margin; a
limit the healthy logs cannot support (a position that holds one value at rest, so its noise
floor is 0) is None, and said (:meth:`fdtde.sensors.model.SensorModel.blind_spots`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: dead or stuck: the noise below this share of the least healthy window noise
FLOOR_SHARE = 0.3
#: a changed noise level: above this factor of the largest healthy window noise
CEILING_FACTOR = 2.0
#: a spike: beyond this factor of the largest healthy spike
SPIKE_FACTOR = 1.5
#: the range margin, in units of the signal's median sample noise
RANGE_NOISE = 3.0
#: the range margin, at least this share of the healthy span
RANGE_SPAN = 0.02
#: above the healthy range (a pressure's upper side carries the load, a command's the run's moves),
#: a reading must be beyond this share of the healthy span; below a non-pressure signal's too
RANGE_SPAN_HIGH = 0.25
#: a flat reading within this share of the healthy span of zero is "dead", not "stuck"
DEAD_SPAN = 0.01

#: the signal's name as users see it (maps and ``--json``)
DISPLAY = {"p1": "P1", "p2": "P2"}
#: what each kind of signal is, for a finding's name
PREFIX = {"p1": "pressure-sensor", "p2": "pressure-sensor", "y": "position-sensor", "u": "command-signal"}


def display_name(signal: str) -> str:
    """The signal's name as users see it (``p1`` → ``P1``).

    Parameters
    ----------
    signal : str

    Returns
    -------
    str
    """
    return DISPLAY.get(signal, signal)


def fault_prefix(signal: str) -> str:
    """The first part of a sensor fault's name (``pressure-sensor``, ``speed-sensor``, ...).

    Parameters
    ----------
    signal : str

    Returns
    -------
    str
    """
    if signal in PREFIX:
        return PREFIX[signal]
    if "speed" in signal:
        return "speed-sensor"
    return "sensor"


@dataclass(frozen=True)
class SignalLimits:
    """What a healthy reading of one signal looks like, in its SI unit.

    Attributes
    ----------
    signal : str
        Internal name (``p1``, ``y``, ``aux_speed``...).
    windows : int
        Healthy windows the limits rest on.
    noise_median : float
        Median window noise.
    noise_floor, noise_ceiling : float or None
        Below / above: a dead-or-stuck reading / a changed noise level (None: not checkable).
    spike_limit : float or None
        A sample this far from its neighbours' median is a spike.
    low, high : float
        Least and largest healthy window mean (for a pressure, widened to the circuit's floor and
        ceiling: :func:`fdtde.sensors.model.fit_sensor_model`).
    margin : float
        How far below ``low`` a window mean must be to be out of range.
    margin_high : float
        How far above ``high``.
    dead_band : float
        A flat reading this close to zero (or below the range) is a dead sensor, else a stuck one
        (:data:`DEAD_SPAN` of the healthy span).
    """

    signal: str
    windows: int
    noise_median: float
    noise_floor: float | None
    noise_ceiling: float | None
    spike_limit: float | None
    low: float
    high: float
    margin: float
    margin_high: float
    dead_band: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the attributes by name."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "SignalLimits":
        """From :meth:`to_dict`.

        Parameters
        ----------
        d : dict

        Returns
        -------
        SignalLimits
        """
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


def fit_limits(signal: str, mean: np.ndarray, noise: np.ndarray, spike: np.ndarray) -> SignalLimits | None:
    """The limits of one signal from its healthy windows (None: fewer than 10 windows).

    Parameters
    ----------
    signal : str
        Internal name.
    mean, noise, spike : ndarray, shape (W,)
        The healthy windows' features (:mod:`fdtde.sensors.features`).

    Returns
    -------
    SignalLimits or None
    """
    ok = np.isfinite(mean) & np.isfinite(noise) & np.isfinite(spike)
    mean, noise, spike = mean[ok], noise[ok], spike[ok]
    if mean.size < 10:
        return None
    n_min, n_max, n_med = float(noise.min()), float(noise.max()), float(np.median(noise))
    floor = FLOOR_SHARE * n_min if n_min > 0 else None
    ceiling = CEILING_FACTOR * n_max if n_max > 0 else None
    s_max = float(spike.max())
    # spikes only on a reading with noise in every window (on a quantized one a step is a "spike")
    spike_limit = SPIKE_FACTOR * s_max if s_max > 0 and floor is not None else None
    low, high = float(mean.min()), float(mean.max())
    margin = max(RANGE_NOISE * n_med, RANGE_SPAN * (high - low))
    if not math.isfinite(margin) or margin <= 0:
        margin = max(abs(high), abs(low), 1.0) * RANGE_SPAN
    wide = RANGE_SPAN_HIGH * (high - low)
    margin_high = max(margin, wide)
    if signal not in ("p1", "p2"):  # a command or a speed: only a gross departure is out of range
        margin = max(margin, wide)
    return SignalLimits(
        signal,
        int(mean.size),
        n_med,
        floor,
        ceiling,
        spike_limit,
        low,
        high,
        float(margin),
        float(margin_high),
        DEAD_SPAN * (high - low),
    )
