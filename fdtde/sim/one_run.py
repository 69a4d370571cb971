"""One closed-loop run from the command line's terms (``fdtde simulate``): :class:`RunSpec`, in memory or to a file.

:class:`~fdtde.sim.simulate.ClosedLoop` simulates batches from a preset and a scenario; a
:class:`RunSpec` is what a user names for one run (a preset by name, a scenario or faults, a
controller and its gains, sensor changes) and builds that loop. :func:`simulate_to` writes the
run chunk by chunk, so a day at 1 kHz is written in bounded memory.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Callable, Sequence

import numpy as np

from fdtde._util.errors import UsageError
from fdtde.control import load_gains, make_controller
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.io.chunks import CHUNK_SAMPLES
from fdtde.io.run import CORE_SIGNALS, Run
from fdtde.model.faults import FaultSpec
from fdtde.model.params import Preset
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import fault_scenario, make_scenario
from fdtde.sim.simulate import ClosedLoop


@dataclass(frozen=True)
class RunSpec:
    """One simulated run, in the terms of :func:`fdtde.simulate` (its parameters are documented there)."""

    preset: str | Preset = "paper"
    scenario: str = "healthy"
    controller: str = "ftc"
    gains: str | Path | None = None
    duration_s: float | None = None
    seed: int = 0
    ct0: float | None = None
    alpha: float | None = None
    onset_s: float | None = None
    estimator: ResidualEstimator | dict | None = None
    pressure_noise: float | None = None
    position_quantum: float | None = None
    profile: str = "sine"
    profile_seed: int = 0
    day: int = 0
    faults: Sequence[FaultSpec] | None = None

    @classmethod
    def of(cls, **kwargs: Any) -> "RunSpec":
        """A spec from keyword arguments, an unknown one refused by name (:class:`UsageError`)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise UsageError(f"simulate has no parameter {', '.join(map(repr, unknown))}")
        return cls(**kwargs)

    def _preset(self) -> Preset:
        p = self.preset if isinstance(self.preset, Preset) else load_preset(self.preset)
        changes: dict[str, Any] = {
            k: v
            for k, v in (("pressure_noise_std", self.pressure_noise), ("position_quantum", self.position_quantum))
            if v is not None
        }
        if changes:
            p = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, **changes))
        return p

    def _scenario(self) -> Any:
        if self.faults:
            if self.scenario != "healthy" or self.ct0 is not None:
                raise UsageError("give either a leak scenario (--scenario, --ct0) or faults (--fault), not both")
            return fault_scenario(
                list(self.faults),
                duration_s=30.0 if self.duration_s is None else self.duration_s,
                profile=self.profile,
                profile_seed=self.profile_seed,
            )
        return make_scenario(
            self.scenario,
            duration_s=self.duration_s,
            ct0=self.ct0,
            alpha=self.alpha,
            onset_s=self.onset_s,
            profile=self.profile,
            profile_seed=self.profile_seed,
        )

    def loop(self) -> ClosedLoop:
        """The closed loop that simulates this run (one seed, one day).

        Returns
        -------
        ClosedLoop
        """
        p = self._preset()
        scen = self._scenario()
        gains = self.gains
        source = str(gains) if gains else (f"preset {p.name}" if p.controllers else "defaults")
        ctrl = make_controller(self.controller, p.gains(load_gains(gains) if gains else None), source)
        estimator = self.estimator
        if isinstance(estimator, dict):  # some settings changed: on top of the preset's
            estimator = ResidualEstimator.from_preset_table(p.estimator).with_overrides(estimator)
        return ClosedLoop(p, scen, seeds=[self.seed], controller=ctrl, estimator=estimator, days=[self.day])

    def run(self) -> Run:
        """The whole run in memory (measurements and ground truth)."""
        return self.loop().advance().run(0)


def write_simulated(
    spec: RunSpec,
    path: str | Path,
    *,
    chunk_samples: int = CHUNK_SAMPLES,
    progress: Callable[[int], Any] | None = None,
) -> dict[str, Any]:
    """Simulate ``spec`` and write it as an fdtde MCAP log, ``chunk_samples`` at a time.

    Parameters
    ----------
    spec : RunSpec
        The run.
    path : str or Path
        The ``.mcap`` file (written atomically: a temporary file, then renamed).
    chunk_samples : int
        Samples simulated and written at a time.
    progress : callable, optional
        ``progress(total_samples)`` returning a tqdm-like bar (``update(n)``, ``close()``).

    Returns
    -------
    dict
        ``samples``, ``metadata`` and the tracking indices ``rms_error_mm``, ``rms_effort_v``.
    """
    from fdtde._util.atomic import atomic_output
    from fdtde.io.mcap.writer import RunWriter

    loop = spec.loop()
    bar = progress(loop.samples) if progress else None
    sq_e = sq_u = 0.0
    with atomic_output(path) as fh:
        writer = None
        while not loop.done:
            run = loop.advance(chunk_samples).run(0)
            if writer is None:
                writer = RunWriter(
                    fh,
                    metadata=run.metadata,
                    start_ns=run.start_ns,
                    period=loop.tau,
                    extra=tuple(k for k in run.signals if k not in CORE_SIGNALS),
                )
            writer.write(run)
            sq_e += float(np.sum((run["x1"] - run["y_d"]) ** 2))
            sq_u += float(np.sum(run["u"] ** 2))
            if bar is not None:
                bar.update(len(run))
        if writer is not None:  # a run has at least one chunk
            writer.close()
    if bar is not None:
        bar.close()
    n = loop.samples
    return {
        "samples": n,
        "metadata": loop.metadata[0],
        "rms_error_mm": float(np.sqrt(sq_e / n)) * 1e3,
        "rms_effort_v": float(np.sqrt(sq_u / n)),
    }


def simulate(
    *,
    preset: str | Preset = "paper",
    scenario: str = "healthy",
    controller: str = "ftc",
    gains: str | Path | None = None,
    duration_s: float | None = None,
    seed: int = 0,
    ct0: float | None = None,
    alpha: float | None = None,
    onset_s: float | None = None,
    estimator: ResidualEstimator | dict | None = None,
    pressure_noise: float | None = None,
    position_quantum: float | None = None,
    profile: str = "sine",
    profile_seed: int = 0,
    day: int = 0,
    faults: Sequence[FaultSpec] | None = None,
) -> Run:
    """One closed-loop run of the EHA (eq. 6-8) with sensors and an optional leak (eq. 3-4).

    Parameters
    ----------
    preset : str or Preset
        Plant and sensors (``paper``, ``paper-literal`` or a TOML path).
    scenario : {"healthy", "leak-abrupt", "leak-incipient"}
        The fault scenario.
    controller : str
        ``ftc`` (the paper's), ``bctde``, ``pid`` or an ablation.
    gains : path, optional
        Controller gains TOML; default the paper's.
    duration_s : float, optional
        Seconds (default 30).
    seed : int
        Noise seed.
    ct0, alpha, onset_s : float, optional
        Leak size C_t0 [m³/(s·Pa½)], evolution rate α [1/s], onset T_m [s].
    estimator : ResidualEstimator, optional
        SOED and TDE settings in the loop.
    pressure_noise : float, optional
        Std of each chamber pressure's noise [Pa]; default the preset's.
    position_quantum : float, optional
        Position resolution [m]; default the preset's.
    profile : str
        Reference: ``sine`` (the paper's), ``multisine``, ``trapezoid``, ``pick-and-place`` or
        ``csv:FILE`` (columns ``t`` [s], ``y_d`` [m]); see :mod:`fdtde.sim.references`.
    profile_seed : int
        Seed of a pick-and-place profile.
    day : int
        Day seed of a bench-grade preset (oil temperature, pressure-sensor biases).
    faults : sequence of FaultSpec, optional
        Faults of :mod:`fdtde.model.faults` (any of them, one or several at once), instead of
        ``scenario``'s leak; each carries its own size, α and onset.

    Returns
    -------
    Run
        Measurements and ground truth (``x1, x2, x3, c_t, delta``); write it with
        :func:`fdtde.io.mcap.writer.write_run`, or simulate it to a file with :func:`simulate_to`.
    """
    return RunSpec(**locals()).run()


def simulate_to(
    path: str | Path, *, chunk_samples: int = CHUNK_SAMPLES, progress: Any = None, **kwargs: Any
) -> dict[str, Any]:
    """Simulate one run (the arguments of :func:`simulate`) and write it as an fdtde MCAP log, chunk by chunk.

    Memory holds one chunk, so a day at 1 kHz (``duration_s=86400``) is written in bounded memory;
    the log is the one ``write_run(simulate(...), path)`` writes (tests/test_stream.py).

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file (written atomically: a temporary file, then renamed).
    chunk_samples : int
        Samples simulated and written at a time.
    progress : callable, optional
        ``progress(total_samples)`` returning a tqdm-like bar (``update(n)``, ``close()``).
    **kwargs
        As :func:`simulate`.

    Returns
    -------
    dict
        ``samples``, ``metadata`` and the tracking indices ``rms_error_mm``, ``rms_effort_v``.
    """
    return write_simulated(RunSpec.of(**kwargs), path, chunk_samples=chunk_samples, progress=progress)
