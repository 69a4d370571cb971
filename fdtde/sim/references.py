"""Reference profiles: the paper's sine and the motions benches run (multisine, holds, point-to-point).

Every profile gives ``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at the sample times (the FTC needs the jerk of
the reference, eq. 31), analytically, so the controller sees exact derivatives:

``sine``
    ``offset + A·sin(2π·f·t + φ)``: the paper's ``20 sin(0.2πt − π/2)`` mm by default.
``multisine``
    A sum of sines at ``frequencies`` with Schroeder phases (a low crest factor), scaled so
    the peak position is at most ``A`` and the peak speed at most ``v_max``: a broadband motion.
``trapezoid``
    Moves between ``−A`` and ``+A`` with holds in between: each move is the septic
    ``s(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷`` (zero velocity, acceleration and jerk at both ends,
    so jerk-limited), as long as the peak-speed limit ``v_max`` needs; holds last ``hold_s``.
``pick-and-place``
    The same moves between seeded random targets within ``±A``, each move's duration set by
    the peak-speed limit ``v_max`` (the septic's peak speed is ``2.1875·distance/duration``),
    seeded random holds between ``hold_s`` and ``2·hold_s``.
``csv``
    A user's reference ``t, y_d`` [s, m] from a CSV file, interpolated onto the samples and
    differentiated by a zero-phase Savitzky–Golay filter (0.1 s).

The defaults stay within what the paper's plant can follow: its valve and ram hold the
paper's sine (peak speed 12.6 mm/s) at about 10 MPa of load pressure, so speeds are limited to
10 mm/s and travel to ±15 mm (a bench's own limits go in the arguments).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fdtde._util.errors import InputError, UsageError

#: peak speed of the septic move s(τ) per unit distance and unit duration (at τ = 1/2)
SEPTIC_PEAK_SPEED = 2.1875


class Reference:
    """A position reference; subclasses give its derivatives at sample times."""

    def derivatives(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at times ``t`` [s]; shape ``(len(t), 4)``, SI units.

        Parameters
        ----------
        t : ndarray
            Sample times [s].

        Returns
        -------
        ndarray, shape (T, 4)
        """
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """Plain dictionary for a log's metadata (:func:`reference_from_dict` reads it back)."""
        raise NotImplementedError


@dataclass(frozen=True)
class SineReference(Reference):
    """``y_d = offset + amplitude·sin(ω·t + phase)`` with ``ω = 2π·frequency``."""

    amplitude: float = 0.020
    frequency: float = 0.1
    phase: float = -math.pi / 2
    offset: float = 0.0

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at times ``t``; shape (len(t), 4)."""
        w = 2 * math.pi * self.frequency
        a = w * np.asarray(t, dtype=float) + self.phase
        s, c = np.sin(a), np.cos(a)
        A = self.amplitude
        return np.stack([self.offset + A * s, A * w * c, -A * w * w * s, -A * w**3 * c], axis=1)

    def to_dict(self) -> dict[str, float | str]:
        """Plain dictionary for metadata."""
        return {
            "type": "sine",
            "amplitude_m": self.amplitude,
            "frequency_hz": self.frequency,
            "phase_rad": self.phase,
            "offset_m": self.offset,
        }


@dataclass(frozen=True)
class MultisineReference(Reference):
    """Sum of sines with Schroeder phases, peak position ``amplitude``.

    Parameters
    ----------
    amplitude : float
        Largest |y_d − offset| [m].
    frequencies : tuple of float
        Component frequencies [Hz], equal amplitudes.
    v_max : float
        Largest speed [m/s].
    fade_s : float
        The sum is faded in over this time by the septic ramp, so the motion starts at rest
        (started moving, the paper's FTC falls into a ±10 V limit cycle it never leaves:
        1.7 mm RMS error against 0.009 mm faded in, measured on the paper preset).
    offset : float
        Mean position [m].
    """

    amplitude: float = 0.015
    frequencies: tuple[float, ...] = (0.05, 0.11, 0.19, 0.31, 0.53)
    v_max: float = 0.010
    fade_s: float = 2.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if not self.frequencies or min(self.frequencies) <= 0:
            raise UsageError("multisine needs positive frequencies")

    def _parts(self) -> tuple[np.ndarray, np.ndarray, float]:
        f = np.asarray(self.frequencies, dtype=float)
        k = np.arange(1, f.size + 1)
        phases = -np.pi * k * (k - 1) / f.size  # Schroeder: a low crest factor
        period = 100.0 / float(np.gcd.reduce(np.round(f * 100).astype(int)))  # common period [s]
        grid = np.linspace(0.0, period, 40001)
        arg = 2 * np.pi * np.outer(grid, f) + phases
        peak = float(np.max(np.abs(np.sin(arg).sum(axis=1))))
        peak_v = float(np.max(np.abs((2 * np.pi * f * np.cos(arg)).sum(axis=1))))
        return 2 * np.pi * f, phases, min(self.amplitude / peak, self.v_max / peak_v)

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at times ``t``; shape (len(t), 4)."""
        w, ph, a = self._parts()
        t = np.asarray(t, dtype=float)
        arg = np.outer(t, w) + ph
        s, c = np.sin(arg), np.cos(arg)
        m = np.stack([a * s.sum(1), a * (w * c).sum(1), -a * (w**2 * s).sum(1), -a * (w**3 * c).sum(1)], axis=1)
        if self.fade_s > 0:  # product rule with the ramp r(t) = s(t / fade_s)
            r = septic_blend(t / self.fade_s)
            r[:, 1:] /= np.array([self.fade_s, self.fade_s**2, self.fade_s**3])
            m = np.stack(
                [
                    r[:, 0] * m[:, 0],
                    r[:, 1] * m[:, 0] + r[:, 0] * m[:, 1],
                    r[:, 2] * m[:, 0] + 2 * r[:, 1] * m[:, 1] + r[:, 0] * m[:, 2],
                    r[:, 3] * m[:, 0] + 3 * r[:, 2] * m[:, 1] + 3 * r[:, 1] * m[:, 2] + r[:, 0] * m[:, 3],
                ],
                axis=1,
            )
        m[:, 0] += self.offset
        return m

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary for metadata."""
        return {
            "type": "multisine",
            "amplitude_m": self.amplitude,
            "frequencies_hz": list(self.frequencies),
            "v_max_m_s": self.v_max,
            "fade_s": self.fade_s,
            "offset_m": self.offset,
        }


def septic_blend(tau: np.ndarray) -> np.ndarray:
    """``s, s', s'', s'''`` of ``35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷`` on ``[0, 1]``.

    Parameters
    ----------
    tau : ndarray
        Normalized time (clipped to [0, 1]).

    Returns
    -------
    ndarray, shape (len, 4)
    """
    x = np.clip(tau, 0.0, 1.0)
    s = x**4 * (35 - 84 * x + 70 * x**2 - 20 * x**3)
    d1 = 140 * x**3 * (1 - x) ** 3
    d2 = 420 * x**2 * (1 - x) ** 2 * (1 - 2 * x)
    d3 = 840 * x * (1 - x) * (1 - 5 * x + 5 * x**2)
    inside = (tau > 0) & (tau < 1)
    return np.stack([s, d1 * inside, d2 * inside, d3 * inside], axis=1)


@dataclass(frozen=True)
class PointToPointReference(Reference):
    """Jerk-limited moves between positions, with holds (trapezoid and pick-and-place profiles).

    Parameters
    ----------
    positions : tuple of float
        The start position, then each move's target [m].
    moves : tuple of float
        Duration of each move [s] (one per target).
    holds : tuple of float
        Hold before each move [s] (one per target); the last target is held to the end.
    kind : str
        ``trapezoid``, ``pick-and-place`` or ``separation`` (:mod:`fdtde.experiments.separation`; for the metadata).
    seed : int, optional
        The seed that drew a pick-and-place profile.
    """

    positions: tuple[float, ...]
    moves: tuple[float, ...]
    holds: tuple[float, ...]
    kind: str = "trapezoid"
    seed: int | None = None

    def __post_init__(self) -> None:
        if not (len(self.positions) == len(self.moves) + 1 == len(self.holds) + 1):
            raise UsageError("point-to-point reference: one move and one hold per target")
        if min(self.moves, default=1.0) <= 0 or min(self.holds, default=0.0) < 0:
            raise UsageError("point-to-point reference: moves must last > 0 s, holds >= 0 s")

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at times ``t``; shape (len(t), 4)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 4))
        out[:, 0] = self.positions[0]
        start = 0.0
        for k, (m, h) in enumerate(zip(self.moves, self.holds)):
            start += h
            d = self.positions[k + 1] - self.positions[k]
            sel = t >= start
            sp = septic_blend((t[sel] - start) / m)
            scale = np.array([d, d / m, d / m**2, d / m**3])
            out[sel, 0] = self.positions[k] + sp[:, 0] * scale[0]
            out[sel, 1:] = sp[:, 1:] * scale[1:]
            start += m
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary for metadata."""
        return {
            "type": self.kind,
            "positions_m": list(self.positions),
            "moves_s": list(self.moves),
            "holds_s": list(self.holds),
            "seed": self.seed,
        }


def trapezoid(
    *, amplitude: float = 0.010, v_max: float = 0.010, hold_s: float = 1.5, duration_s: float = 30.0
) -> PointToPointReference:
    """Moves between ``−amplitude`` and ``+amplitude`` with holds, filling ``duration``.

    Parameters
    ----------
    amplitude : float
        Half the travel [m].
    v_max : float
        Peak speed of a move [m/s] (sets its duration).
    hold_s : float
        Hold at each end [s].
    duration_s : float
        Length of the run [s].

    Returns
    -------
    PointToPointReference
    """
    move_s = SEPTIC_PEAK_SPEED * 2 * amplitude / v_max
    n = max(1, int(duration_s // (move_s + hold_s)) + 1)
    pos = [-amplitude] + [(amplitude if k % 2 == 0 else -amplitude) for k in range(n)]
    return PointToPointReference(positions=tuple(pos), moves=(move_s,) * n, holds=(hold_s,) * n, kind="trapezoid")


def pick_and_place(
    *,
    seed: int = 0,
    amplitude: float = 0.015,
    v_max: float = 0.010,
    hold_s: float = 0.5,
    min_move_s: float = 0.4,
    duration_s: float = 30.0,
) -> PointToPointReference:
    """Seeded random targets within ``±amplitude``, moves at most ``v_max`` fast, random holds.

    Parameters
    ----------
    seed : int
        Draws the targets and holds.
    amplitude : float
        Targets lie in ``[−amplitude, amplitude]`` [m].
    v_max : float
        Peak speed of a move [m/s].
    hold_s : float
        Holds are drawn in ``[hold_s, 2·hold_s]`` [s].
    min_move_s : float
        Shortest move [s].
    duration_s : float
        Length of the run [s].

    Returns
    -------
    PointToPointReference
    """
    rng = np.random.default_rng(seed)
    pos, moves, holds, t = [0.0], [], [], 0.0
    while t < duration_s:
        target = float(rng.uniform(-amplitude, amplitude))
        m = max(min_move_s, SEPTIC_PEAK_SPEED * abs(target - pos[-1]) / v_max)
        h = float(rng.uniform(hold_s, 2 * hold_s))
        pos.append(target)
        moves.append(m)
        holds.append(h)
        t += m + h
    return PointToPointReference(
        positions=tuple(pos), moves=tuple(moves), holds=tuple(holds), kind="pick-and-place", seed=int(seed)
    )


@dataclass(frozen=True)
class CsvReference(Reference):
    """A user's reference from a CSV file with columns ``t`` [s] and ``y_d`` [m].

    Parameters
    ----------
    path : str
        The CSV file.
    """

    path: str
    _data: tuple = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        import pandas as pd

        p = Path(self.path)
        if not p.is_file():
            raise InputError("no such reference file", path=p)
        try:
            df = pd.read_csv(p, comment="#")
        except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise InputError(f"not a readable CSV reference ({exc})", path=p) from None
        if not {"t", "y_d"} <= set(df.columns):
            raise InputError(
                f"a reference CSV needs columns t [s] and y_d [m] (it has: {', '.join(map(str, df.columns))})", path=p
            )
        t, y = df["t"].to_numpy(float), df["y_d"].to_numpy(float)
        if t.size < 10 or not (np.isfinite(t).all() and np.isfinite(y).all()) or (np.diff(t) <= 0).any():
            raise InputError("the reference needs at least 10 finite samples with increasing t", path=p)
        if np.max(np.abs(y)) > 1.0:
            raise InputError(f"y_d peaks at {np.max(np.abs(y)):.4g}: give it in metres", path=p)
        object.__setattr__(self, "_data", (tuple(t), tuple(y)))

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at times ``t`` (held at the ends); shape (len(t), 4)."""
        from fdtde._util.savgol import savgol_filter

        t = np.asarray(t, dtype=float)
        tt, yy = (np.asarray(a) for a in self._data)
        y = np.interp(t, tt, yy)
        if t.size < 9:
            return np.column_stack([y, np.zeros((t.size, 3))])
        dt = float(np.median(np.diff(t)))
        w = max(7, int(round(0.1 / dt)) | 1)  # 0.1 s, odd
        if w > t.size:
            w = t.size if t.size % 2 == 1 else t.size - 1
        return np.stack([y] + [savgol_filter(y, w, 4, deriv=d, delta=dt) for d in (1, 2, 3)], axis=1)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary for metadata."""
        return {"type": "csv", "path": str(self.path)}


PROFILES = ("sine", "multisine", "trapezoid", "pick-and-place")


def make_reference(profile: str, *, duration_s: float = 30.0, seed: int = 0) -> Reference:
    """A reference by name: one of :data:`PROFILES`, or ``csv:FILE``.

    Parameters
    ----------
    profile : str
        ``sine`` (the paper's), ``multisine``, ``trapezoid``, ``pick-and-place`` or ``csv:FILE``.
    duration_s : float
        Length of the run [s] (point-to-point profiles fill it).
    seed : int
        Seed of a pick-and-place profile.

    Returns
    -------
    Reference

    Raises
    ------
    UsageError
        Unknown profile.
    """
    if profile.startswith("csv:"):
        return CsvReference(profile[4:])
    if profile == "sine":
        return SineReference()
    if profile == "multisine":
        return MultisineReference()
    if profile == "trapezoid":
        return trapezoid(duration_s=duration_s)
    if profile == "pick-and-place":
        return pick_and_place(seed=seed, duration_s=duration_s)
    raise UsageError(f"unknown reference profile {profile!r} (known: {', '.join(PROFILES)}, csv:FILE)")


def reference_from_dict(d: dict[str, Any]) -> Reference | None:
    """Rebuild an analytic reference from a log's metadata, or None (CSV or unknown).

    Parameters
    ----------
    d : dict
        ``Reference.to_dict()`` as stored in a log.

    Returns
    -------
    Reference or None
    """
    kind = d.get("type")
    if kind == "sine":
        return SineReference(
            amplitude=d["amplitude_m"], frequency=d["frequency_hz"], phase=d["phase_rad"], offset=d["offset_m"]
        )
    if kind == "multisine":
        return MultisineReference(
            amplitude=d["amplitude_m"],
            frequencies=tuple(d["frequencies_hz"]),
            v_max=d["v_max_m_s"],
            fade_s=d["fade_s"],
            offset=d["offset_m"],
        )
    if kind in ("trapezoid", "pick-and-place", "separation"):
        return PointToPointReference(
            positions=tuple(d["positions_m"]),
            moves=tuple(d["moves_s"]),
            holds=tuple(d["holds_s"]),
            kind=kind,
            seed=d.get("seed"),
        )
    return None
