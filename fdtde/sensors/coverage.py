"""What a calibration's signal checks can see, measured on its own held-out healthy logs.

For each group of the healthy logs the checks are fitted on the others; the held-out logs are
checked as they are (every finding is a false alarm) and with sensor faults added
(:mod:`fdtde.model.sensor_faults`: dead, stuck, and biases of 1-20 bar on each pressure, at three
onsets per log). A fault on a sensor the controller does not read is exact on a recording; on
one it reads the case is marked ``exact: false`` (the loop would have reacted). The coverage table
says, per fault and signal, how often it was detected after its onset, how often named right (the
fault and its signal), the median delay and, for biases, the smallest size detected in at least
95 % of cases. Process faults (a leak) cannot be added to a recording: they need a twin
(``pipelines/real_bench/`` measures them on the identified model's twins).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde._util.folds import unseen
from fdtde._util.forked import fork_map
from fdtde.model.sensor_faults import faulty_reading
from fdtde.sensors.features import REST_STATES, SETTLE_WINDOWS, Windows, WindowStream
from fdtde.sensors.limits import display_name
from fdtde.sensors.model import SensorModel, fit_sensor_model
from fdtde.sensors.monitor import check_windows
from fdtde.sensors.pump import NARROW_PA

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.io.run import Run

#: biases added to each pressure [Pa]
BIASES_PA = (1.0e5, 2.0e5, 5.0e5, 20.0e5)
#: onsets, as shares of each held-out log's length after settling
ONSETS = (0.3, 0.55, 0.8)
#: at most this much of each held-out log gets faults added [s]
MAX_CASE_S = 600.0
#: detected in at least this share of cases: the size "is detected"
COVERED = 0.95


def _with_signal(w: Windows, run: "Run", signal: str, x: np.ndarray, samples: int) -> Windows:
    """``w`` with ``signal``'s features computed again from the reading ``x`` (the others unchanged)."""
    stream = WindowStream(samples, [signal])
    # only the faulty signal's features are recomputed (the rod's states stay the recording's)
    keep = {signal: x}
    part = Windows.concat([stream.push(replace(run, signals=keep)), stream.flush()])
    n = len(part)
    out = w.select(np.arange(len(w)) < n)
    for attr in ("mean", "noise", "spike", "nonfinite"):
        getattr(out, attr)[signal] = getattr(part, attr)[signal]
    return out


def _cases(model: SensorModel, run: "Run", w: Windows, *, exact: dict[str, bool]) -> list[dict[str, Any]]:
    """Every fault added to one held-out log, each with what the checks found."""
    t = np.asarray(run.time, float)
    t_end = min(float(t[-1]), float(t[0]) + MAX_CASE_S)
    run = replace(run, time=t[t <= t_end], signals={k: np.asarray(v)[t <= t_end] for k, v in run.signals.items()})
    t = run.time
    w = w.select(w.t_end <= t_end)
    start = float(t[0]) + model.settle_s
    out = []
    faults: list[tuple[str, str, float]] = []
    for sig in model.limits:
        if model.limits[sig].noise_floor is not None:
            faults += [(sig, "dead", 0.0), (sig, "stuck", 0.0)]
        if sig in ("p1", "p2"):
            faults += [(sig, "bias", b) for b in BIASES_PA]
    # where each pressure is the low side at rest (a narrow charge band): where a small bias can show
    low_rest = {
        sig: np.any(
            [
                b.mask(w)
                for b in model.bands
                if b.signal == sig and b.state in REST_STATES and max(b.threshold_high, b.threshold_low) <= NARROW_PA
            ],
            axis=0,
        )
        if any(b.signal == sig and b.state in REST_STATES for b in model.bands)
        else np.zeros(len(w), bool)
        for sig in ("p1", "p2")
    }
    rest_lead = (
        SETTLE_WINDOWS * model.window_samples * float(np.median(np.diff(t)))
    )  # a rest begins before it is settled
    for share in ONSETS:
        onset = start + share * (t_end - start)
        for sig, fault, size in faults:
            x = faulty_reading(t, run.signals[sig], fault, onset_s=onset, size=size)
            found = [
                f for f in check_windows(model, _with_signal(w, run, sig, x, model.window_samples)) if f.time_s >= onset
            ]
            first = found[0] if found else None
            named = first is not None and first.signal == display_name(sig) and first.fault.endswith(fault)
            rest_at = None
            if sig in low_rest:
                after = np.flatnonzero(low_rest[sig] & (w.t_end >= onset + rest_lead))
                rest_at = float(w.t_end[after[0]]) - rest_lead if after.size else None
            out.append(
                {
                    "signal": display_name(sig),
                    "fault": fault,
                    "size": size,
                    "detected": first is not None,
                    "named": bool(named),
                    "delay_s": None if first is None else first.time_s - onset,
                    "size_found": None if first is None or not named or first.size is None else float(first.size),
                    "exact": exact.get(sig, True),
                    "low_side_rest_s": None if rest_at is None else rest_at - onset,
                }
            )
    return out


def _table(cases: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    keys = sorted({(c["fault"], c["signal"], c["size"]) for c in cases}, key=lambda k: (k[1], k[0], k[2]))
    for fault, signal, size in keys:
        cs = [c for c in cases if (c["fault"], c["signal"], c["size"]) == (fault, signal, size)]
        delays = [c["delay_s"] for c in cs if c["delay_s"] is not None]
        errs = [abs(c["size_found"] / size - 1.0) for c in cs if size and c["size_found"] is not None]
        # cases with a rest after the onset where this chamber is the low side, and those named within
        # 1 s of that rest's start (or of the onset, when it is later)
        rest = [c for c in cs if c["low_side_rest_s"] is not None]
        near = [
            c
            for c in rest
            if c["named"] and c["delay_s"] is not None and c["delay_s"] <= max(c["low_side_rest_s"], 0.0) + 1.0
        ]
        rows.append(
            {
                "fault": fault,
                "signal": signal,
                "size": size,
                "unit": "Pa" if fault == "bias" else "",
                "cases": len(cs),
                "detected": sum(c["detected"] for c in cs) / len(cs),
                "named": sum(c["named"] for c in cs) / len(cs),
                "median_delay_s": float(np.median(delays)) if delays else None,
                "p90_delay_s": float(np.quantile(delays, 0.9)) if delays else None,
                "size_within_25pct": (sum(e <= 0.25 for e in errs) / len(errs)) if errs else None,
                "cases_with_low_side_rest": len(rest),
                "named_within_1s_of_low_side_rest": (len(near) / len(rest)) if rest else None,
                "exact": all(c["exact"] for c in cs),
            }
        )
    return rows


def smallest_covered(rows: list[dict[str, Any]]) -> dict[str, float | None]:
    """Per ``fault:signal``, the smallest size detected in :data:`COVERED` of cases (0 for a fault
    without a size; None when no size is).

    Parameters
    ----------
    rows : list of dict
        The coverage table.

    Returns
    -------
    dict
    """
    out: dict[str, float | None] = {}
    for r in rows:
        key = f"{r['fault']}:{r['signal']}"
        ok = r["detected"] >= COVERED
        if key not in out:
            out[key] = None
        if ok and (out[key] is None or r["size"] < out[key]):
            out[key] = r["size"]
    return out


def measure_coverage(
    windows: list[Windows],
    runs: list["Run | None"],
    labels: list[str],
    *,
    fit: dict[str, Any],
    workers: int | None = None,
) -> dict[str, Any]:
    """Held-out false alarms and coverage of the signal checks (the module docstring).

    Parameters
    ----------
    windows : list of Windows
        Each healthy log's window features.
    runs : list of Run or None
        Each log's samples (its first :data:`MAX_CASE_S`; None: no faults added to it).
    labels : list of str
        Each log's group (leave one group out).
    fit : dict
        Keyword arguments of :func:`~fdtde.sensors.model.fit_sensor_model`.
    workers : int, optional
        Processes the groups run on (default this process's CPUs; 1: here).

    Returns
    -------
    dict
        ``groups``, ``held_out_hours``, ``false_findings`` (held-out healthy logs), ``logs_with_findings``,
        ``table`` (one row per fault, signal and size), ``smallest`` (:func:`smallest_covered`),
        ``cases``; empty when there is one group.
    """
    groups = sorted(set(labels))
    if len(groups) < 2:
        return {}
    reads = set(fit.get("controller_reads", ()))

    def fold(g: str) -> tuple[float, list[dict[str, Any]], list[dict[str, Any]]]:
        train = [w for w, lab in zip(windows, labels) if unseen(lab, g)]
        if not train:
            return 0.0, [], []
        model = fit_sensor_model(train, **fit)
        hours, false, cases = 0.0, [], []
        for w, run, lab in zip(windows, runs, labels):
            if lab != g:
                continue
            live = w.t_end[w.t_end >= model.settle_s]
            hours += (float(live[-1] - live[0]) if live.size > 1 else 0.0) / 3600.0
            false += [f.to_dict() | {"group": g} for f in check_windows(model, w)]
            if run is not None:
                cases += _cases(model, run, w, exact={s: s not in reads for s in model.limits})
        return hours, false, cases

    # each group a task on a forked worker (:func:`fdtde._util.forked.fork_map`), in the groups' order
    folds = fork_map(fold, groups, workers=workers)
    hours = sum(f[0] for f in folds)
    false = [x for f in folds for x in f[1]]
    cases = [x for f in folds for x in f[2]]
    table = _table(cases)
    return {
        "groups": len(groups),
        "held_out_hours": hours,
        "false_findings": len(false),
        "logs_with_findings": len({f["group"] for f in false}),
        "false_examples": false[:5],
        "cases": len(cases),
        "table": table,
        "smallest": smallest_covered(table),
    }
