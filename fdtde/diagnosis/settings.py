"""Every setting of the diagnosis bank, in one record saved with the calibration.

:class:`DiagnosisSettings` holds what were module constants and bare numbers of
:mod:`fdtde.diagnosis.bank` and :mod:`fdtde.diagnosis.bank_scan`; a calibration stores the ones
it was made with (``diagnosis`` in its file) and :func:`fdtde.diagnosis.bank.diagnose`, the nightly
pipeline and the studies use them, so a bench tunes the bank by writing them into a calibration
and a diagnosis is reproduced from the calibration file alone. A calibration file without them
(format 1) loads with these defaults, which are the values of that time.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from fdtde._util.errors import UsageError


@dataclass(frozen=True)
class DiagnosisSettings:
    """Settings of the diagnosis bank (docs/diagnosis.md).

    Parameters
    ----------
    window_s : float
        Seconds after the first alarm that the bank fits.
    min_score : float
        Least BIC-penalized score of the best hypothesis for a diagnosis.
    min_explained : float
        Least share of the change the best hypothesis must explain.
    score_margin : float
        The runner-up within this score of the best: ``unknown`` (indistinguishable).
    score_rel_margin : float
        ... or within this share of the best score.
    sd_floor : float
        Least healthy spread of an equation, as a share of its robust scale over the log.
    ci_z : float
        Normal quantile of the size intervals (1.96: 95 %).
    friction_v : float
        Speed scale of the Coulomb term ``tanh(ẏ/friction_v)`` of the healthy regression [m/s].
    baseline_s : float
        Longest healthy segment learned on, from settling [s].
    min_baseline_s : float
        Least healthy segment before the alarm [s].
    settle_guard_s : float
        The healthy segment starts this long after the calibration's settling time [s].
    alarm_guard_s : float
        ... and ends this long before the alarm at the latest [s].
    first_isolation_s : float
        The first window tried for ``isolated_at_s`` ends this long after the alarm [s].
    isolation_step_s : float
        Step of the growing windows for ``isolated_at_s`` [s].
    cover_margin : float
        The bank judges speeds within the healthy segment's range widened by this share of it ...
    cover_max_v : float
        ... and by no more than this [m/s].
    valve_min_drop : float
        ... where the metering land drops at least this share of the supply pressure ...
    saturation : float
        ... and the command is below this share of ``u_max``.
    min_covered : float
        Least share of a scan window's samples an equation must have judged to count there.
    whole_samples : int
        A log up to this many samples is diagnosed whole; a longer one around its first alarm.
    before_s : float
        ... from this long before the alarm [s].
    scan_s : float
        Window of the bank's own change scan [s].
    bank_hold_s : float
        The scan's score must stay above its threshold this long [s].
    bank_margin : float
        The scan's threshold: this factor on the highest held healthy score ...
    bank_floor : float
        ... and at least this.
    """

    window_s: float = 3.0
    min_score: float = 30.0
    min_explained: float = 0.2
    score_margin: float = 10.0
    score_rel_margin: float = 0.01
    sd_floor: float = 0.1
    ci_z: float = 1.96
    friction_v: float = 1e-3
    baseline_s: float = 4.0
    min_baseline_s: float = 2.0
    settle_guard_s: float = 0.5
    alarm_guard_s: float = 0.5
    first_isolation_s: float = 0.5
    isolation_step_s: float = 0.25
    cover_margin: float = 0.1
    cover_max_v: float = 1e-4
    valve_min_drop: float = 0.2
    saturation: float = 0.95
    min_covered: float = 0.5
    whole_samples: int = 1 << 20
    before_s: float = 60.0
    scan_s: float = 1.0
    bank_hold_s: float = 0.25
    bank_margin: float = 2.0
    bank_floor: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise UsageError(f"diagnosis setting {f.name} must be a finite number >= 0, got {v!r}")
        for name in ("window_s", "scan_s", "ci_z", "friction_v", "isolation_step_s", "whole_samples", "bank_margin"):
            if not getattr(self, name) > 0:
                raise UsageError(f"diagnosis setting {name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.saturation <= 1 or not 0 <= self.min_covered <= 1:
            raise UsageError("diagnosis settings saturation must be in (0, 1] and min_covered in [0, 1]")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: every setting by name."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> DiagnosisSettings:
        """The settings of a calibration file (the defaults where it has none).

        Parameters
        ----------
        d : dict or None

        Returns
        -------
        DiagnosisSettings

        Raises
        ------
        UsageError
            An unknown name or an invalid value.
        """
        d = dict(d or {})
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise UsageError(f"unknown diagnosis setting(s) {', '.join(unknown)}")
        if "whole_samples" in d:
            d["whole_samples"] = int(d["whole_samples"])
        return cls(**d)


#: the defaults
DEFAULT = DiagnosisSettings()
