"""One chunk of a sweep: simulate a few runs and return metrics, never time series.

A chunk is described by a JSON-able ``spec`` so that it can travel to another
process or a Dask worker and be persisted: its result depends on the spec alone
(each run's seed is derived from the run's identity, not from the worker), so a
sweep gives the same numbers whatever the number or kind of workers.
"""

from __future__ import annotations

import hashlib
import json
import traceback
from typing import Any

import numpy as np

from fdtde.calibration.thresholds import window_maxima
from fdtde.detect.base import REARM_S, events
from fdtde.detect.factory import make_detector
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.fault import LeakageFault
from fdtde.model.presets import preset_from_dict

from fdtde.sim.scenarios import Scenario
from fdtde.sim.simulate import simulate
from fdtde.sweeps import nuisance


def run_seed(base_seed: int, kind: str, controller: str, alpha: float, ct0: float, index: int) -> int:
    """Seed of one run from its identity (stable across processes and machines).

    Parameters
    ----------
    base_seed : int
        The sweep's seed.
    kind : str
        ``healthy-cal``, ``healthy-test`` or ``fault``.
    controller : str
        Controller name.
    alpha, ct0 : float
        The cell.
    index : int
        Run number in the cell.

    Returns
    -------
    int
    """
    key = json.dumps([int(base_seed), kind, controller, float(alpha), float(ct0), int(index)])
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little") & (2**63 - 1)


def spec_key(spec: dict[str, Any]) -> str:
    """Stable name of a chunk (its persisted result file)."""
    return hashlib.sha1(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:20]


def simulate_chunk(spec: dict[str, Any], *, threads: bool | None = False):
    """Simulate the runs of ``spec``.

    Parameters
    ----------
    spec : dict
        A chunk specification.
    threads : bool or None
        Spread runs over Numba threads (None: as :func:`fdtde.sim.simulate.simulate` decides).

    Returns
    -------
    tuple
        The batch and its residuals.
    """
    from fdtde.control import make_controller

    preset = preset_from_dict(spec["preset"], source="sweep spec")
    seeds = [
        run_seed(spec["base_seed"], spec["kind"], spec["controller"], spec["alpha"], spec["ct0"], i)
        for i in range(spec["first"], spec["first"] + spec["count"])
    ]
    fault = LeakageFault(onset_s=spec["onset"], alpha=spec["alpha"] if spec["alpha"] > 0 else 1.0, ct0=spec["ct0"])
    scen = Scenario(name=spec["kind"], fault=fault, duration_s=spec["duration"])
    kw: dict[str, Any] = {}
    if spec["nuisance"]:
        kw["plant_params"], kw["load_steps"] = nuisance.draw(seeds, preset.plant, spec["duration"])
        if not spec.get("mismatch", False):
            kw["model_params"] = kw["plant_params"]  # each unit's model identified
    est = ResidualEstimator.from_preset_table(preset.estimator)
    # a bench preset's slow conditions (oil temperature, sensor biases) get a day per run, from its identity
    days = [
        run_seed(spec["base_seed"], "day:" + spec["kind"], spec["controller"], spec["alpha"], spec["ct0"], i) % 100_000
        for i in range(spec["first"], spec["first"] + spec["count"])
    ]
    batch = simulate(
        preset,
        scen,
        seeds=seeds,
        controller=make_controller(spec["controller"], preset.gains(spec.get("gains"))),
        estimator=est,
        threads=threads,
        days=days,
        **kw,
    )
    return batch, batch.residuals(preset, est, kw.get("model_params"))


def _chunk(spec: dict[str, Any]) -> dict[str, Any]:
    _, residuals = simulate_chunk(spec)
    settle, window = spec["settle_s"], spec["window_s"]
    onset_s = spec["onset"] if spec["kind"] == "fault" else None
    out: dict[str, Any] = {"kind": spec["kind"], "runs": len(residuals), "detectors": {}}
    t = residuals[0].time
    tau = float(t[1] - t[0])
    for name, d in spec["detectors"].items():
        det = make_detector(name, d["params"])
        scores = [det.score(r) for r in residuals]  # one statistic per run, many thresholds
        if spec["kind"] == "healthy-cal":
            period = float(np.median(np.diff(t)))  # the runs share their times: their period found once
            maxima = [window_maxima(t, sc.statistic, window, settle, period=period) for sc in scores]
            out["detectors"][name] = {"maxima": np.concatenate(maxima).tolist()}
            continue
        res: dict[str, Any] = {"alarms": [], "delays": [], "before": []}
        live = [r.time >= float(settle) for r in residuals]
        for h in d["thresholds"]:
            # the alarm events of :func:`fdtde.detect.stream.evaluate` (``z > μ`` after settling, re-armed
            # after REARM_S), without a whole detection per run and threshold
            found = [
                events(r.time, (sc.statistic > float(h)) & ok, REARM_S) for r, sc, ok in zip(residuals, scores, live)
            ]
            if onset_s is None:
                res["alarms"].append([int(a.times.size) for a in found])
                res["delays"].append([])
                res["before"].append([])
            else:
                res["alarms"].append([])
                res["delays"].append([a.delay(onset_s) for a in found])
                res["before"].append([a.before(onset_s) for a in found])
        out["detectors"][name] = res
    healthy_s = (t[-1] - settle + tau) if onset_s is None else max(0.0, onset_s - settle)
    out["healthy_s_per_run"] = float(healthy_s)
    return out


def run_chunk(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one chunk; a failure is returned (with the chunk's parameters), never raised."""
    try:
        result = _chunk(spec)
        result["ok"] = True
        return result
    except Exception as exc:  # a crash in one chunk must not stop the sweep
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "where": {k: spec[k] for k in ("kind", "controller", "alpha", "ct0", "first", "count")},
            "traceback": traceback.format_exc(limit=5),
        }


def warm_up(spec: dict[str, Any] | None) -> None:
    """Load a worker's code and compiled loop before its first chunk: simulate ``spec`` (a short run), keep nothing.

    Parameters
    ----------
    spec : dict or None
        A chunk specification of a second or so (None: the imports only).
    """
    if spec is not None:
        simulate_chunk(spec)


def init_worker() -> None:
    """Process-pool initializer: one Numba thread per worker process."""
    import numba

    numba.set_num_threads(1)
