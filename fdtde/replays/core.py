"""A log replayed: bounded to what a replay may hold, then through each controller, shadow or twin."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

import numpy as np

from fdtde._util.errors import UsageError
from fdtde._util.metrics import rms, tracking_indices
from fdtde.control import make_controller
from fdtde.estimation.residual import SETTLE_S, compute_residual, estimator_of, model_of, uniform_period
from fdtde.io.run import Run
from fdtde.io.source import ReadOptions, source_path
from fdtde.model.fault import LeakageFault
from fdtde.model.params import Preset
from fdtde.replays.result import Replay
from fdtde.replays.shadow import reference_of, shadow_run
from fdtde.sim.scenarios import Scenario
from fdtde.sim.simulate import simulate

if TYPE_CHECKING:  # pragma: no cover
    from pathlib import Path

    from fdtde.io.chunks import LogChunks

#: the replay modes (the package's docstring)
MODES = ("shadow", "twin")
#: the log's δ̂ is smoothed at zero phase over this long before the twin is driven with it [s]
SMOOTH_S = 0.05

#: samples of the longest log replayed whole (~1.4 h at 200 Hz: a twin replay of three controllers holds
#: ~0.65 kB a sample, 0.72 GiB for 720 k samples, tests/benchmarks/test_long_log.py)
MAX_SAMPLES = 1_000_000


def bounded_run(log: "LogChunks", window: tuple[float, float] | None, *, path: str | None = None) -> Run:
    """The run a replay holds: the log, read no further than :data:`MAX_SAMPLES`, or its ``window``.

    Parameters
    ----------
    log : LogChunks
        The log.
    window : (float, float) or None
        ``t0, t1`` [s of log time]; the run returned starts at time 0 and carries no exact
        reference (a simulated log's is for the log's own clock: :func:`reference_of` then
        differentiates ``y_d``).
    path : str, optional
        Named in errors.

    Returns
    -------
    Run

    Raises
    ------
    UsageError
        More than :data:`MAX_SAMPLES` samples (without a window, or in it).
    """
    over = False
    if window is not None:
        t0, t1 = (float(x) for x in window)
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
            raise UsageError(f"a replay window needs T0 < T1 [s], got {t0:g}, {t1:g}")
        run = log.window(t0, t1)
        md = {k: v for k, v in run.metadata.items() if k != "reference"}
        md["replay_window_s"] = [t0, t1]
        run = Run(
            time=run.time - run.time[0], signals=run.signals, metadata=md, start_ns=run.start_ns, report=run.report
        )
        over = len(run) > MAX_SAMPLES
    elif log._run is not None:
        run = log._run
        over = len(run) > MAX_SAMPLES
    elif log.span_s is not None and _period(log) * MAX_SAMPLES < log.span_s:
        # known from the index: refused before reading
        raise UsageError(_too_long(path, f"log spans {log.span_s:.0f} s, more than {MAX_SAMPLES} samples"))
    else:
        parts, n = [], 0
        for chunk in log:  # read no further than the cap
            n += len(chunk)
            over = n > MAX_SAMPLES
            if over:
                break
            parts.append(chunk)
        run = log._join(parts) if parts else log.read()  # (an empty log: read() words what is wrong)
    if over:
        what = f"window has {len(run)} samples" if window else f"log has more than {MAX_SAMPLES} samples"
        raise UsageError(_too_long(path, what))
    return run


def _period(log: "LogChunks") -> float:
    try:
        p = float(log.metadata.get("sample_period_s", float("nan")))
    except (TypeError, ValueError):
        p = float("nan")
    return p if np.isfinite(p) and p > 0 else float("inf")  # unknown: never refused before reading


def _too_long(path: str | None, what: str) -> str:
    return (
        f"{path + ': ' if path else ''}a replay holds the log and every controller's traces whole and this "
        f"{what} (at most {MAX_SAMPLES}); replay a window of it: "
        "--window T0,T1 [s] (in Python: a Run cut to that window)"
    )


def replay_run(
    run: Run,
    controllers: Sequence[str],
    mode: str,
    *,
    preset: str | Preset | None = None,
    gains: dict | None = None,
    path: str | None = None,
) -> Replay:
    """Replay ``run`` (in memory) through ``controllers`` in ``mode``.

    Parameters
    ----------
    run : Run
        A log.
    controllers : sequence of str
        Controller names (:data:`fdtde.control.CONTROLLERS`).
    mode : {"shadow", "twin"}
        See the module docstring.
    preset : str or Preset, optional
        Model; default the log's own, else ``paper``.
    gains : dict, optional
        Parsed gains TOML.
    path : str, optional
        Named in error messages.

    Returns
    -------
    Replay
    """
    if mode not in MODES:
        raise UsageError(f"unknown replay mode {mode!r} (known: shadow, twin)")
    model = model_of(run, preset)
    tau = uniform_period(run, path)
    est = estimator_of(run, model, explicit=preset is not None)
    ref = reference_of(run, tau)
    out: dict[str, Any] = {
        "mode": mode,
        "model": model.name,
        "controllers": {},
        "traces": {},
        "time": run.time,
        "command_unit": model.plant.command_unit,
    }
    effort = f"rms_effort_{model.plant.command_key}"
    if mode == "shadow":
        _shadow(run, controllers, model, est, ref, tau, gains, out)
        out["logged"] = {effort: rms(run["u"])}
    else:
        _twin(run, controllers, model, est, ref, tau, gains, out, path=path)
        e_mm, u_v = tracking_indices(run["y"] - run["y_d"], run["u"])
        out["logged"] = {"rms_error_mm": e_mm, effort: u_v}
    return Replay(**out)


def _shadow(
    run: Run, controllers: Sequence[str], model: Preset, est: Any, ref: np.ndarray, tau: float, gains: Any, out: dict
) -> None:
    """Each controller's commands on the recorded measurements, into ``out``."""
    pl = model.plant.load_pressure(run["p1"], run["p2"])
    effort, diff = f"rms_effort_{model.plant.command_key}", f"rms_command_diff_{model.plant.command_key}"
    for name in controllers:
        c = make_controller(name, model.gains(gains))
        u = shadow_run(
            c.kernel_id,
            c.gains_vector(),
            c.initial_state(),
            model.plant.pack(),
            est.settings(),
            np.ascontiguousarray(run["y"]),
            np.ascontiguousarray(pl),
            np.ascontiguousarray(run["u"]),
            ref,
            tau,
        )
        out["controllers"][name] = {effort: rms(u), diff: rms(u - run["u"])}
        out["traces"][name] = {"u": u}


def _injected_rate(run: Run, model: Preset, est: Any, tau: float, path: str | None) -> np.ndarray:
    """The pressure rate the twin is driven with: what the log shows beyond the model."""
    from fdtde._util.savgol import savgol_filter
    from fdtde.model.plant import true_lumped_disturbance

    res = compute_residual(run, preset=model, estimator=est, path=path)
    p = model.plant
    pl = p.load_pressure(run["p1"], run["p2"])
    # the log's δ̂ carries the TDE's own noise (RMS ~2 m/s³ per sample); injected raw, the
    # twin's TDE would see it twice. Smoothed at zero phase over SMOOTH_S it keeps the leak's step.
    win = max(5, int(round(SMOOTH_S / tau)) | 1)
    delta = savgol_filter(np.nan_to_num(res.delta_hat), win, 2)
    # what the model already produces along the logged trajectory is not injected again
    own = true_lumped_disturbance(np.column_stack([res.psi[:, 0], res.psi[:, 1], pl]), 0.0, p)
    if p.pump:
        # a pump rig's unexplained δ is mostly its load (mismatched: δ ≈ −g_b·d1 at the frequencies the
        # smoothing keeps). Injected as a pressure rate it would need a steady pump flow to cancel (its
        # leakage h_b is tiny), which a load does not; its matched equivalent, with the twin's pressure
        # state shifted by d1/g_a, is the rate (ḋ1 + h_b·d1)/g_a (docs/controllers.md, "Replay")
        # d1 measured from the mechanics equation on the smoothed log, ÿ − g_a·P_L + g_b·ẏ, rather
        # than through δ̂ (whose g_b²·ψ2 terms carry the SOED's noise times 2e6 on such a model)
        v_s = savgol_filter(np.asarray(run["y"], float), win, 2, deriv=1, delta=tau)
        a_s = savgol_filter(np.asarray(run["y"], float), win, 2, deriv=2, delta=tau)
        d1 = a_s - p.g_a * savgol_filter(pl, win, 2) + p.g_b * v_s
        w = (np.gradient(d1, tau) + p.h_b * d1) / p.g_a
    else:
        w = (delta - own) / p.g_a  # an extra δ enters as g_a·(pressure rate)
    w = np.concatenate([w[1:], w[-1:]])  # δ̂_k describes the period before sample k
    # the estimator's start-up transient is not a disturbance of the bench: nothing is injected before
    # it settles (on a stiff model, e.g. a pump's, it is large enough to throw the twin off its travel)
    w[res.time - res.time[0] < SETTLE_S] = 0.0
    return w


def _twin(
    run: Run,
    controllers: Sequence[str],
    model: Preset,
    est: Any,
    ref: np.ndarray,
    tau: float,
    gains: Any,
    out: dict,
    *,
    path: str | None,
) -> None:
    """Each controller's loop closed on the model plus the log's extra disturbance, into ``out``."""
    w = _injected_rate(run, model, est, tau, path)
    twin = dataclasses.replace(model, bench=None)  # the twin is the model of eq. (6), whatever made the log
    effort = f"rms_effort_{model.plant.command_key}"
    scen = Scenario(name="twin", fault=LeakageFault(ct0=0.0), duration_s=float(run.time[-1]))
    for name in controllers:
        b = simulate(
            twin,
            scen,
            seeds=[0],
            controller=make_controller(name, model.gains(gains)),
            estimator=est,
            reference=ref,
            pressure_rate=w[None, :],
        )
        u = b.signal("u")[0]
        x1 = b.signal("x1")[0]
        e_mm, u_v = tracking_indices(x1 - ref[:, 0], u)
        # a twin that leaves the cylinder's travel is no prediction of the bench: marked, never a result
        diverged = bool(not np.all(np.isfinite(x1)) or np.max(np.abs(x1)) > 2.0 * model.plant.stroke)
        out["controllers"][name] = {"rms_error_mm": e_mm, effort: u_v, "diverged": diverged}
        out["traces"][name] = {"y": b.signal("x1")[0], "u": u}


def replay(
    run: Run | LogChunks | str | Path,
    controllers: Sequence[str] = ("pid", "bctde", "ftc"),
    *,
    mode: str = "shadow",
    preset: str | Preset | None = None,
    gains: str | Path | None = None,
    read: ReadOptions | dict[str, Any] | None = None,
    window: tuple[float, float] | None = None,
) -> Replay:
    """Replay a log through alternative controllers (``shadow`` or ``twin``; ``fdtde replay``).

    A replay holds the log and every controller's traces whole: a log of more than
    :data:`MAX_SAMPLES` samples is refused (read no further than that), and ``window`` replays a
    part of it, read alone (:meth:`LogChunks.window`).

    Parameters
    ----------
    run : Run, LogChunks, str or Path
        The log.
    controllers : sequence of str
        Controller names.
    mode : {"shadow", "twin"}
        shadow: each controller's commands on the recorded measurements; twin: each
        controller's loop closed on the model plus the log's extra disturbance.
    preset : str or Preset, optional
        Model; default the log's own, else ``paper``.
    gains : path, optional
        Controller gains TOML.
    read : ReadOptions or dict, optional
        How a path is read (``map``, ``repair``, ``salvage``; :class:`~fdtde.io.source.ReadOptions`);
        through a map the log carries its model and ``preset`` is the one it is read with.
    window : (float, float), optional
        Replay the samples with ``t0 <= time <= t1`` [s of log time] only: the controllers start
        afresh at ``t0``, on the window's time from 0, and a simulated log's reference is
        differentiated from its logged ``y_d`` there (its exact form is for the log's own clock).

    Returns
    -------
    Replay

    Raises
    ------
    UsageError
        A log too long to replay whole without ``window``.
    """
    from fdtde.control import load_gains

    opts = ReadOptions.of(read, preset=preset)
    path = source_path(run)
    r = bounded_run(opts.chunks(run), window, path=path)
    explicit = preset if opts.map is None else None
    return replay_run(
        r, list(controllers), mode, preset=explicit, gains=load_gains(gains) if gains else None, path=path
    )
