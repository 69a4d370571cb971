"""What a calibration's healthy data did not cover: conditions never seen, a statistic that never moves,
hours too few to verify the false-alarm rate it is meant for."""

from __future__ import annotations

from typing import Any


def coverage_warnings(cal: Any, target_far_per_hour: float | None = None) -> list[str]:
    """What the healthy data did not cover: conditions never seen, and hours too few for a rate.

    A false-alarm rate can be verified on healthy data only down to ``3/H`` per hour after
    ``H`` hours without an alarm (the rule of three, 95 %); a target below it needs more.

    Parameters
    ----------
    cal : Calibration
        The calibration (its envelope, healthy summary, detector and settings are read).
    target_far_per_hour : float, optional
        The rate the threshold is meant for (default the calibration's own target, else 0.1).

    Returns
    -------
    list of str
        One line per warning; empty when the data cover what they should.
    """
    from fdtde.detect.conditions import unseen_conditions

    out = []
    what = {"at_rest": "rest (|speed| < 0.5 mm/s for 0.3 s or more)", "breakaway": "break away from rest"}
    for c in unseen_conditions(cal.envelope) if cal.envelope is not None else []:
        out.append(
            f"the healthy logs never {what.get(c, c)}: a later log's samples there are outside "
            "calibration and its alarms there are not reported as a leak; calibrate on healthy logs "
            "that do (a profile with holds)"
        )
    if cal.healthy.window_max_median is not None and cal.healthy.window_max_median == 0.0:
        out.append(
            f"the {cal.detector.name} statistic does not move on the healthy logs (the median of its window "
            "maxima is 0): they cannot show how close a log comes to mu, and its threshold rests on a few "
            "excursions; prefer a detector whose statistic varies on healthy data"
        )
    own = cal.settings.target_far_per_hour if cal.settings.method == "pot" else None
    target = target_far_per_hour or own or 0.1
    hours = float(cal.healthy.duration_s) / 3600.0
    need = 3.0 / target
    if hours < need:
        out.append(
            f"{hours:.2f} h of healthy data verify a false-alarm rate only down to "
            f"{3.0 / max(hours, 1e-9):.3g} per hour; {target:g} per hour needs {need:.3g} h "
            f"({need - hours:.3g} h more)"
        )
    return out
