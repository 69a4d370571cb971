"""A sweep's tables from its chunks: per cell misses and delays, false alarms on the held-out healthy hours
and before each onset, the delay against the false-alarm rate, the smallest leak found within 5 s."""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Sequence

import numpy as np


def _censored_quantile(delays: list[float | None], q: float) -> float | None:
    """Quantile with misses as +inf (right-censored); None when it falls among the misses."""
    if not delays:
        return None
    arr = np.sort(np.array([np.inf if d is None else d for d in delays]))
    k = max(0, int(math.ceil(q * arr.size)) - 1)
    return None if not np.isfinite(arr[k]) else float(arr[k])


def _accumulate(
    targets: Sequence[float], specs: Sequence[dict], results: Sequence[dict]
) -> dict[tuple, dict[str, Any]]:
    """Every chunk's counts summed per (controller, detector, kind, α, C_t0): alarms, delays, healthy seconds."""
    acc: dict[tuple, dict[str, Any]] = {}
    for spec, res in zip(specs, results):
        if not res.get("ok"):
            continue
        for name, d in res["detectors"].items():
            key = (spec["controller"], name, spec["kind"], spec["alpha"], spec["ct0"])
            a = acc.setdefault(
                key,
                {
                    "alarms": [[] for _ in targets],
                    "delays": [[] for _ in targets],
                    "before": [[] for _ in targets],
                    "healthy_s": 0.0,
                    "runs": 0,
                },
            )
            for j in range(len(targets)):
                a["alarms"][j] += d["alarms"][j]
                a["delays"][j] += d["delays"][j]
                a["before"][j] += d["before"][j]
            a["healthy_s"] += res["healthy_s_per_run"] * res["runs"]
            a["runs"] += res["runs"]
    return acc


def _cells(cfg: Any, acc: dict[tuple, dict[str, Any]], ctrl: str, name: str, j_op: int) -> list[dict]:
    """One detector's cells over the α × C_t0 grid at the operating target: misses and delays."""
    cells: list[dict] = []
    for alpha in cfg.alphas:
        for ct0 in cfg.ct0s:
            got = acc.get((ctrl, name, "fault", alpha, ct0))
            if got is None:
                continue
            a = got
            delays = a["delays"][j_op]
            det = [d for d in delays if d is not None]
            within = np.mean([d is not None and d <= 5.0 for d in delays]) if delays else 0.0
            cells.append(
                {
                    "controller": ctrl,
                    "detector": name,
                    "alpha": alpha,
                    "ct0": ct0,
                    "runs": len(delays),
                    "detected": len(det),
                    "miss_rate": 1.0 - len(det) / len(delays) if delays else None,
                    "median_delay_s": _censored_quantile(delays, 0.5),
                    "p95_delay_s": _censored_quantile(delays, 0.95),
                    "detected_within_5s": float(within),
                }
            )
    return cells


def _smallest(cfg: Any, cells: list[dict]) -> list[dict]:
    """Per controller, detector and α, the smallest C_t0 detected within 5 s in 95 % of the runs."""
    smallest = []
    for ctrl in cfg.controllers:
        for name in cfg.detectors:
            for alpha in cfg.alphas:
                ok: list[Any] = [
                    c["ct0"]
                    for c in cells
                    if (c["controller"], c["detector"], c["alpha"]) == (ctrl, name, alpha)
                    and c["detected_within_5s"] >= 0.95
                ]
                smallest.append(
                    {"controller": ctrl, "detector": name, "alpha": alpha, "smallest_ct0": min(ok) if ok else None}
                )
    return smallest


def aggregate(
    cfg: Any, specs: Sequence[dict], results: Sequence[dict], thresholds: dict[str, Any]
) -> dict[str, list[dict[str, Any]]]:
    """A sweep's tables from its chunks' results.

    Parameters
    ----------
    cfg : SweepConfig
        The sweep.
    specs, results : sequence of dict
        Each chunk's specification and result (a failed chunk's is skipped).
    thresholds : dict
        The calibrated thresholds per controller and detector.

    Returns
    -------
    dict
        ``cells``, ``healthy``, ``tradeoff``, ``smallest_ct0`` (the :class:`~fdtde.sweeps.runner.SweepResult` tables).
    """
    targets = cfg.targets
    j_op = targets.index(cfg.target_far_per_hour)
    acc = _accumulate(targets, specs, results)
    cells, healthy, tradeoff = [], [], []
    ref_alpha = min(cfg.alphas, key=lambda a: abs(math.log(a / 8.0)))
    ref_ct0 = min(cfg.ct0s, key=lambda c: abs(math.log(c / 2.5e-8)) if c > 0 else math.inf)
    for ctrl in cfg.controllers:
        for name in cfg.detectors:
            hkey = (ctrl, name, "healthy-test", 0.0, 0.0)
            fkeys = [k for k in acc if k[:3] == (ctrl, name, "fault")]

            def far(j: int, hkey=hkey, fkeys=fkeys) -> tuple[float, int, float, float]:
                h = acc.get(hkey)
                fa = sum(h["alarms"][j]) if h else 0
                secs = h["healthy_s"] if h else 0.0
                for k in fkeys:
                    fa += sum(acc[k]["before"][j])
                    secs += acc[k]["healthy_s"]
                hours = secs / 3600.0
                with_alarm = float(np.mean([n > 0 for n in h["alarms"][j]])) if h and h["alarms"][j] else 0.0
                return hours, fa, fa / hours if hours else float("nan"), with_alarm

            hours, fa, rate, frac = far(j_op)
            healthy.append(
                {
                    "controller": ctrl,
                    "detector": name,
                    "hours": round(hours, 4),
                    "false_alarms": int(fa),
                    "far_per_hour": rate,
                    "runs_with_alarm": frac,
                    "target_far_per_hour": cfg.target_far_per_hour,
                    "threshold": thresholds[ctrl][name]["thresholds"][j_op],
                }
                | (
                    {"threshold_refused": thresholds[ctrl][name]["fits"][j_op]["refused"]}
                    if "refused" in thresholds[ctrl][name]["fits"][j_op]
                    else {}
                )
            )
            cells += _cells(cfg, acc, ctrl, name, j_op)
            ref = acc.get((ctrl, name, "fault", ref_alpha, ref_ct0))
            for j, target in enumerate(targets):
                hours, fa, rate, frac = far(j)
                tradeoff.append(
                    {
                        "controller": ctrl,
                        "detector": name,
                        "target_far_per_hour": target,
                        "far_per_hour": rate,
                        "false_alarms": int(fa),
                        "hours": hours,
                        "alpha": ref_alpha,
                        "ct0": ref_ct0,
                        "median_delay_s": _censored_quantile(ref["delays"][j], 0.5) if ref else None,
                        "miss_rate": (float(np.mean([d is None for d in ref["delays"][j]])) if ref else None),
                    }
                )
    smallest = _smallest(cfg, cells)
    return {"cells": cells, "healthy": healthy, "tradeoff": tradeoff, "smallest_ct0": smallest}
