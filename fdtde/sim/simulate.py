"""Simulate batches of closed-loop EHA runs and return them as :class:`SimBatch`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import dataclasses
import logging
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

from fdtde._util.logonce import ONCE
from fdtde.control import Controller, make_controller
from fdtde._util.errors import UsageError
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import Residual
from fdtde.model.faults import fault_array
from fdtde.model.params import I_FEXT, I_GA, EhaParams, Preset
from fdtde.io.run import Run
from fdtde.sim.loop import O_Y, SIGNALS, closed_loop, closed_loop_serial
from fdtde.sim.metadata import batch_metadata, run_metadata
from fdtde.sim.scenarios import Scenario

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.model.bench import BenchEffects


log = logging.getLogger(__name__)
log.addFilter(ONCE)  # a warning once per cause per process: a sweep says a reference's jerk once


@dataclass
class SimBatch:
    """Output of :func:`simulate`: ``data (n, len(SIGNALS), T)``, controller states, metadata."""

    time: np.ndarray
    data: np.ndarray
    controller_states: np.ndarray
    state_names: tuple[str, ...]
    reference: np.ndarray
    metadata: list[dict]
    stamp_offsets: np.ndarray | None = None

    def __len__(self) -> int:
        return self.data.shape[0]

    def signal(self, name: str) -> np.ndarray:
        """Signal ``name`` of every run, shape (n, T)."""
        if name == "y_d":
            return np.broadcast_to(self.reference[:, 0], (len(self), self.time.size))
        if name in self.state_names:
            return self.controller_states[:, self.state_names.index(name)]
        return self.data[:, SIGNALS.index(name)]

    def __getitem__(self, name: str) -> np.ndarray:
        """Signal ``name`` of every run, shape (n, T) (same as :meth:`signal`)."""
        return self.signal(name)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the recorded signals and controller states."""
        return SIGNALS + ("y_d",) + self.state_names

    def residuals(
        self, model: Preset, estimator: ResidualEstimator, model_params: np.ndarray | None = None
    ) -> list[Residual]:
        """The in-loop residuals of every run (identical to replaying their logs offline).

        Parameters
        ----------
        model : Preset
            The model the loop's estimator assumed.
        estimator : ResidualEstimator
            The loop's estimator settings.
        model_params : ndarray, shape (n, P), optional
            Per-run packed parameters the loop assumed (parameter spread), else ``model``'s.

        Returns
        -------
        list of Residual
        """
        psi = np.stack([self.signal(k) for k in ("psi1", "psi2", "psi3")], axis=2)
        p_l = self.signal("p1") - self.signal("p2")
        dhat = self.signal("delta_hat")
        u = self.signal("u")
        out = []
        for i in range(len(self)):
            m = (
                model
                if model_params is None
                else dataclasses.replace(model, plant=EhaParams.from_packed(model_params[i], kind=model.plant.kind))
            )
            out.append(
                Residual(
                    time=self.time, psi=psi[i], delta_hat=dhat[i], estimator=estimator, model=m, p_l=p_l[i], u=u[i]
                )
            )
        return out

    def run(self, i: int) -> Run:
        """Run ``i`` as a :class:`Run` (copies)."""
        sig = {name: self.data[i, j].copy() for j, name in enumerate(SIGNALS)}
        sig["y_d"] = self.reference[:, 0].copy()
        for j, name in enumerate(self.state_names):
            sig[name] = self.controller_states[i, j].copy()
        time = self.time.copy() if self.stamp_offsets is None else self.time + self.stamp_offsets[i]
        return Run(time=time, signals=sig, metadata=dict(self.metadata[i]))


#: run-samples from which a batch is spread over Numba's threads by default (fewer: this thread)
PARALLEL_SAMPLES = 1_000_000


def simulate(
    preset: Preset,
    scenarios: Scenario | Sequence[Scenario],
    *,
    seeds: Sequence[int] | int = 0,
    controller: Controller | None = None,
    estimator: ResidualEstimator | None = None,
    substeps: int = 10,
    model: Preset | None = None,
    plant_params: np.ndarray | None = None,
    model_params: np.ndarray | None = None,
    load_steps: np.ndarray | None = None,
    threads: bool | None = None,
    reference: np.ndarray | None = None,
    pressure_rate: np.ndarray | None = None,
    days: Sequence[int] | int = 0,
) -> SimBatch:
    """Simulate closed-loop runs, one per (scenario, seed) pair.

    Parameters
    ----------
    preset : Preset
        The plant (true parameters) and sensors.
    scenarios : Scenario or sequence of Scenario
        One scenario for all seeds, or one per run (then ``len(seeds)`` must match).
    seeds : int or sequence of int
        Noise seeds, one per run.
    controller : Controller, optional
        Default the FTC with the preset's ``[controllers.ftc]`` gains, else the paper's.
    estimator : ResidualEstimator, optional
        SOED + TDE settings used inside the loop; default the preset's ``[estimator]`` table,
        else the defaults.
    substeps : int
        RK4 steps per control period.
    model : Preset, optional
        Parameters the controller and estimator assume (default: the plant's).
    plant_params : ndarray, shape (n, P), optional
        Packed plant parameters per run (parameter spread); default the preset's for all.
    model_params : ndarray, shape (n, P), optional
        Packed parameters the controller and estimator assume, per run; default ``model``'s.
    load_steps : ndarray, shape (n, 2), optional
        ``[t_step, ΔF_ext]`` per run: a step of the external load; default none.
    threads : bool, optional
        Spread runs over Numba's threads; False runs them in this thread (worker processes of a
        sweep, which parallelize over chunks instead). Default: threads for a batch of at least
        :data:`PARALLEL_SAMPLES` run-samples, this thread below (the threaded kernel takes ~18 s to
        compile on a first run, the serial one ~8 s, and a few runs gain nothing from threads).
    reference : ndarray, shape (T, 4), optional
        ``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at the samples, replacing the scenario's sine (replay twin).
    pressure_rate : ndarray, shape (n, T), optional
        Extra load-pressure rate [Pa/s] held over each period (a reconstructed disturbance).
    days : int or sequence of int
        Day seeds of a bench-grade plant (``preset.bench``): the oil temperature offset and the
        pressure sensors' biases of that day, apart from the noise seed. Ignored for eq. (6).

    Returns
    -------
    SimBatch

    Notes
    -----
    This is :class:`ClosedLoop` advanced over the whole duration in one chunk; a run too long
    for memory is simulated chunk by chunk with it (``fdtde simulate --duration 86400``).
    """
    return ClosedLoop(
        preset,
        scenarios,
        seeds=seeds,
        controller=controller,
        estimator=estimator,
        substeps=substeps,
        model=model,
        plant_params=plant_params,
        model_params=model_params,
        load_steps=load_steps,
        threads=threads,
        reference=reference,
        pressure_rate=pressure_rate,
        days=days,
    ).advance()


def _batch_arrays(
    preset: Preset,
    model: Preset,
    n: int,
    plant_params: np.ndarray | None,
    model_params: np.ndarray | None,
    load_steps: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-run plant and model parameters and load steps, the preset's where not given, shapes checked."""
    plant_p = (
        np.tile(preset.plant.pack(), (n, 1))
        if plant_params is None
        else np.ascontiguousarray(plant_params, dtype=float)
    )
    if plant_p.shape != (n, preset.plant.pack().size):
        raise UsageError(f"plant_params must have shape ({n}, {preset.plant.pack().size})")
    steps = np.full((n, 2), [np.inf, 0.0]) if load_steps is None else np.ascontiguousarray(load_steps, float)
    if steps.shape != (n, 2):
        raise UsageError(f"load_steps must have shape ({n}, 2)")
    model_p = (
        np.tile(model.plant.pack(), (n, 1)) if model_params is None else np.ascontiguousarray(model_params, dtype=float)
    )
    if model_p.shape != plant_p.shape:
        raise UsageError(f"model_params must have shape {plant_p.shape}")
    return plant_p, model_p, steps


class ClosedLoop:
    """A batch of closed-loop runs simulated chunk after chunk (the arguments of :func:`simulate`).

    Everything a run carries from one sample to the next — plant, sensor lags, controller and
    estimator state, the noise generators — is kept between calls of :meth:`advance`, so a run
    simulated in chunks is the run simulated at once, bit for bit (tests/test_stream.py), and
    memory holds one chunk. Point-to-point and periodic references are evaluated per chunk; a
    CSV reference is smoothed over each chunk (exact away from the chunk's ends only).
    """

    def __init__(
        self,
        preset: Preset,
        scenarios: Scenario | Sequence[Scenario],
        *,
        seeds: Sequence[int] | int = 0,
        controller: Controller | None = None,
        estimator: ResidualEstimator | None = None,
        substeps: int = 10,
        model: Preset | None = None,
        plant_params: np.ndarray | None = None,
        model_params: np.ndarray | None = None,
        load_steps: np.ndarray | None = None,
        threads: bool | None = None,
        reference: np.ndarray | None = None,
        pressure_rate: np.ndarray | None = None,
        days: Sequence[int] | int = 0,
    ) -> None:
        controller = controller or make_controller("ftc", preset.gains(), f"preset {preset.name}")
        estimator = estimator or ResidualEstimator.from_preset_table(preset.estimator)
        seeds = [seeds] if isinstance(seeds, (int, np.integer)) else list(seeds)
        scen = [scenarios] * len(seeds) if isinstance(scenarios, Scenario) else list(scenarios)
        if len(scen) != len(seeds):
            raise UsageError(f"{len(scen)} scenarios but {len(seeds)} seeds")
        if not seeds:
            raise UsageError("nothing to simulate: no seeds")
        if substeps < 1:
            raise UsageError("substeps must be >= 1")
        durations = {s.duration_s for s in scen}
        refs = {s.reference for s in scen}
        if len(durations) != 1 or len(refs) != 1:
            raise UsageError("runs in one batch must share duration and reference")
        tau = preset.sensors.sample_period
        T = int(round(scen[0].duration_s / tau)) + 1
        if reference is not None:
            T = int(reference.shape[0])
        n = len(seeds)
        model = model or preset
        plant_p, model_p, steps = _batch_arrays(preset, model, n, plant_params, model_params, load_steps)
        days = [int(days)] * n if isinstance(days, (int, np.integer)) else [int(d) for d in days]
        if len(days) != n:
            raise UsageError(f"{len(days)} day seeds for {n} runs")
        if preset.bench is not None and pressure_rate is not None:
            raise UsageError("an extra pressure rate (replay twin) needs the model plant, not a bench preset")
        self.preset, self.model, self.scen, self.seeds, self.days = preset, model, scen, seeds, days
        if threads is None:  # a few runs in this thread: the serial kernel compiles in half the time
            threads = n > 1 and n * T >= PARALLEL_SAMPLES
        self.controller, self.estimator, self.substeps, self.threads = controller, estimator, int(substeps), threads
        self.tau, self.samples, self.k = tau, T, 0
        self._reference, self._pressure_rate = reference, pressure_rate
        self.plant_p, self.model_p, self.steps = plant_p, model_p, steps
        self.fault = np.array([[s.fault.onset_s, s.fault.alpha, s.fault.ct0] for s in scen])
        self.faults = np.ascontiguousarray(np.stack([fault_array(s.faults) for s in scen]))
        self.cs = np.tile(controller.initial_state(), (n, 1))
        self._noise = [np.random.default_rng(int(seed)) for seed in seeds]  # as pressure_noise draws
        self._start(float(self._ref(0, 1)[0, 0]))
        self._jerk_warned = False
        self._jitter = None
        if preset.bench is not None and preset.bench.stamp_jitter_s > 0:
            self._jitter = [np.random.default_rng([int(s), 7]) for s in seeds]
        common = batch_metadata(preset, model, scen[0], controller, estimator, substeps=self.substeps, tau=tau)
        on_bench = preset.bench is not None
        self.metadata = [run_metadata(common, sc, s, d if on_bench else None) for sc, s, d in zip(scen, seeds, days)]

    def _start(self, y0: float) -> None:
        """The plant's and sensors' state at the runs' start: at rest at ``y0``, the load balanced."""
        n = len(self.seeds)
        if self.preset.bench is None:
            from fdtde.sim.loop import initial_carry

            x0 = np.zeros((n, 3))
            x0[:, 0] = y0
            x0[:, 2] = self.plant_p[:, I_FEXT] / self.plant_p[:, I_GA]  # static balance of the load
            self.carry = initial_carry(x0)
        else:
            from fdtde.sim.bench_loop import bench_initial_carry, bench_initial_state

            bench = self.preset.bench
            bench_p, self.bias, x0 = [], np.empty((n, 2)), np.empty((n, 5))
            for i in range(n):
                temp, self.bias[i] = day_conditions(self.days[i], bench)
                bp = bench.pack(EhaParams.from_packed(self.plant_p[i]), day_temp_k=temp)
                bench_p.append(bp)
                x0[i] = bench_initial_state(bp, y0)
            self.bench_p = np.ascontiguousarray(bench_p)
            self.carry = bench_initial_carry(x0)

    def _ref(self, k0: int, m: int) -> np.ndarray:
        if self._reference is not None:
            return np.ascontiguousarray(self._reference[k0 : k0 + m], dtype=float)
        return np.ascontiguousarray(self.scen[0].reference.derivatives(np.arange(k0, k0 + m) * self.tau), dtype=float)

    def _check_jerk(self, ref: np.ndarray) -> None:
        # The SOED is exact only while L bounds the jerk of what it differentiates; the plant
        # follows the reference, so a reference beyond L makes ψ lag (docs/estimation.md).
        lip = self.estimator.soed.lipschitz
        jerk = float(np.max(np.abs(ref[:, 3]))) if ref.size else 0.0
        if jerk > lip and not self._jerk_warned:
            self._jerk_warned = True
            log.warning(
                "WARNING: the reference's jerk reaches %.3g m/s^3, above the SOED's Lipschitz constant L = %.3g: "
                "psi is not exact at those moves and the loop may hunt (set [estimator] lipschitz)",
                jerk,
                lip,
            )

    @property
    def done(self) -> bool:
        """True when every sample has been simulated."""
        return self.k >= self.samples

    def advance(self, samples: int | None = None) -> SimBatch:
        """Simulate the next ``samples`` samples (default all that are left) of every run.

        Parameters
        ----------
        samples : int, optional
            Chunk length.

        Returns
        -------
        SimBatch
            The chunk (its ``time`` is the runs' time).
        """
        k0 = self.k
        m = self.samples - k0 if samples is None else min(int(samples), self.samples - k0)
        n, tau = len(self.seeds), self.tau
        time = np.arange(k0, k0 + m) * tau
        ref = self._ref(k0, m)
        self._check_jerk(ref)
        std = self.preset.sensors.pressure_noise_std
        noise = np.empty((n, m, 2))
        for i, rng in enumerate(self._noise):
            noise[i] = rng.standard_normal((m, 2)) * std
        out = np.empty((n, len(SIGNALS), m))
        cs_out = np.empty((n, self.controller.state_size, m))
        est, ctl = self.estimator.settings(), self.controller
        if self.preset.bench is not None:
            from fdtde.sim.bench_loop import bench_closed_loop, bench_closed_loop_serial

            bench = self.preset.bench
            loop = bench_closed_loop if self.threads else bench_closed_loop_serial
            loop(
                ctl.kernel_id,
                self.bench_p,
                self.model_p,
                self.fault,
                self.steps,
                self.carry,
                ref,
                noise,
                self.bias,
                self.preset.sensors.position_quantum,
                tau,
                self.substeps,
                bench.p_lag_s,
                int(bench.delay_samples),
                est,
                ctl.gains_vector(),
                self.cs,
                out,
                cs_out,
                self.faults,
                k0,
            )
        else:
            w_ext = (
                np.zeros((n, m))
                if self._pressure_rate is None
                else np.ascontiguousarray(
                    np.broadcast_to(self._pressure_rate, (n, self.samples))[:, k0 : k0 + m], dtype=float
                )
            )
            plain: Any = closed_loop if self.threads else closed_loop_serial
            plain(
                ctl.kernel_id,
                self.plant_p,
                self.model_p,
                self.fault,
                self.steps,
                self.carry,
                ref,
                noise,
                self.preset.sensors.position_quantum,
                tau,
                self.substeps,
                est,
                ctl.gains_vector(),
                self.cs,
                out,
                cs_out,
                w_ext,
                self.faults,
                k0,
            )
        if not np.isfinite(out[:, O_Y]).all():
            raise UsageError("simulation diverged (non-finite position); check the preset and gains")
        offsets = None
        if self._jitter is not None:
            # the logging thread's jitter on the time stamps, per run from its noise seed
            # (a logger stamps a sample after it was taken: late, never early)
            offsets = np.stack(
                [
                    np.minimum(np.abs(g.normal(0.0, self.preset.bench.stamp_jitter_s, m)), 0.4 * tau)
                    for g in self._jitter
                ]
            )
        self.k = k0 + m
        return SimBatch(
            time=time,
            data=out,
            controller_states=cs_out,
            state_names=ctl.state_names,
            reference=ref,
            metadata=[dict(md) for md in self.metadata],
            stamp_offsets=offsets,
        )


def day_conditions(day: int, bench: BenchEffects | None) -> tuple[float, np.ndarray]:
    """The slow conditions of a bench day: oil temperature offset [K] and pressure biases [Pa].

    Parameters
    ----------
    day : int
        The day seed (independent of the noise seed).
    bench : BenchEffects
        The bench's effects.

    Returns
    -------
    tuple
        ``(temperature_offset_k, biases (2,))``.
    """
    rng = np.random.default_rng([int(day), 20261214])
    if bench is None:
        raise UsageError("day conditions need the bench-grade plant ([bench] in the preset)")
    temp = float(rng.uniform(-1.0, 1.0)) * bench.temp_day_k
    return temp, rng.standard_normal(2) * bench.p_bias_std
