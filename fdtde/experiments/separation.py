"""A short experiment that separates two fault hypotheses the bank found alike (``fdtde excite --separate``).

Two faults that enter the same residual equations (:mod:`fdtde.diagnosis.isolability`) can only be
told apart by the shape of their signatures, and that shape depends on the motion: the internal
leak's ``√|P_L|`` against the valve gain loss's valve flow, which follows ``h_b·P_L`` and the
piston's flow. An experiment that holds the load pressure at several levels changes the ratio of the
two signatures from one level to the next; fitted together with the log of the alarm
(:func:`fdtde.diagnosis.separation.joint_candidates`, one size per hypothesis), the wrong one
should leave more unexplained.

:func:`design_separation` builds candidate experiments within the bench's travel, speed and
load-pressure limits (jerk-limited septic moves, as the point-to-point profiles):

``speed-ladder``
    Out-and-back moves at five peak speeds from 5 % to 100 % of the speed the pressure limit allows.
``load-passes``
    Full-speed passes (the highest load pressure) alternating with slow ones (the lowest).
``slow-passes``
    Passes at 10-20 % of that speed (low load pressure, where a leak's share of the valve flow is largest).

and *checks in simulation on the model* whether each separates the pair: for each hypothesis as
the truth, on several days of the model, a log with the fault arising on a pick-and-place motion is
followed by the experiment, and the two hypotheses are fitted jointly. It separates when, in every
case, the true hypothesis outscores the other by more than the bank's decision margins
(``score_margin``, ``score_rel_margin``). The best candidate is returned with its margins; when
none separates, :func:`design_separation` says so (``separates`` False), and ``fdtde excite
--separate`` refuses to write it unless forced. This is a check on the model, not on the bench:
a bench the model does not describe may separate less.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.experiments.excite import Excitation
from fdtde.diagnosis.settings import DEFAULT, DiagnosisSettings
from fdtde.model.faults import ALL, FaultSpec
from fdtde.model.params import Preset
from fdtde.sim.references import SEPTIC_PEAK_SPEED, PointToPointReference, pick_and_place

FAMILIES = ("speed-ladder", "load-passes", "slow-passes")
#: default sizes of the hypotheses in the check: the diagnosis study's middle sizes
DEFAULT_SIZES = {
    "internal-leakage": 2.5e-8,
    "external-leakage": 3e-9,
    "valve-gain-loss": 0.3,
    "supply-pressure-drop": 0.2,
    "friction-increase": 1.5,
    "pressure-sensor-bias": 3e5,
    "position-sensor-drift": 5e-4,
}
#: the simulated check: healthy pick-and-place, the fault arising at ONSET_S, the window, then the experiment
PREFIX_S, ONSET_S, BASE_S = 12.0, 8.0, (3.0, 7.5)


@dataclass
class SeparationDesign:
    """The chosen experiment and what the check on the model measured.

    Attributes
    ----------
    pair : tuple of str
        The two hypotheses.
    sizes : tuple of float
        Their sizes in the check.
    family : str
        The chosen candidate (:data:`FAMILIES`).
    reference : PointToPointReference
        Its motion.
    excitation : Excitation
        The motion sampled at the preset's period, for :func:`fdtde.experiments.excite.write_excitation`.
    margins : dict
        Per family: ``worst`` (the smallest relative score margin of the truth over the other),
        ``cases`` (truth, day, scores, margin).
    required : float
        The relative margin the bank's decision needs.
    separates : bool
        ``margins[family]["worst"] > required``.
    """

    pair: tuple[str, str]
    sizes: tuple[float, float]
    family: str
    reference: PointToPointReference
    excitation: Excitation
    margins: dict[str, Any] = field(default_factory=dict)
    required: float = 0.0
    separates: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "pair": list(self.pair),
            "sizes": list(self.sizes),
            "family": self.family,
            "separates": self.separates,
            "required_relative_margin": self.required,
            "margins": self.margins,
            "excitation": self.excitation.to_dict(),
            "reference": self.reference.to_dict(),
        }


def _moves(speeds: list[float], travel: float, hold_s: float = 0.3, pass_s: float = 3.0):
    """Out-and-back septic moves (``+L/2, −L, +L/2`` from 0, ``L/2 ≤ travel``) at each peak speed."""
    pos, moves, holds = [0.0], [], []
    for s in speeds:
        L = min(2.0 * travel, s * pass_s)
        for target in (L / 2, -L / 2, 0.0):
            moves.append(SEPTIC_PEAK_SPEED * abs(target - pos[-1]) / s)
            holds.append(hold_s)
            pos.append(target)
    return pos, moves, holds


def candidates(preset: Preset, *, travel: float, speed: float, pressure: float) -> dict[str, PointToPointReference]:
    """The candidate experiments within the limits (module docstring).

    Parameters
    ----------
    preset : Preset
        The model (``g_a`` and the damping turn the pressure limit into a speed).
    travel, speed, pressure : float
        Largest ``|y_d|`` [m], speed [m/s], load pressure [Pa].

    Returns
    -------
    dict of str to PointToPointReference
    """
    p = preset.plant
    b = p.g_b + p.k_f + p.f_c
    v = min(speed, 0.9 * p.g_a * pressure / b)
    families = {
        "speed-ladder": [float(s) for s in np.geomspace(0.05 * v, v, 5)],
        "load-passes": [v, 0.05 * v, v, 0.05 * v],
        "slow-passes": [0.1 * v, 0.2 * v, 0.1 * v, 0.2 * v],
    }
    out = {}
    for name, speeds in families.items():
        pos, moves, holds = _moves(speeds, travel)
        out[name] = PointToPointReference(tuple(pos), tuple(moves), tuple(holds), kind="separation")
    return out


def _after_prefix(ref: PointToPointReference, seed: int) -> tuple[PointToPointReference, float]:
    """A pick-and-place prefix of :data:`PREFIX_S`, back to 0, then ``ref``; and when ``ref`` starts."""
    pre = pick_and_place(seed=seed, duration_s=PREFIX_S - 4.0)
    back = max(0.4, SEPTIC_PEAK_SPEED * abs(pre.positions[-1]) / 0.01)
    start = sum(pre.moves) + sum(pre.holds) + 0.5 + back
    joined = PointToPointReference(
        positions=pre.positions + (0.0,) + ref.positions[1:],
        moves=pre.moves + (back,) + ref.moves,
        holds=pre.holds + (0.5,) + ref.holds,
        kind="separation",
    )
    return joined, start


def check(
    preset: Preset,
    ref: PointToPointReference,
    pair: tuple[str, str],
    sizes: tuple[float, float],
    *,
    days: tuple[int, ...] = (100, 103, 105),
    settings: DiagnosisSettings = DEFAULT,
) -> list[dict[str, Any]]:
    """Simulate each hypothesis as the truth on each day and fit the pair jointly (module docstring).

    Parameters
    ----------
    preset : Preset
        The model, simulated as the plant.
    ref : PointToPointReference
        The candidate experiment.
    pair : tuple of str
        The two hypotheses.
    sizes : tuple of float
        Their sizes as the truth.
    days : tuple of int
        Day seeds.
    settings : DiagnosisSettings
        The bank's settings.

    Returns
    -------
    list of dict
        ``truth, day, score_truth, score_other, margin`` (relative: ``(truth − other)/truth``).
    """
    from fdtde.diagnosis.bank_healthy import measured_damping
    from fdtde.diagnosis.equations import equation_residuals
    from fdtde.diagnosis.separation import joint_candidates
    from fdtde.diagnosis.signatures import signatures
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import replay_estimator
    from fdtde.sim.scenarios import fault_scenario
    from fdtde.sim.simulate import simulate

    # the residuals as a calibration on this preset computes them (its estimator's command delay)
    delay = replay_estimator(ResidualEstimator.from_preset_table(preset.estimator), preset).command_delay
    out = []
    for k, (truth, size) in enumerate(zip(pair, sizes)):
        other = pair[1 - k]
        for j, day in enumerate(days):
            joined, start = _after_prefix(ref, seed=j + 1)
            duration = start + sum(ref.moves) + sum(ref.holds) + 1.0
            scen = replace(
                fault_scenario([FaultSpec(truth, size, 8.0, ONSET_S)], duration_s=duration), reference=joined
            )
            run = simulate(preset, scen, seeds=[7_000 + 10 * j + k], days=[day]).run(0)
            res = equation_residuals(run, preset.plant, command_delay=delay)
            t = res.time
            base = slice(int(np.searchsorted(t, BASE_S[0])), int(np.searchsorted(t, BASE_S[1])))
            damping = measured_damping(res, preset.plant, base, settings.friction_v)
            sigs = signatures(res, preset.plant, damping=damping)
            win = slice(int(np.searchsorted(t, ONSET_S)), int(np.searchsorted(t, ONSET_S + settings.window_s)))
            cands = joint_candidates(
                res, preset.plant, base, win, sigs, res, start_s=start + 0.5, damping=damping, settings=settings
            )
            sc = {c["fault"]: c["score"] for c in cands}
            s_t, s_o = float(sc.get(truth, 0.0)), float(sc.get(other, 0.0))
            out.append(
                {
                    "truth": truth,
                    "day": day,
                    "score_truth": s_t,
                    "score_other": s_o,
                    "margin": (s_t - s_o) / s_t if s_t > 0 else -1.0,
                }
            )
    return out


def design_separation(
    preset: str | Preset,
    pair: tuple[str, str],
    *,
    sizes: tuple[float, float] | None = None,
    travel: float = 0.015,
    speed: float = 0.010,
    pressure: float | None = None,
    days: tuple[int, ...] = (100, 103, 105),
    settings: DiagnosisSettings = DEFAULT,
    progress: Callable[[str], None] | None = None,
) -> SeparationDesign:
    """The candidate experiment that separates ``pair`` best on the model, and whether it does.

    Parameters
    ----------
    preset : str or Preset
        The bank's model (the calibration's preset), or its name.
    pair : tuple of str
        Two faults of :data:`fdtde.model.faults.ALL`.
    sizes : tuple of float, optional
        Their sizes in the check (default :data:`DEFAULT_SIZES`; give the sizes the bank fitted).
    travel, speed : float
        Largest ``|y_d|`` [m] and speed [m/s].
    pressure : float, optional
        Largest load pressure [Pa]; default 60 % of the supply.
    days : tuple of int
        Day seeds of the check.
    settings : DiagnosisSettings
        The bank's decision margins.
    progress : callable, optional
        Called with a short message per candidate.

    Returns
    -------
    SeparationDesign

    Raises
    ------
    UsageError
        Unknown faults, the same fault twice, or limits that leave no room.
    """
    a, b = pair
    if a not in ALL or b not in ALL or a == b:
        raise UsageError(f"--separate needs two different faults of: {', '.join(ALL)}")
    sizes = sizes if sizes is not None else (DEFAULT_SIZES[a], DEFAULT_SIZES[b])
    if not isinstance(preset, Preset):
        from fdtde.model.presets import load_preset

        preset = load_preset(preset)
    pressure = 0.6 * preset.plant.P_s if pressure is None else float(pressure)
    if not (travel > 0 and speed > 0 and pressure > 0):
        raise UsageError("--separate needs positive travel, speed and pressure limits")
    say = progress or (lambda _m: None)
    margins: dict[str, Any] = {}
    refs = candidates(preset, travel=travel, speed=speed, pressure=pressure)
    for name, ref in refs.items():
        say(f"checking {name} on {len(days)} days x 2 hypotheses")
        cases = check(preset, ref, (a, b), sizes, days=days, settings=settings)
        margins[name] = {"worst": min(c["margin"] for c in cases), "cases": cases}
    best = max(margins, key=lambda n: margins[n]["worst"])
    # the decision's margin: the larger of the absolute and relative ones, at the smallest true score
    lowest = min(c["score_truth"] for c in margins[best]["cases"])
    required = max(settings.score_rel_margin, settings.score_margin / lowest if lowest > 0 else np.inf)
    ref = refs[best]
    tau = preset.sensors.sample_period
    t = np.arange(int(round((sum(ref.moves) + sum(ref.holds) + 1.0) / tau)) + 1) * tau
    exc = Excitation(
        time=t,
        derivatives=np.ascontiguousarray(ref.derivatives(t)),
        limits={"travel_m": travel, "speed_m_s": speed, "load_pressure_pa": pressure},
        settings={
            "kind": f"separation:{best}",
            "pair": [a, b],
            "duration_s": float(t[-1]),
            "sample_period_s": tau,
            "preset": preset.name,
        },
    )
    return SeparationDesign(
        pair=(a, b),
        sizes=(float(sizes[0]), float(sizes[1])),
        family=best,
        reference=ref,
        excitation=exc,
        margins=margins,
        required=float(required),
        separates=bool(margins[best]["worst"] > required),
    )
