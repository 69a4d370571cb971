"""Put mapped signals onto one uniform time base, with an explicit policy for bad timestamps.

For each signal: timestamps that repeat or go backwards, NaN or infinite values, and gaps
longer than ``GAP_FACTOR`` periods are *detected* and, by default, refused with a message
naming the signal and the first place. With ``repair``: repeated and backward samples are
dropped (the first occurrence kept), non-finite samples dropped, and gaps up to ``max_gap_s``
bridged by interpolation; every repair is counted in the report; longer gaps are still refused.

Then every signal is interpolated onto ``t_k = t0 + k·τ`` over the interval all signals cover:
linearly, except the valve command ``u``, which is held (zero-order hold, as the valve saw it).
``τ`` is the map's ``period`` or the median spacing of ``y``. Jitter (spacing deviating from the
median) is reported, not refused: resampling absorbs it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fdtde._util.errors import InputError

GAP_FACTOR = 1.5
MAX_GAP_S = 0.05


def _clean(name: str, t: np.ndarray, v: np.ndarray, period: float, repair: bool, max_gap_s: float,
           path: str) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    rep: dict[str, Any] = {"raw_samples": int(t.size)}
    bad = ~(np.isfinite(v) & np.isfinite(t))
    rep["non_finite"] = int(bad.sum())
    if bad.any():
        if not repair:
            k = int(np.argmax(bad))
            raise InputError(f"signal {name}: {int(bad.sum())} non-finite sample(s), first at index {k} "
                             f"(t = {t[k]:.6f} s); --repair drops them and interpolates", path=path)
        t, v = t[~bad], v[~bad]
    d = np.diff(t)
    back = np.flatnonzero(d < 0)
    dup = np.flatnonzero(d == 0)
    rep["backward"] = int(back.size)
    rep["duplicates"] = int(dup.size)
    if back.size or dup.size:
        if not repair:
            k = int((back if back.size else dup)[0]) + 1
            what = "go backwards" if back.size else "repeat"
            raise InputError(f"signal {name}: timestamps {what} at sample {k} (t = {t[k]:.6f} s); "
                             "--repair drops such samples", path=path)
        keep = np.concatenate([[True], t[1:] > np.maximum.accumulate(t)[:-1]])
        t, v = t[keep], v[keep]
    if t.size < 2:
        raise InputError(f"signal {name}: fewer than 2 usable samples", path=path)
    d = np.diff(t)
    med = float(np.median(d))
    rep["median_dt_s"] = med
    rep["max_jitter_s"] = float(np.max(np.abs(d - med)))
    gaps = np.flatnonzero(d > GAP_FACTOR * max(period, med))
    rep["gaps"] = int(gaps.size)
    rep["longest_gap_s"] = float(d[gaps].max()) if gaps.size else 0.0
    if gaps.size:
        long = gaps[d[gaps] > max_gap_s]
        if not repair or long.size:
            k = int((long if long.size else gaps)[0])
            raise InputError(f"signal {name}: a gap of {d[k]:.4g} s at t = {t[k]:.6f} s"
                             + ("" if repair else f"; --repair bridges gaps up to {max_gap_s:g} s"), path=path)
        rep["gaps_bridged"] = int(gaps.size)
    return t, v, rep


#: a command this fraction of a period after a grid instant still counts as at it (ZOH)
HOLD_TOL = 1e-3


def align(series: dict[str, tuple[np.ndarray, np.ndarray]], *, period: float | None, repair: bool = False,
          max_gap_s: float = MAX_GAP_S, path: str = "") -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """Resample every signal onto one uniform grid.

    Parameters
    ----------
    series : dict of str to (ndarray, ndarray)
        Time and values of each signal.
    period : float, optional
        Grid period [s]; default the median step of the position.
    repair : bool
        Drop repeated, backward and non-finite samples and bridge short gaps.
    max_gap_s : float
        Longest gap bridged [s].
    path : str
        Named in errors.

    Returns
    -------
    tuple
        ``(time, signals, report)``.
    """
    if "y" not in series:
        raise InputError("no position signal y", path=path)
    # work relative to the first timestamp: epoch seconds leave float64 only 0.2 µs resolution
    base = min(float(np.nanmin(t)) for t, _ in series.values() if np.size(t))
    series = {k: (np.asarray(t, float) - base, v) for k, (t, v) in series.items()}
    ty = series["y"][0]
    tau = float(period) if period else float(np.median(np.diff(ty[np.isfinite(ty)]))) if ty.size > 1 else 0.0
    if not tau > 0:
        raise InputError("cannot infer a sample period from y (give [time] period in the map)", path=path)
    cleaned, reports = {}, {}
    for name, (t, v) in series.items():
        t2, v2, rep = _clean(name, np.asarray(t, float), np.asarray(v, float), tau, repair, max_gap_s, path)
        cleaned[name], reports[name] = (t2, v2), rep
    t0 = max(t[0] for t, _ in cleaned.values())
    t1 = min(t[-1] for t, _ in cleaned.values())
    n = int(np.floor((t1 - t0) / tau + 1e-9)) + 1
    if n < 3:
        raise InputError("the signals overlap in time for fewer than 3 samples", path=path)
    grid = t0 + np.arange(n) * tau
    out = {}
    for name, (t, v) in cleaned.items():
        if name == "u":
            # a command stamped at a grid instant is held from that instant: "at" within HOLD_TOL of a
            # period, because epoch stamps read as float seconds resolve only ~0.24 µs
            idx = np.clip(np.searchsorted(t, grid + HOLD_TOL * tau, side="right") - 1, 0, t.size - 1)
            out[name] = v[idx]
        else:
            out[name] = np.interp(grid, t, v)
    report = {"period_s": tau, "samples": n, "start_s": float(t0), "end_s": float(grid[-1]),
              "time_base_s": base,
              "repair": repair, "signals": reports,
              "method": "linear interpolation; u held (zero-order hold)"}
    return np.arange(n) * tau, out, report


SCALES = {1e-3: "millimetres -> metres", 1e-2: "centimetres -> metres", 1e5: "bar -> Pa",
          1e6: "MPa -> Pa", 6894.757: "psi -> Pa", 1e3: "kPa -> Pa"}


def plausibility(signals: dict[str, np.ndarray], *, stroke: float, supply: float, u_max: float,
                 path: str = "") -> None:
    """Refuse values no EHA of this model can have, naming the scale that would fit.

    Parameters
    ----------
    signals : dict of str to ndarray
        The aligned signals in SI.
    stroke : float
        Half stroke [m].
    supply : float
        Supply pressure [Pa].
    u_max : float
        Command limit [V].
    path : str
        Named in errors.
    """
    checks = [("y", 2.0 * stroke, "position", (1e-3, 1e-2)), ("y_d", 2.0 * stroke, "reference", (1e-3, 1e-2)),
              ("p1", 2.0 * supply, "pressure", (1e5, 1e6, 6894.757, 1e3)),
              ("p2", 2.0 * supply, "pressure", (1e5, 1e6, 6894.757, 1e3)),
              ("u", 1.5 * u_max, "command", ())]
    for name, limit, kind, scales in checks:
        v = signals.get(name)
        if v is None:
            continue
        peak = float(np.max(np.abs(v)))
        if kind == "pressure":
            # a pressure recorded in bar or MPa is tiny, not huge: check both ways
            fits = [s for s in scales if 0.01 * supply <= peak * s <= 2.0 * supply]
            if peak > limit or (peak < 1e-3 * supply and fits):
                hint = (f"; scale = {fits[0]:g} ({SCALES[fits[0]]}) would fit" if fits else "")
                raise InputError(f"signal {name}: peak {peak:.4g} Pa is implausible for a {supply / 1e6:g} MPa "
                                 f"supply{hint}", path=path)
            continue
        if peak > limit:
            fits = [s for s in scales if peak * s <= limit]
            hint = f"; scale = {fits[0]:g} ({SCALES[fits[0]]}) would fit" if fits else ""
            raise InputError(f"signal {name}: peak {peak:.4g} is beyond the plausible {kind} range "
                             f"(|{name}| <= {limit:.4g} in SI){hint}", path=path)
