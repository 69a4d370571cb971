"""What the diagnosis bank answers: :class:`Diagnosis` (which fault, how big, how sure, when isolated) and
each hypothesis it fitted (:class:`Candidate`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


@dataclass(frozen=True)
class Candidate:
    """One fault hypothesis fitted by the bank.

    Attributes
    ----------
    fault : str
        The fault (:data:`fdtde.model.faults.ALL`).
    size : float
        Its fitted size, in ``unit``.
    size_ci95 : tuple of float
        The 95 % interval of the size (``ci_z`` of the settings).
    unit : str
        The size's unit.
    score : float
        Its BIC-penalized GLR score (higher: better).
    """

    fault: str
    size: float
    size_ci95: tuple[float, float]
    unit: str
    score: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the attributes by name."""
        return {
            "fault": self.fault,
            "size": self.size,
            "size_ci95": list(self.size_ci95),
            "unit": self.unit,
            "score": self.score,
        }


@dataclass
class Diagnosis:
    """The answer of :func:`diagnose` (``to_dict()`` is what ``fdtde diagnose --json`` prints).

    Attributes
    ----------
    diagnosis : str
        A fault name, ``"healthy"`` or ``"unknown"``.
    candidates : list of Candidate
        Every hypothesis, best first.
    first_alarm_s, isolated_at_s : float or None
        The first alarm (where the fitted window starts: a fault the detector saw late was already
        in the healthy segment, and its change is underestimated, docs/detection.md), and when the
        diagnosis settled.
    reason : str
        Why, in one line.
    indistinguishable : list of str
        Hypotheses this log could not tell apart.
    window_s : float
        The window after the alarm that was fitted.
    detected_by : str or None
        ``"detector"`` (the calibration's) or ``"bank"`` (the residual equations saw the change
        first, :mod:`fdtde.diagnosis.bank_scan`).
    separation : list of Candidate or None
        The hypotheses fitted jointly with a separation log, best first (then ``diagnosis`` is their
        decision; ``candidates`` stay the log's own), or None.
    sensor_faults : list of SensorFinding
        What the signal checks found before any model (:mod:`fdtde.sensors`); when any, the
        diagnosis is the first of them (``detected_by`` ``"signal-checks"``) and the bank's
        candidates, fitted on the suspect signals, are shown but not trusted.
    """

    diagnosis: str
    candidates: list[Candidate] = field(default_factory=list)
    first_alarm_s: float | None = None
    isolated_at_s: float | None = None
    reason: str = ""
    indistinguishable: list[str] = field(default_factory=list)
    window_s: float = 0.0
    detected_by: str | None = None
    separation: list[Candidate] | None = None
    sensor_faults: list = field(default_factory=list)

    @property
    def signal(self) -> str | None:
        """The signal of a sensor-fault diagnosis (``P1``, ``P2``...), else None."""
        return self.sensor_faults[0].signal if self.sensor_faults else None

    @property
    def best(self) -> Candidate | None:
        """The candidate of the diagnosed fault (None when the answer is ``healthy`` or ``unknown``)."""
        return self.candidate(self.diagnosis)

    def candidate(self, fault: str) -> Candidate | None:
        """The hypothesis ``fault`` as the bank fitted it (None when it was not fitted).

        Parameters
        ----------
        fault : str

        Returns
        -------
        Candidate or None
        """
        return next((c for c in self.candidates if c.fault == fault), None)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per candidate: ``fault, size, ci95_low, ci95_high, unit, score`` (best first)."""
        import pandas as pd

        return pd.DataFrame(
            [
                {
                    "fault": c.fault,
                    "size": c.size,
                    "ci95_low": c.size_ci95[0],
                    "ci95_high": c.size_ci95[1],
                    "unit": c.unit,
                    "score": c.score,
                }
                for c in self.candidates
            ],
            columns=["fault", "size", "ci95_low", "ci95_high", "unit", "score"],
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "diagnosis": self.diagnosis,
            "candidates": [c.to_dict() for c in self.candidates],
            "first_alarm_s": self.first_alarm_s,
            "isolated_at_s": self.isolated_at_s,
            "reason": self.reason,
            "indistinguishable": self.indistinguishable,
            "window_s": self.window_s,
            "detected_by": self.detected_by,
            "separation": None if self.separation is None else [c.to_dict() for c in self.separation],
            "signal": self.signal,
            "sensor_faults": [f.to_dict() for f in self.sensor_faults],
        }
