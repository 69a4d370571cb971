"""What a calibration's signal checks see and cannot see, in words: the line beside every HEALTHY."""

from __future__ import annotations

from typing import Any

from fdtde.sensors.coverage import COVERED
from fdtde.sensors.features import WINDOW_S
from fdtde.sensors.flow import MIN_MOTION
from fdtde.sensors.limits import display_name
from fdtde.sensors.model import SensorModel


def _bar(pa: float) -> str:
    return f"{pa / 1e5:g} bar"


def coverage_summary(model: SensorModel | None, coverage: dict[str, Any]) -> dict[str, Any]:
    """``sees``, ``cannot_see``, ``held_out`` and ``smallest`` of a calibration's checks.

    Parameters
    ----------
    model : SensorModel or None
        The calibration's checks (None: it has none; a file older than them).
    coverage : dict
        Its measured coverage (:func:`~fdtde.sensors.coverage.measure_coverage`).

    Returns
    -------
    dict
    """
    if model is None:
        return {
            "sees": [],
            "cannot_see": ["sensor faults: this calibration has no signal checks (calibrate again)"],
            "held_out": None,
            "smallest": {},
        }
    sees, cannot = [], list(model.blind_spots())
    rows = coverage.get("table", [])
    signals = sorted({r["signal"] for r in rows})
    for sig in signals:
        mine = [r for r in rows if r["signal"] == sig]
        flat = [r for r in mine if r["fault"] in ("dead", "stuck")]
        if flat:
            ok = all(r["detected"] >= COVERED for r in flat)
            worst = max((r["p90_delay_s"] or 0.0) for r in flat)
            n = sum(r["cases"] for r in flat)
            if ok:
                rate = min(r["detected"] for r in flat)
                sees.append(f"a dead or stuck {sig} ({rate:.0%} of {n} held-out cases, 90 % within {worst:.1f} s)")
            else:
                rate = min(r["detected"] for r in flat)
                cannot.append(f"a dead or stuck {sig} reliably (only {rate:.0%} of held-out cases)")
        bias = sorted((r for r in mine if r["fault"] == "bias"), key=lambda r: r["size"])
        if bias:
            covered = [r for r in bias if r["detected"] >= COVERED]
            if covered:
                r = covered[0]
                delay = r["median_delay_s"]
                sees.append(
                    f"a {sig} bias >= {_bar(r['size'])} ({r['detected']:.0%} of {r['cases']} held-out cases, "
                    f"named {r['named']:.0%}, median delay {delay:.1f} s: a bias shows where {sig} is the low side)"
                )
                smaller = [b for b in bias if b["size"] < r["size"]]
                if smaller:
                    b = smaller[-1]
                    cannot.append(f"a {sig} bias of {_bar(b['size'])} reliably ({b['detected']:.0%} of held-out cases)")
            else:
                b = bias[-1]
                cannot.append(f"a {sig} bias up to {_bar(b['size'])} reliably ({b['detected']:.0%} of held-out cases)")
    if model.hold is not None:
        h = model.hold
        share = 100.0 * h.threshold / h.full_speed
        sees.append(
            f"a cross-port leak at holds that needs more than {h.threshold:.3g} of {display_name(h.speed)} beyond "
            f"the healthy hold-speed line ({share:.2g} % of full speed)"
            + (
                f", or {h.mean_threshold:.3g} on average over a log's holds"
                f" ({100.0 * h.mean_threshold / h.full_speed:.2g} %, at the log's end)"
                if h.mean_threshold is not None
                else ""
            )
            + " (its detection measured on twins only, in simulation: reports/real-bench)"
        )
    if model.flow is not None:
        fl = model.flow
        sees.append(
            f"a loss of the pump's volumetric efficiency above {100 * fl.threshold:.2g} % over a log with "
            f"{MIN_MOTION * WINDOW_S:g} s of steady motion (the flow balance; healthy logs spread "
            f"{100 * fl.spread:.2g} %; its detection measured on twins only, in simulation: reports/real-bench)"
        )
    if not rows and coverage == {}:
        cannot.append("how much of this the checks detect: not measured (one group of healthy logs)")
    held = None
    if coverage:
        held = {
            "groups": coverage.get("groups"),
            "hours": coverage.get("held_out_hours"),
            "false_findings": coverage.get("false_findings"),
            "cases": coverage.get("cases"),
        }
    return {"sees": sees, "cannot_see": cannot, "held_out": held, "smallest": coverage.get("smallest", {})}


def healthy_text(summary: dict[str, Any] | None) -> str:
    """The lines that go with a HEALTHY (or a "no alarm"): what the calibration sees, and cannot.

    Parameters
    ----------
    summary : dict or None
        :func:`coverage_summary`.

    Returns
    -------
    str
        Indented lines, no trailing newline.
    """
    if not summary:
        return "  what this calibration can see was not measured (calibrate again to get its signal checks)"
    lines = []
    if summary["sees"]:
        lines.append("  this calibration detects: " + "; ".join(summary["sees"]))
    held = summary.get("held_out")
    if held:
        lines.append(
            f"  (measured on {held['groups']} held-out groups, {held['hours']:.2g} h, {held['cases']} cases with "
            f"faults added; {held['false_findings']} false finding(s) on them)"
        )
    if summary["cannot_see"]:
        lines.append("  it cannot see: " + "; ".join(summary["cannot_see"]))
    return "\n".join(lines)
