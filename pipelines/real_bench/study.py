"""The real pump-controlled rig as fdtde's reference: its runs, its identified model, faults added to recordings.

The runs (``../shared/data/real-eha/``, README there) are read through the shipped map
``datasets/maps/real-eha.toml``; their load level and stroke come from the file name
(``exp_data_<level>_<stroke>.csv``). What can be added to a recording exactly is a fault of a
sensor the controller does not read: the rig's loop reads the position and the motor speed only,
so a biased or drifting pressure sensor is the recorded samples plus ``b(t)``
(:func:`fdtde.model.sensor_faults.with_sensor_fault`). Everything else needs the identified model.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from fdtde.io.run import Run
from fdtde.model.params import Preset
from fdtde.model.sensor_faults import with_sensor_fault

#: the rig's chambers and the signals of their pressure sensors
CHAMBERS = {"A": "p1", "B": "p2"}

#: stroke of each stroke index of the rig's runs [m]
STROKES_M = {1: 0.0125, 2: 0.025, 3: 0.0375, 4: 0.05}
_NAME = re.compile(r"exp_data_(\d+)_(\d+)$")
#: the checkout this study belongs to (the data sit beside it, never inside)
REPOSITORY = Path(__file__).resolve().parents[2]


def data_folder() -> Path:
    """Where the real rig's runs belong: ``$FDTDE_REAL_EHA``, else ``../shared/data/real-eha`` beside the checkout.

    Returns
    -------
    Path
    """
    env = os.environ.get("FDTDE_REAL_EHA")
    if env:
        return Path(env)
    return REPOSITORY.parent / "shared" / "data" / "real-eha"


def missing_data_message(folder: Path | None = None) -> str:
    """The one line said when the rig's runs are absent."""
    folder = folder or data_folder()
    return (
        f"the real rig's runs are not at {folder} (they belong in ../shared/data/real-eha/ beside the "
        "checkout, or set FDTDE_REAL_EHA; they are never copied into the repository)"
    )


@dataclass
class RigRun:
    """One recorded run: its name, load level, stroke and signals."""

    name: str
    level: int
    stroke: int
    run: Run

    @property
    def stroke_m(self) -> float:
        """The run's stroke [m]."""
        return STROKES_M.get(self.stroke, float("nan"))


def rig_files(folder: Path | None = None) -> list[Path]:
    """The run files of every recorded day under ``folder`` (sorted)."""
    folder = folder or data_folder()
    return sorted(p for p in folder.glob("*/exp_data_*_*.csv") if _NAME.match(p.stem))


def load_rig(files: list[Path], preset: Preset | str, map_path: str | Path) -> list[RigRun]:
    """Read the rig's runs through the map.

    Parameters
    ----------
    files : list of Path
        Run files (``exp_data_<level>_<stroke>.csv``).
    preset : Preset or str
        The model they are read with (plausibility checks).
    map_path : path
        The signal map (``datasets/maps/real-eha.toml``).

    Returns
    -------
    list of RigRun
    """
    from fdtde.io.reader import open_log

    out = []
    for f in files:
        m = _NAME.match(Path(f).stem)
        if m is None:
            continue
        run = open_log(f, map=map_path, preset=preset).read()
        run.metadata["healthy"] = True
        out.append(RigRun(Path(f).stem, int(m.group(1)), int(m.group(2)), run))
    return out


def phase_times(run: Run) -> dict[str, float]:
    """Onsets in a hold and in a move of the rig's reference [s since the start].

    ``hold``: the middle of the first hold at the stroke; ``move``: when the first ramp is half-way.
    """
    t = run.time - run.time[0]
    yd = np.asarray(run["y_d"], float)
    top = float(np.max(yd))
    reach = int(np.argmax(yd >= top - 1e-9))
    leave = reach + int(np.argmax(yd[reach:] < top - 1e-9))
    half = int(np.argmax(yd >= 0.5 * top))
    return {"hold": float(0.5 * (t[reach] + t[leave])), "move": float(t[half])}


def rest_noise(runs: list[RigRun], rest_s: float = 3.0) -> dict[str, float]:
    """Per-chamber pressure noise at rest: std of the sample-to-sample difference / √2, median over runs.

    Parameters
    ----------
    runs : list of RigRun
        The runs.
    rest_s : float
        Their first seconds, at rest [s].

    Returns
    -------
    dict
        ``p1``, ``p2`` [Pa].
    """
    out = {}
    for key in ("p1", "p2"):
        vals = []
        for r in runs:
            t = r.run.time - r.run.time[0]
            p = np.asarray(r.run[key], float)[t < rest_s]
            vals.append(np.std(np.diff(p)) / math.sqrt(2.0))
        out[key] = float(np.median(vals))
    return out


def describe(runs: list[RigRun]) -> dict[str, Any]:
    """Counts of what the study rests on.

    Parameters
    ----------
    runs : list of RigRun
        The runs.

    Returns
    -------
    dict
        ``runs``, ``hours``, ``levels``, ``strokes``.
    """
    secs = sum(float(r.run.time[-1] - r.run.time[0]) for r in runs)
    return {
        "runs": len(runs),
        "hours": secs / 3600.0,
        "levels": sorted({r.level for r in runs}),
        "strokes": sorted({r.stroke for r in runs}),
    }


def folds(runs: list[RigRun], scheme: str) -> list[tuple[str, list[RigRun], list[RigRun]]]:
    """Leave-one-out folds: ``level`` (leave one load level out) or ``stroke`` (leave one stroke out).

    Parameters
    ----------
    runs : list of RigRun
        The runs.
    scheme : {"level", "stroke"}
        What a fold leaves out.

    Returns
    -------
    list of (label, calibration runs, held-out runs)
    """
    key = {"level": lambda r: r.level, "stroke": lambda r: r.stroke}[scheme]
    out = []
    for v in sorted({key(r) for r in runs}):
        out.append((f"{scheme} {v}", [r for r in runs if key(r) != v], [r for r in runs if key(r) == v]))
    return out


def false_alarm_study(runs: list[RigRun], preset: Preset, detectors: tuple[str, ...], scheme: str) -> list[dict]:
    """Alarms on healthy held-out runs, each detector calibrated without the held-out level (or stroke).

    Parameters
    ----------
    runs : list of RigRun
        Healthy runs.
    preset : Preset
        The model.
    detectors : tuple of str
        Detector names.
    scheme : {"level", "stroke"}
        The folds (:func:`folds`).

    Returns
    -------
    list of dict
        One row per detector × held-out run: ``alarms``, ``alarms_outside`` (raised outside the
        calibration's envelope), ``outside_fraction``, ``model_fit_r2``, ``mu``.
    """
    from fdtde.calibration.from_logs import calibrate

    # the study holds its own folds out: a calibration's inner check (one more calibration per log) is
    # not needed here, and made this study 16x slower
    rows = []
    for label, train, test in folds(runs, scheme):
        for det in detectors:
            cal = calibrate([r.run for r in train], detector=det, preset=preset, validate=False)
            for r in test:
                d = cal.evaluate(r.run, keep_series=False)
                n_out = int(d.alarm_outside_calibration.sum())
                rows.append(
                    {
                        "scheme": scheme,
                        "fold": label,
                        "detector": det,
                        "run": r.name,
                        "mu": cal.mu,
                        "alarms": d.alarms,
                        "alarms_outside": n_out,
                        "outside_fraction": d.outside_envelope_fraction,
                        "model_fit_r2": (d.model_fit or {}).get("r2"),
                    }
                )
    return rows


def bias_study(
    runs: list[RigRun],
    preset: Preset,
    *,
    detector: str,
    sizes_bar: tuple[float, ...],
    alphas: tuple[float | None, ...] = (8.0, 0.5),
    within_s: float = 2.0,
) -> list[dict]:
    """Pressure-sensor biases added to each recording, detected with a calibration that never saw its load level.

    Parameters
    ----------
    runs : list of RigRun
        Healthy runs.
    preset : Preset
        The model.
    detector : str
        The detector.
    sizes_bar : tuple of float
        Bias sizes [bar].
    alphas : tuple of float or None
        Evolution rates [1/s] (None: abrupt).
    within_s : float
        Detected means an alarm within this time of the onset [s].

    Returns
    -------
    list of dict
        One row per run × chamber × size × onset phase × α: ``detected`` (an alarm inside the
        envelope within ``within_s`` of the onset), ``delay_s``, ``false_before`` (alarms before
        the onset), ``diagnosis``, ``named`` and the size error of the ``pressure-sensor-bias``
        candidate when it is named.
    """
    from fdtde.calibration.from_logs import calibrate

    cals = {}
    for label, train, _ in folds(runs, "level"):
        cals[label] = calibrate([r.run for r in train], detector=detector, preset=preset, validate=False)
    rows = []
    for r in runs:
        cal = cals[f"level {r.level}"]
        ph = phase_times(r.run)
        for chamber in ("A", "B"):
            for size in sizes_bar:
                for phase, onset in ph.items():
                    for alpha in alphas:
                        f = with_sensor_fault(
                            r.run, CHAMBERS[chamber], "bias", onset_s=onset, size=size * 1e5, alpha=alpha
                        )
                        d = cal.evaluate(f, keep_series=False)
                        t0 = float(f.metadata["sensor_fault"]["onset_s"])
                        inside = d.alarm_events.times[~d.alarm_outside_calibration]
                        after = inside[inside >= t0]
                        delay = float(after[0] - t0) if after.size else None
                        diag = cal.diagnose(f, detection=d) if after.size else None
                        cand = diag.candidate("pressure-sensor-bias") if diag is not None else None
                        rows.append(
                            {
                                "run": r.name,
                                "level": r.level,
                                "stroke": r.stroke,
                                "chamber": chamber,
                                "size_bar": size,
                                "phase": phase,
                                "alpha": alpha,
                                "detected": delay is not None and delay <= within_s,
                                "delay_s": delay,
                                "false_before": int(np.count_nonzero(inside < t0)),
                                "diagnosis": diag.diagnosis if diag is not None else "healthy",
                                "named": bool(diag is not None and diag.diagnosis == "pressure-sensor-bias"),
                                "size_error": (
                                    abs(cand.size - size * 1e5) / (size * 1e5) if cand is not None else None
                                ),
                            }
                        )
    return rows


def residual_stats(runs: list[RigRun], preset: Preset) -> list[dict]:
    """Healthy ``δ̂`` per run, before and after the operating-point model (``threshold-normalized`` on all runs).

    Parameters
    ----------
    runs : list of RigRun
        Healthy runs.
    preset : Preset
        The model.

    Returns
    -------
    list of dict
        ``rms``, ``q999`` of ``|δ̂|`` [m/s³] and ``rms_z``, ``q999_z`` of the normalized statistic.
    """
    from fdtde.calibration.from_logs import calibrate
    from fdtde.estimation.residual import SETTLE_S, compute_residual

    cal = calibrate([r.run for r in runs], detector="threshold-normalized", preset=preset, validate=False)
    rows = []
    for r in runs:
        res = compute_residual(r.run, preset=preset, estimator=cal.estimator)
        keep = res.time - res.time[0] >= SETTLE_S
        d = np.abs(res.delta_hat[keep])
        det = cal.evaluate(r.run)
        z = np.abs(det.series.statistic[keep[: det.series.statistic.size]]) if det.series is not None else d * np.nan
        rows.append(
            {
                "run": r.name,
                "level": r.level,
                "stroke": r.stroke,
                "rms": float(np.sqrt(np.mean(d**2))),
                "q999": float(np.quantile(d, 0.999)),
                "rms_z": float(np.sqrt(np.mean(z**2))),
                "q999_z": float(np.quantile(z, 0.999)),
            }
        )
    return rows


def rig_model(preset: Preset, level_loads: dict[str, dict[str, float]], level: int) -> Preset:
    """The identified model with one load level's load (``F_ext``, ``load_k`` from ``[identification]``).

    Parameters
    ----------
    preset : Preset
        The identified preset (``real-eha``).
    level_loads : dict
        ``loads_per_level`` of its ``[identification]`` table.
    level : int
        The load level.

    Returns
    -------
    Preset
    """
    load = level_loads[str(level)]
    return replace(preset, plant=preset.plant.replace(F_ext=float(load["F_ext"]), load_k=float(load["load_k"])))


def run_load(r: RigRun, preset: Preset) -> dict[str, float]:
    """The load of one recorded run: ``F_ext`` and ``load_k`` [per unit mass] from its own force balance.

    ``P_L − b_A·ẏ − c_A·tanh(ẏ/v_c) = F/A + (k/A)·max(y − load_y, 0)`` by least squares on the run
    (smoothed over 0.2 s), with the identified friction ``b_A, c_A``: the weights the bench put on
    are an input of that run, not a parameter of the plant.

    Parameters
    ----------
    r : RigRun
        The run.
    preset : Preset
        The identified preset (its ``[identification] estimates``).

    Returns
    -------
    dict
        ``F_ext``, ``load_k`` (times ``g_a``: per unit mass, as ``[plant]`` holds them).
    """
    from fdtde._util.savgol import savgol_filter

    p = preset.plant
    est = (preset.identification or {}).get("estimates", {})
    tau = r.run.sample_period
    win = max(7, int(round(0.2 / tau)) | 1)
    pl = savgol_filter(np.asarray(p.load_pressure(r.run["p1"], r.run["p2"]), float), win, 2)
    v = savgol_filter(np.asarray(r.run["y"], float), win, 2, deriv=1, delta=tau)
    keep = slice(int(round(1.0 / tau)), -(win // 2) or None)
    rhs = pl - est.get("b_A", 0.0) * v - est.get("c_A", 0.0) * np.tanh(v / p.friction_v)
    X = np.column_stack([np.ones_like(v), np.maximum(np.asarray(r.run["y"], float) - p.load_y, 0.0)])[keep]
    b = np.linalg.lstsq(X, rhs[keep], rcond=None)[0]
    return {"F_ext": float(b[0] * p.g_a), "load_k": float(b[1] * p.g_a)}


def simulated_twin(
    r: RigRun, preset: Preset, folder: Path, *, seed: int, faults: list | None = None, load: str = "run"
) -> Run:
    """The identified model under the run's load, driven by the rig's controller through the run's reference.

    The rig's outer loop (``[controllers.pid]``: 160 rpm per mm, proportional) tracks the recorded
    reference; sensors as the preset states (0.025 mm quantum, the pressure noise measured at rest).

    Parameters
    ----------
    r : RigRun
        The recorded run whose reference and load level are used.
    preset : Preset
        The identified preset.
    folder : Path
        Where the reference CSV is written.
    seed : int
        Noise seed.
    faults : list of FaultSpec, optional
        Faults to inject (:mod:`fdtde.model.faults`).
    load : {"run", "level"}
        The run's own load (:func:`run_load`), or its load level's from the identification.

    Returns
    -------
    Run
    """
    import pandas as pd

    from fdtde.control import make_controller
    from fdtde.sim.scenarios import fault_scenario, make_scenario
    from fdtde.sim.simulate import ClosedLoop

    t = r.run.time - r.run.time[0]
    ref = folder / f"{r.name}-reference.csv"
    if not ref.is_file():
        pd.DataFrame({"t": t, "y_d": np.asarray(r.run["y_d"], float)}).to_csv(ref, index=False)
    if load == "run":
        model = replace(preset, plant=preset.plant.replace(**run_load(r, preset)))
    else:
        model = rig_model(preset, (preset.identification or {}).get("loads_per_level", {}), r.level)
    profile, duration = f"csv:{ref}", float(t[-1])
    if faults:
        scen = fault_scenario(list(faults), duration_s=duration, profile=profile)
    else:
        scen = make_scenario("healthy", duration_s=duration, profile=profile)
    ctrl = make_controller("pid", model.gains(), f"preset {model.name}")
    return ClosedLoop(model, scen, seeds=[seed], controller=ctrl, days=[0]).advance().run(0)


def sim_to_real(runs: list[RigRun], preset: Preset, folder: Path) -> list[dict]:
    """Healthy ``δ̂`` of the real runs against the identified model's twin of each, per load × stroke.

    Parameters
    ----------
    runs : list of RigRun
        Healthy recorded runs.
    preset : Preset
        The identified preset.
    folder : Path
        Scratch folder for the reference CSVs.

    Returns
    -------
    list of dict
        Per run: RMS and 99.9 % quantile of ``|δ̂|`` real and simulated, their ratio, and the
        tracking error RMS of both [mm].
    """
    from fdtde.estimation.residual import SETTLE_S, compute_residual

    rows = []
    for i, r in enumerate(runs):
        sim = simulated_twin(r, preset, folder, seed=i)
        out: dict[str, Any] = {"run": r.name, "level": r.level, "stroke": r.stroke}
        for name, run in (("real", r.run), ("sim", sim)):
            res = compute_residual(run, preset=preset)
            keep = res.time - res.time[0] >= SETTLE_S
            d = np.abs(res.delta_hat[keep])
            e = np.asarray(run["y_d"], float) - np.asarray(run["y"], float)
            out[f"rms_{name}"] = float(np.sqrt(np.mean(d**2)))
            out[f"q999_{name}"] = float(np.quantile(d, 0.999))
            out[f"tracking_mm_{name}"] = float(np.sqrt(np.mean(e**2)) * 1e3)
        out["rms_ratio"] = out["rms_sim"] / out["rms_real"]
        rows.append(out)
    return rows


def simulated_leak_study(
    runs: list[RigRun],
    preset: Preset,
    folder: Path,
    *,
    detector: str,
    share_of_flow: float = 0.05,
    alphas: tuple[float, ...] = (8.0, 0.5),
    within_s: float = 2.0,
) -> dict[str, Any]:
    """A cross-port leak on the identified model of the rig, LABELLED SIMULATION: detected within ``within_s``?

    The leak's ``C_t0`` makes ``C_t0·√P_L`` equal ``share_of_flow`` of the pump's flow at full
    speed (``k_t·u_max``) at the highest load pressure the real runs hold (the 99th percentile of
    their ``P_L``). Calibration: the detector on the healthy twins of every run (seed 1000 + i);
    faulty twins: each run's reference and load level, onset in its first hold and on its first ramp.

    Parameters
    ----------
    runs : list of RigRun
        The recorded runs (their references and load levels).
    preset : Preset
        The identified preset.
    folder : Path
        Scratch folder.
    detector : str
        The detector.
    share_of_flow : float
        The leak's size as a share of the pump's flow at full speed.
    alphas : tuple of float
        Evolution rates [1/s].
    within_s : float
        Detected means an alarm within this time of the onset [s].

    Returns
    -------
    dict
        ``ct0``, ``p_l``, ``rows`` and the summary ``detected``/``cases``/``median_delay_s``, and
        the calibration's false alarms on healthy twins of other seeds.
    """
    from fdtde.calibration.from_logs import calibrate
    from fdtde.model.faults import FaultSpec

    p_l = float(
        np.quantile(np.concatenate([np.abs(preset.plant.load_pressure(r.run["p1"], r.run["p2"])) for r in runs]), 0.99)
    )
    flow = preset.plant.k_t * preset.plant.u_max
    ct0 = share_of_flow * flow / math.sqrt(p_l)
    healthy = [simulated_twin(r, preset, folder, seed=1000 + i) for i, r in enumerate(runs)]
    cal = calibrate(healthy, detector=detector, preset=preset, validate=False)
    fa = [
        cal.evaluate(simulated_twin(r, preset, folder, seed=2000 + i), keep_series=False).alarms
        for i, r in enumerate(runs)
    ]
    rows: list[dict[str, Any]] = []
    for i, r in enumerate(runs):
        for phase, onset in phase_times(r.run).items():
            for alpha in alphas:
                f = FaultSpec("internal-leakage", size=ct0, alpha=alpha, onset_s=onset)
                sim = simulated_twin(r, preset, folder, seed=3000 + i, faults=[f])
                d = cal.evaluate(sim, keep_series=False)
                inside = d.alarm_events.times[~d.alarm_outside_calibration]
                after = inside[inside >= onset]
                delay = float(after[0] - onset) if after.size else None
                rows.append(
                    {
                        "run": r.name,
                        "phase": phase,
                        "alpha": alpha,
                        "detected": delay is not None and delay <= within_s,
                        "delay_s": delay,
                        "false_before": int(np.count_nonzero(inside < onset)),
                    }
                )
    delays = [x["delay_s"] for x in rows if x["detected"]]
    return {
        "simulation": True,
        "detector": detector,
        "ct0": ct0,
        "p_l": p_l,
        "leak_l_per_min": ct0 * math.sqrt(p_l) * 6e4,
        "pump_flow_l_per_min": flow * 6e4,
        "healthy_false_alarms": int(sum(fa)),
        "healthy_runs": len(fa),
        "cases": len(rows),
        "detected": int(sum(x["detected"] for x in rows)),
        "median_delay_s": float(np.median(delays)) if delays else None,
        "rows": rows,
    }


def controller_study(
    runs: list[RigRun], preset: Preset, controllers: tuple[str, ...] = ("pid", "bctde", "ftc")
) -> list[dict]:
    """``replay --mode twin`` of every run: how each controller would have driven the rig (the preset's gains).

    ``pid`` with the preset's ``[controllers.pid]`` is the rig's own proportional loop: its twin
    against the log validates the twin. The others use the gains the preset states (the paper's
    where it states none).

    Parameters
    ----------
    runs : list of RigRun
        Recorded runs.
    preset : Preset
        The identified preset.
    controllers : tuple of str
        Controllers to replay.

    Returns
    -------
    list of dict
        Per run and controller: ``rms_error_mm``, ``rms_effort`` [rpm], ``saturated`` (share of
        samples at the speed limit), ``diverged``; and the log's own ``logged_rms_error_mm``.
    """
    from fdtde.replays import replay_run

    rows = []
    u_max = preset.plant.u_max
    for r in runs:
        out = replay_run(r.run, list(controllers), "twin", preset=preset)
        for name, c in out.controllers.items():
            u = np.asarray(out.traces[name]["u"], float)
            rows.append(
                {
                    "run": r.name,
                    "controller": name,
                    "rms_error_mm": c["rms_error_mm"],
                    "rms_effort": c[out.effort_key],
                    "saturated": float(np.mean(np.abs(u) >= 0.999 * u_max)),
                    "diverged": c["diverged"],
                    "logged_rms_error_mm": out.logged["rms_error_mm"],
                }
            )
    return rows


def free_run_errors(runs: list[RigRun], preset: Preset, segment_s: float = 2.0) -> list[dict]:
    """Open-loop prediction of the identified model against each run, from the logged state every ``segment_s``.

    Each segment starts from the logged ``y``, a smoothed ``ẏ`` and ``P_L`` and is driven by the logged
    command alone (the model at the run's load level, no feedback): the RMS error of ``y`` and ``P_L``
    over the segment, relative to their RMS variation in it, median over the run's segments.

    Parameters
    ----------
    runs : list of RigRun
        Recorded runs.
    preset : Preset
        The identified preset (``[identification] loads_per_level``).
    segment_s : float
        Segment length [s].

    Returns
    -------
    list of dict
        Per run: ``segments``, ``y_relative``, ``p_l_relative``, ``y_rms_mm``.
    """
    from fdtde._util.savgol import savgol_filter
    from fdtde.identification.identify import segment_errors

    loads = (preset.identification or {}).get("loads_per_level", {})
    rows = []
    for r in runs:
        plant = rig_model(preset, loads, r.level).plant
        tau = r.run.sample_period
        n = int(round(segment_s / tau))
        y = np.asarray(r.run["y"], float)
        pl = np.asarray(plant.load_pressure(r.run["p1"], r.run["p2"]), float)
        v = savgol_filter(y, max(7, int(round(0.05 / tau)) | 1), 2, deriv=1, delta=tau)
        start = int(round(1.0 / tau))
        S = (y.size - start) // n
        cut = slice(start, start + S * n)
        Y, P, V = (a[cut].reshape(S, n) for a in (y, pl, v))
        U = np.asarray(r.run["u"], float)[cut].reshape(S, n)
        ey, ep, vy, vp = segment_errors(Y, V[:, 0], P, U, plant, tau)
        moving = vy > 1e-3  # segments that move at least 1 mm (at rest the relative figure means nothing)
        rows.append(
            {
                "run": r.name,
                "segments": int(moving.sum()),
                "y_relative": float(np.median(ey[moving] / vy[moving])) if moving.any() else None,
                "p_l_relative": float(np.median(ep[moving] / np.maximum(vp[moving], 1e3))) if moving.any() else None,
                "y_rms_mm": float(np.median(ey[moving]) * 1e3) if moving.any() else None,
            }
        )
    return rows
