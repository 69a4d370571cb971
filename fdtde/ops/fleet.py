"""A fleet's ranking: which bench needs maintenance first (:func:`fleet_status`), and its page ``reports/fleet/``."""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path
from typing import Any

import numpy as np

from fdtde.ops.config import FleetConfig
from fdtde.ops.history import History


def fleet_status(hist: History, fleet: FleetConfig) -> list[dict[str, Any]]:
    """Each bench's standing, the one that needs maintenance first first.

    The order: a bench already at or above its limit, then by the nights until the forecast
    reaches it (sooner first), then by the latest Ĉ_t as a share of its limit.

    Parameters
    ----------
    hist : History
        The shared history.
    fleet : FleetConfig
        The benches.

    Returns
    -------
    list of dict
        ``bench, logs, nights, last_night, alarms_last_night, ct_latest, limit, share_of_limit,
        forecast, diagnosis``.
    """
    from fdtde.ops.trend import forecast

    out: list[dict[str, Any]] = []
    for cfg in fleet.benches:
        rows = hist.rows("status = 'ok' AND COALESCE(bench, '') = ?", [cfg.bench])
        nights = sorted({r.night for r in rows})
        if not rows:
            out.append(
                {
                    "bench": cfg.bench,
                    "logs": 0,
                    "nights": 0,
                    "last_night": None,
                    "alarms_last_night": 0,
                    "ct_latest": None,
                    "limit": cfg.maintenance_limit_ct,
                    "share_of_limit": None,
                    "forecast": "no logs yet",
                    "diagnosis": None,
                    "_key": (3, math.inf, 0.0),
                }
            )
            continue
        day0 = _dt.date.fromisoformat(nights[0])
        x = np.array([(_dt.date.fromisoformat(r.night) - day0).days + 0.5 * i / len(rows) for i, r in enumerate(rows)])
        c = np.array([r.ct_hat for r in rows])
        fc = forecast(
            [r.night for r in rows],
            [Path(r.path).name for r in rows],
            x,
            c,
            np.array([r.ct_hat_std for r in rows]),
            cfg.maintenance_limit_ct,
        )
        last = [r for r in rows if r.night == nights[-1]]
        share = float(c[-1] / cfg.maintenance_limit_ct)
        diag = next((r.diagnosis for r in reversed(rows) if r.diagnosis), None)
        days_left = (fc.reach_day - x[-1]) if fc.reach_day is not None else math.inf
        key = (0 if fc.exceeded else 1 if math.isfinite(days_left) else 2, days_left, -share)
        out.append(
            {
                "bench": cfg.bench,
                "logs": len(rows),
                "nights": len(nights),
                "last_night": nights[-1],
                "alarms_last_night": sum(1 for r in last if r.alarms),
                "ct_latest": float(c[-1]),
                "limit": cfg.maintenance_limit_ct,
                "share_of_limit": share,
                "forecast": fc.text,
                "diagnosis": diag,
                "_key": key,
            }
        )
    out.sort(key=lambda r: r.pop("_key"))
    return out


def write_fleet(fleet: FleetConfig) -> Path:
    """The fleet overview ``reports/fleet/``: every bench, the one that needs maintenance first first.

    Parameters
    ----------
    fleet : FleetConfig
        The benches.

    Returns
    -------
    Path
        The overview folder.
    """
    from fdtde.report.html import Section, write_report

    hist = History(fleet.history)
    try:
        status = fleet_status(hist, fleet)
    finally:
        hist.close()
    table = [
        [
            s["bench"],
            s["logs"],
            s["last_night"] or "",
            s["alarms_last_night"],
            "" if s["ct_latest"] is None else f"{s['ct_latest']:.3g}",
            "" if s["share_of_limit"] is None else f"{s['share_of_limit']:.0%}",
            s["diagnosis"] or "",
            s["forecast"],
        ]
        for s in status
    ]
    first = status[0] if status else None
    text = (
        f"{len(status)} bench(es). "
        + (f"Maintenance first: **{first['bench']}** ({first['forecast']})" if first and first["logs"] else "")
        + " Each bench's pages: reports/NAME/trend/ and reports/NAME/NIGHT/."
    )
    return write_report(
        fleet.reports / "fleet",
        "fdtde fleet overview",
        [
            Section(
                "Benches, the one that needs maintenance first first",
                text,
                [
                    "bench",
                    "logs",
                    "last night",
                    "alarms last night",
                    "latest Ĉ_t",
                    "of limit",
                    "last diagnosis",
                    "forecast",
                ],
                table,
                csv="benches.csv",
            )
        ],
    )
