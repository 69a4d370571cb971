"""A fitted set of signal checks: per-signal limits, the pump's charge bands, hold line and flow balance.

:func:`fit_sensor_model` learns them from healthy logs (their window features after settling);
:class:`SensorModel` is what a calibration file stores under ``sensors`` and what
:class:`~fdtde.sensors.monitor.SensorMonitor` runs. Every check comes from the healthy logs
themselves, so it applies to every plant kind; the pump's redundancies
(:mod:`fdtde.sensors.pump`) are added on ``kind = "pump"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fdtde.sensors.features import WINDOW_S, Windows
from fdtde.sensors.flow import MIN_MOTION, FlowModel, fit_flow
from fdtde.sensors.limits import SignalLimits, display_name, fit_limits
from fdtde.sensors.pump import QUIET_SHARE, ChargeBand, HoldModel, fit_charge_bands, fit_hold
from fdtde.sensors.features import STATE_NAMES


@dataclass
class SensorModel:
    """The signal checks of a calibration.

    Attributes
    ----------
    window_samples : int
        Samples per feature window.
    settle_s : float
        No finding before this time [s].
    limits : dict of str to SignalLimits
        Per checked signal.
    bands : list of ChargeBand
        The pump circuit's charge bands (empty on other plants).
    hold : HoldModel or None
        The pump's hold-speed line (None on other plants, or without holds).
    controller_reads : tuple of str
        The signals the logs' controller reads (a sensor fault on any other is exact on a recording).
    kind : str
        The plant kind the checks were fitted for.
    flow : FlowModel or None
        The pump's flow balance in motion (None on other plants, or without enough steady motion).
    """

    window_samples: int
    settle_s: float
    limits: dict[str, SignalLimits] = field(default_factory=dict)
    bands: list[ChargeBand] = field(default_factory=list)
    hold: HoldModel | None = None
    controller_reads: tuple[str, ...] = ()
    kind: str = "eq6"
    flow: FlowModel | None = None

    def blind_spots(self) -> list[str]:
        """What these checks cannot see, one phrase each."""
        flat = [display_name(k) for k, lim in self.limits.items() if lim.noise_floor is None]
        spiky = [display_name(k) for k, lim in self.limits.items() if lim.spike_limit is None]
        out = []
        if flat:
            out.append(
                f"a stuck or dead {', '.join(flat)} (the healthy reading holds one value at times)"
                if len(flat) == 1
                else f"a stuck or dead {', '.join(flat)} (their healthy readings hold one value at times)"
            )
        if spiky:
            out.append(f"spikes on {', '.join(spiky)}")
        if self.kind == "pump":
            for sig in ("p1", "p2"):
                if sig in self.limits and not any(b.signal == sig for b in self.bands):
                    out.append(f"a small bias on {display_name(sig)} (no narrow charge band in the healthy logs)")
            if self.hold is None:
                out.append("a cross-port leak at holds (no healthy holds with speed and pressures)")
            if self.flow is None:
                out.append(
                    "a loss of the pump's volumetric efficiency (no flow balance: too few healthy logs with "
                    "steady motion, speed and pressures)"
                )
            else:
                out.append(
                    f"a volumetric loss in a log with less than {MIN_MOTION * WINDOW_S:g} s of steady motion, or "
                    "before a log ends (the flow balance is judged over a log's whole motion)"
                )
            out.append("a bias or drift of the position sensor (nothing else measures y, and the loop follows it)")
        else:
            out.append(
                "a pressure-sensor bias inside the healthy range (valve plants: the bank's residual equations only)"
            )
        return out

    def describe_bands(self) -> list[str]:
        """One line per charge band."""
        return [
            f"{display_name(b.signal)} {STATE_NAMES[b.state]}: "
            f"+{b.threshold_high / 1e5:.2f}/-{b.threshold_low / 1e5:.2f} bar"
            + (f" (modelled on {', '.join(b.regressors)})" if b.regressors else "")
            for b in self.bands
        ]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (the calibration file's ``sensors``)."""
        return {
            "window_samples": self.window_samples,
            "settle_s": self.settle_s,
            "limits": {k: v.to_dict() for k, v in self.limits.items()},
            "bands": [b.to_dict() for b in self.bands],
            "hold": self.hold.to_dict() if self.hold is not None else None,
            "controller_reads": list(self.controller_reads),
            "kind": self.kind,
            "flow": self.flow.to_dict() if self.flow is not None else None,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "SensorModel | None":
        """From :meth:`to_dict` (None or empty: None).

        Parameters
        ----------
        d : dict or None

        Returns
        -------
        SensorModel or None
        """
        if not d:
            return None
        return cls(
            int(d["window_samples"]),
            float(d["settle_s"]),
            {k: SignalLimits.from_dict(v) for k, v in d.get("limits", {}).items()},
            [ChargeBand.from_dict(b) for b in d.get("bands", [])],
            HoldModel.from_dict(d.get("hold")),
            tuple(d.get("controller_reads", ())),
            str(d.get("kind", "eq6")),
            FlowModel.from_dict(d.get("flow")),
        )


def fit_sensor_model(
    logs: list[Windows],
    *,
    window_samples: int,
    settle_s: float,
    kind: str,
    full_speed: float,
    controller_reads: tuple[str, ...] = (),
    supply_pa: float | None = None,
) -> SensorModel:
    """Fit the checks on healthy logs' window features.

    Parameters
    ----------
    logs : list of Windows
        One per healthy log (every window; those before ``settle_s`` are left out here).
    window_samples : int
        Samples per window they were computed with.
    settle_s : float
        Windows ending before this are left out [s].
    kind : str
        The plant kind (``pump`` adds the charge bands and the hold line).
    full_speed : float
        The pump's full speed (the plant's ``u_max``), for leak sizes.
    controller_reads : tuple of str
        What the logs' controller reads.
    supply_pa : float, optional
        The plant's supply (valve) or relief (pump) pressure: no pressure reading above it is out of
        range (a process fault may raise a chamber that far).

    Returns
    -------
    SensorModel
    """
    logs = [w.since(settle_s) for w in logs]
    every = logs[0] if len(logs) == 1 else Windows.concat(logs)  # one log: its windows, not a copy (a day's 157 MB)
    limits = {}
    for sig in every.mean:
        lim = fit_limits(sig, every.mean[sig], every.noise[sig], every.spike[sig])
        if lim is not None and sig in ("p1", "p2"):
            # the circuit's floor: a pump's low side rests at its charge level (the healthy least), a
            # valve's chambers may fall to the tank under a process fault (a supply drop); its ceiling
            # the supply or relief pressure
            low = lim.low if kind == "pump" else min(lim.low, 0.0)
            high = max(lim.high, supply_pa) if supply_pa else lim.high
            lim = replace(lim, low=low, high=high)
        if lim is not None:
            limits[sig] = lim
    bands: list[ChargeBand] = []
    hold = flow = None
    if kind == "pump" and {"p1", "p2"} <= set(limits):
        bands = fit_charge_bands(logs, quiet_command=QUIET_SHARE * full_speed)
        hold = fit_hold(logs, full_speed=full_speed)
        flow = fit_flow(logs)
    return SensorModel(
        int(window_samples), float(settle_s), limits, bands, hold, tuple(controller_reads), kind, flow=flow
    )


def finite_or_none(x: float) -> float | None:
    """``x`` when finite, else None (JSON)."""
    return float(x) if np.isfinite(x) else None
