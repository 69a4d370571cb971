"""A calibration that proves itself: false alarms on held-out groups of its own healthy data, and ``auto``.

A threshold calibrated on some healthy logs says nothing about logs of other days or profiles (a
detector calibrated on two profiles of the bench raised dozens of false alarms per hour on the
others). :func:`~fdtde.calibration.held_out.cross_validate` leaves each *group* of the healthy logs out
in turn (a log, a day, a profile — what the metadata or the user says), calibrates the detector on the others with the
same method and settings, and counts the alarms it raises on the group left out: alarms per
held-out hour, with the hours they rest on. Alarms raised outside the fold's operating envelope
are counted apart (they say the held-out group went where the others never did, not that the
detector is wrong; the folds run in :mod:`fdtde.calibration.held_out`). :func:`select_detector`
(``--detector auto``) cross-validates every detector
and picks, in a stated order of sensitivity, the first whose held-out record meets the requested
rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.detect.records import HealthyRecords

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.calibration.result import Calibration

#: ``auto``'s candidates, most sensitive first (measured on the bench-grade plant and on the held-out
#: bench variant, reports/robustness: the smallest leak each catches within 5 s and its median delay;
#: cusum-leak first: docs/detection.md). threshold-normalized before leakage: with the
#: bench's calibration logs free of limit cycles it catches 1.5e-8 within 5 s and 2.5e-8 in a median
#: 0.46 s on the bench where leakage needs 2-5e-8 and 2.8 s (1.65 s on the variant, where
#: threshold-normalized's calibration is refused: a heavy tail)
AUTO_ORDER = ("cusum-leak", "cusum-normalized", "threshold-normalized", "leakage", "threshold", "cusum")
#: the detectors by how well they held on logs unlike their calibration's, most robust first: ``auto``'s
#: pick when none can be vouched for at the target. Measured in reports/robustness (10 held-out hours of
#: unseen days and all four profiles, on the bench and the held-out variant, each with its nominal and its
#: identified model: false alarms 0/0/0/0 threshold-normalized, 0/0/0/0 cusum-leak, 1/0/0/0 threshold,
#: 0/0/1/0 cusum-normalized, 2/9/6/0 leakage, 2/0/3/12 cusum)
ROBUST_ORDER = ("threshold-normalized", "cusum-leak", "threshold", "cusum-normalized", "leakage", "cusum")
#: a held-out record whose alarm count would happen by chance less often than this, at the requested
#: rate, fails it (a one-sided Poisson test)
CONSISTENT = 0.05
#: metadata keys a healthy log can be grouped by, besides ``log`` (each log its own group)
GROUP_KEYS = ("log", "day", "profile", "seed", "scenario", "bench")


@dataclass(frozen=True)
class Fold:
    """One held-out group: its logs, hours and the alarms the others' calibration raised on it."""

    group: str
    logs: int
    hours: float
    alarms: int
    alarms_outside: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "group": self.group,
            "logs": self.logs,
            "hours": self.hours,
            "alarms": self.alarms,
            "alarms_outside": self.alarms_outside,
        }


@dataclass(frozen=True)
class Validation:
    """Cross-validated false alarms of one detector.

    Attributes
    ----------
    detector : str
        The detector.
    group_by : str
        What a group is (``log``, ``day``, ``profile``... or ``given``).
    folds : tuple of Fold
        One per group.
    """

    detector: str
    group_by: str
    folds: tuple[Fold, ...] = field(default_factory=tuple)

    @property
    def hours(self) -> float:
        """Held-out healthy hours the figure rests on."""
        return float(sum(f.hours for f in self.folds))

    @property
    def alarms(self) -> int:
        """Alarms inside the folds' envelopes."""
        return int(sum(f.alarms for f in self.folds))

    @property
    def alarms_per_hour(self) -> float:
        """``alarms / hours``."""
        return self.alarms / self.hours if self.hours > 0 else float("nan")

    @property
    def passed(self) -> bool:
        """No held-out group alarmed inside its envelope."""
        return self.alarms == 0

    def meets(self, target_per_hour: float | None) -> bool:
        """Whether the held-out record is consistent with ``target_per_hour`` (None: no alarm at all).

        With a target, the held-out alarms are a Poisson count of mean ``target·hours`` if the detector
        holds it: the record fails when so many alarms would happen by chance less than
        :data:`CONSISTENT` of the time (one alarm in one held-out hour is consistent with 0.1 per
        hour, P = 0.095; four are not, P = 4e-6). Too few held-out hours cannot reject a rate: say so
        by reading ``hours`` beside it.

        Parameters
        ----------
        target_per_hour : float or None
            The requested false-alarm rate.

        Returns
        -------
        bool
        """
        if target_per_hour is None:
            return self.passed
        return poisson_tail(self.alarms, target_per_hour * self.hours) >= CONSISTENT

    def upper_bound_per_hour(self) -> float:
        """The 95 % upper bound on the false-alarm rate the held-out record supports [1/h].

        Poisson: ``χ²₀.₉₅(2(n + 1)) / (2·hours)`` for ``n`` held-out alarms (``3/hours`` for none, the
        rule of three); infinite without held-out hours.

        Returns
        -------
        float
        """
        if self.hours <= 0:
            return float("inf")
        from scipy.stats import chi2

        return float(chi2.ppf(0.95, 2 * (self.alarms + 1)) / (2.0 * self.hours))

    def p_value(self, target_per_hour: float) -> float:
        """``P(N ≥ alarms)`` for a Poisson count of mean ``target_per_hour·hours``.

        Parameters
        ----------
        target_per_hour : float
            The requested false-alarm rate.

        Returns
        -------
        float
        """
        return poisson_tail(self.alarms, target_per_hour * self.hours)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: totals and folds."""
        return {
            "detector": self.detector,
            "group_by": self.group_by,
            "groups": len(self.folds),
            "hours": self.hours,
            "alarms": self.alarms,
            "alarms_outside": int(sum(f.alarms_outside for f in self.folds)),
            "alarms_per_hour": self.alarms_per_hour if self.hours > 0 else None,
            "passed": self.passed,
            "folds": [f.to_dict() for f in self.folds],
        }

    def line(self) -> str:
        """One line for a person."""
        if not self.folds:
            return f"{self.detector}: not cross-validated (one group)"
        out = int(sum(f.alarms_outside for f in self.folds))
        return (
            f"{self.detector}: {self.alarms} false alarm(s) in {self.hours:.3g} held-out h "
            f"({self.alarms_per_hour:.3g} per h) over {len(self.folds)} {self.group_by} group(s)"
            + (f", {out} more outside the envelope" if out else "")
        )


def poisson_tail(n: int, mean: float) -> float:
    """``P(N ≥ n)`` for ``N`` Poisson of ``mean``.

    Parameters
    ----------
    n : int
        The count.
    mean : float
        The Poisson mean.

    Returns
    -------
    float
    """
    if n <= 0:
        return 1.0
    term = total = float(np.exp(-mean))
    for k in range(1, n):
        term *= mean / k
        total += term
    return float(max(0.0, 1.0 - total))


def group_labels(records: Sequence[Any], group_by: str | Sequence[str]) -> tuple[list[str], str]:
    """Each healthy record's group: a metadata key (``log``: each its own) or the labels given.

    Parameters
    ----------
    records : sequence of HealthyLog
        The records (their ``log.metadata`` and ``path``).
    group_by : str or sequence of str
        A key of :data:`GROUP_KEYS`, or one label per record.

    Returns
    -------
    (labels, what)
    """
    from fdtde._util.errors import UsageError

    if not isinstance(group_by, str):
        labels = [str(g) for g in group_by]
        if len(labels) != len(records):
            raise UsageError(f"{len(labels)} group label(s) for {len(records)} healthy log(s)")
        return labels, "given"
    if "+" in group_by:  # e.g. day+profile: a fold holds out one day of one profile, trained without both
        keys = group_by.split("+")
        parts = [group_labels(records, k)[0] for k in keys]
        return ["|".join(p) for p in zip(*parts)], group_by
    if group_by not in GROUP_KEYS:
        raise UsageError(
            f"unknown group {group_by!r} (known: {', '.join(GROUP_KEYS)}, two joined by +, or one label per log)"
        )
    if group_by == "log":
        return [r.path or f"log {i}" for i, r in enumerate(records)], "log"
    out = []
    for r in records:
        meta = r.log.metadata
        v = (meta.get("reference") or {}).get("type") if group_by == "profile" else meta.get(group_by)
        out.append(str(v) if v is not None else (r.path or "?"))
    return out, group_by


def select_detector(
    records: Sequence[Any],
    fit: Callable[[HealthyRecords, str], "Calibration"],
    vals: list[Validation],
    *,
    what: str = "log",
    target_per_hour: float | None = None,
    candidates: Sequence[str] = AUTO_ORDER,
) -> tuple[str, list[Validation], str]:
    """``--detector auto``: the first of ``candidates`` whose held-out record meets the rate.

    Parameters
    ----------
    records : sequence
        The healthy records (a candidate is calibrated on all of them before it is picked).
    fit : callable
        ``fit(records, detector)``, as the folds calibrated.
    vals : list of Validation
        Each candidate's held-out record, in ``candidates``' order
        (:func:`~fdtde.calibration.held_out.start_held_out_folds`).
    what : str
        What a group is.
    target_per_hour : float, optional
        The requested false-alarm rate (default: none on any held-out group).
    candidates : sequence of str
        Detectors, most sensitive first (:data:`AUTO_ORDER`).

    Returns
    -------
    (detector, validations, why)
        ``why`` says what was chosen and why; when none meets the rate, the one with the fewest
        held-out alarms per hour, and ``why`` says so.
    """
    rate = (
        "no false alarm"
        if target_per_hour is None
        else f"held-out alarms consistent with {target_per_hour:g} per hour (Poisson, P >= {CONSISTENT:g})"
    )
    if not vals[0].folds:
        return (
            candidates[0],
            vals,
            (
                f"{candidates[0]}: the most sensitive; NOT cross-validated (one {what} group: give more, or "
                "--group / group_by=)"
            ),
        )
    from fdtde._util.errors import CalibrationError

    refused: dict[str, str] = {}

    def usable(d: str) -> bool:  # its calibration on all the logs is not refused (e.g. a heavy pot tail)
        try:
            cal = fit(HealthyRecords(list(records)), d)
        except CalibrationError as exc:
            refused[d] = exc.message
            return False
        if cal.healthy.window_max_median is not None and cal.healthy.window_max_median == 0.0:
            refused[d] = (
                "its statistic does not move on the healthy logs (window maxima median 0): it cannot be vouched for"
            )
            return False
        return True

    for d, v in zip(candidates, vals):
        vouched = target_per_hour is None or v.upper_bound_per_hour() < target_per_hour
        if v.meets(target_per_hour) and vouched and usable(d):
            skipped = [c for c in candidates[: candidates.index(d)] if c not in refused]
            return (
                d,
                vals,
                (
                    f"{d}: the most sensitive detector with {rate} on held-out {what} groups ({v.line()})"
                    + (
                        f", its 95 % bound {v.upper_bound_per_hour():.3g} per hour below the target"
                        if target_per_hour is not None
                        else ""
                    )
                    + (f"; more sensitive ones alarmed: {', '.join(skipped)}" if skipped else "")
                    + "".join(f"; {c} refused: {m}" for c, m in refused.items())
                ),
            )
    if target_per_hour is not None and any(v.meets(target_per_hour) for v in vals):
        # records consistent with the target, but too few held-out hours to vouch for it: the most robust
        hours = max(v.hours for v in vals)
        ok = [c for c, v in zip(candidates, vals) if v.meets(target_per_hour)]
        pick = next((c for c in ROBUST_ORDER if c in ok and usable(c)), None)
        if pick is not None:
            v = vals[candidates.index(pick)]
            return (
                pick,
                vals,
                (
                    f"{pick}: NO detector can be vouched for at {target_per_hour:g} per hour: {hours:.3g} held-out "
                    f"h verify a rate only down to {3.0 / max(hours, 1e-9):.3g} per hour; the most robust detector "
                    f"with {rate} ({v.line()}); more healthy hours would let a more sensitive one be chosen"
                    + "".join(f"; {c} refused: {m}" for c, m in refused.items())
                ),
            )
    # none meets the rate: the fewest alarms per hour among those whose calibration is not refused
    order = sorted(zip(candidates, vals), key=lambda dv: (dv[1].alarms_per_hour, candidates.index(dv[0])))
    best = next(((c, v) for c, v in order if c not in refused and usable(c)), None)
    if best is None:
        raise CalibrationError(
            "no detector can be calibrated on these logs: " + "; ".join(f"{c}: {m}" for c, m in refused.items())
        )
    return (
        best[0],
        vals,
        (
            f"{best[0]}: NO detector meets {rate} on held-out {what} groups; "
            f"the fewest alarms per hour ({best[1].line()})"
            + "".join(f"; {c} refused: {m}" for c, m in refused.items())
        ),
    )
