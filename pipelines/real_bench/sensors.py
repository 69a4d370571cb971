"""The real rig's signal checks, measured for reports/real-bench (section 9): a study, not library code.

* **Coverage on real recordings.** fdtde's signal checks (fdtde.sensors) fitted on the day's runs
  leaving one group out (one run; one load level), judged on the group left out as recorded (false
  findings) and with pressure-sensor faults added exactly (the rig's loop does not read the
  pressures): dead, stuck, +1/+2/+5/+20 bar biases (1 − e^(−8 t)), three onsets per run.
* **Hold leak on the twins (simulation).** The identified model under each run's load, driven by
  the rig's loop: the hold check fitted on 20 healthy twins, false findings on 20 other healthy
  twins, and a cross-port leak of 5, 20 and 100 % of the pump's full flow (at the runs' highest load
  pressure) with its onset in the first hold or on the first ramp, α = 8 and 0.5.
* **Volumetric loss on the twins (simulation).** The same healthy twins fit the flow balance in
  motion; a pump that delivers 3, 5, 10 or 20 % less flow per revolution over the whole run (a
  worn pump: the fault present from the start) on each of the 20 runs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from fdtde.estimation.residual import SETTLE_S

LEAK_SHARES = (0.05, 0.2, 1.0)
VOLUMETRIC_LOSSES = (0.03, 0.05, 0.1, 0.2)


def _fit_kwargs(preset) -> dict[str, Any]:
    return {
        "window_samples": 100,
        "settle_s": SETTLE_S,
        "kind": preset.plant.kind,
        "full_speed": float(preset.plant.u_max),
        "controller_reads": tuple(preset.sensors.controller_reads),
        "supply_pa": float(preset.plant.P_s),
    }


def coverage_study(runs, preset) -> dict[str, Any]:
    """The coverage table leaving one run out and leaving one load level out (real recordings)."""
    from fdtde.sensors import log_windows, measure_coverage

    from fdtde.sensors import fit_sensor_model

    windows = [log_windows([r.run]) for r in runs]
    whole = fit_sensor_model(windows, **_fit_kwargs(preset))  # what `fdtde calibrate` of all the runs stores
    out: dict[str, Any] = {
        "bands": whole.describe_bands(),
        "narrowest_rest_band_bar": {
            name: min((b.threshold_high / 1e5 for b in whole.bands if b.signal == sig and b.state <= 3), default=None)
            for sig, name in (("p1", "P1"), ("p2", "P2"))
        },
    }
    for scheme, labels in (("run", [r.name for r in runs]), ("level", [str(r.level) for r in runs])):
        cov = measure_coverage(windows, [r.run for r in runs], labels, fit=_fit_kwargs(preset))
        out[scheme] = cov
    out["flow_real"] = flow_balance_real(windows, runs, whole)
    return out


def flow_balance_real(windows, runs, whole) -> dict[str, Any]:
    """The flow balance on the real runs: its held-out spread and false findings leaving a run or a level out."""
    from fdtde.estimation.residual import SETTLE_S
    from fdtde.sensors.flow import FlowBalance, fit_flow

    settled = [w.select(w.t_end >= SETTLE_S) for w in windows]
    out: dict[str, Any] = {"runs": len(runs), "spread_pct": None, "threshold_pct": None}
    if whole.flow is not None:
        out["spread_pct"], out["threshold_pct"] = 100 * whole.flow.spread, 100 * whole.flow.threshold
    for key, labels in (("false_findings", [r.name for r in runs]), ("false_findings_level", [r.level for r in runs])):
        false, ks = 0, []
        for g in sorted(set(labels)):
            model = fit_flow([w for w, lab in zip(settled, labels) if lab != g])
            if model is None:
                continue
            for w, lab in zip(settled, labels):
                if lab == g:
                    fb = FlowBalance(model)
                    fb.push(w, np.ones(len(w), bool))
                    false += fb.deficit() is not None
                    ks.append(fb.k)
        out[key] = false
        out[key.replace("false_findings", "k_range")] = [float(np.nanmin(ks)), float(np.nanmax(ks))] if ks else None
    return out


def twin_model(runs, preset, folder: Path):
    """The signal checks fitted on 20 healthy twins (simulation; the twins' loop reads y only)."""
    from pipelines.real_bench import study as rb
    from fdtde.sensors import fit_sensor_model, log_windows

    fit = _fit_kwargs(preset) | {"controller_reads": ("y",)}
    healthy = [rb.simulated_twin(r, preset, folder, seed=1000 + i) for i, r in enumerate(runs)]
    return fit_sensor_model([log_windows([h]) for h in healthy], **fit)


def twin_volumetric_study(runs, preset, folder: Path, model) -> dict[str, Any]:
    """The flow balance on the identified twins with a worn pump, LABELLED SIMULATION (module docstring)."""
    from pipelines.real_bench import study as rb
    from fdtde.model.faults import FaultSpec
    from fdtde.sensors import check_windows, log_windows

    out: dict[str, Any] = {
        "simulation": True,
        "flow": model.flow.to_dict() if model.flow is not None else None,
        "by_loss": {},
    }
    for loss in VOLUMETRIC_LOSSES:
        rows = []
        for i, r in enumerate(runs):
            f = FaultSpec("valve-gain-loss", size=loss, alpha=50.0, onset_s=0.0)
            found = check_windows(model, log_windows([rb.simulated_twin(r, preset, folder, seed=4000 + i, faults=[f])]))
            named = [x for x in found if x.fault == "pump-volumetric-loss"]
            rows.append(
                {
                    "run": r.name,
                    "detected": bool(found),
                    "named": bool(named),
                    "other": [x.fault for x in found if x.fault != "pump-volumetric-loss"],
                    "size_pct": named[0].size if named else None,
                }
            )
        sizes = [x["size_pct"] for x in rows if x["size_pct"] is not None]
        out["by_loss"][str(loss)] = {
            "cases": len(rows),
            "named": sum(x["named"] for x in rows),
            "other_findings": sum(len(x["other"]) for x in rows),
            "median_size_pct": float(np.median(sizes)) if sizes else None,
            "size_within_30pct": (
                sum(abs(s / (100 * loss) - 1.0) <= 0.3 for s in sizes) / len(sizes) if sizes else None
            ),
        }
    return out


def twin_leak_study(runs, preset, folder: Path, model=None) -> dict[str, Any]:
    """The hold check on the identified twins, LABELLED SIMULATION (module docstring)."""
    from pipelines.real_bench import study as rb
    from fdtde.model.faults import FaultSpec
    from fdtde.sensors import check_windows, log_windows

    model = model if model is not None else twin_model(runs, preset, folder)
    false = [
        check_windows(model, log_windows([rb.simulated_twin(r, preset, folder, seed=2000 + i)]))
        for i, r in enumerate(runs)
    ]
    p_l = float(
        np.quantile(np.concatenate([np.abs(preset.plant.load_pressure(r.run["p1"], r.run["p2"])) for r in runs]), 0.99)
    )
    out: dict[str, Any] = {
        "simulation": True,
        "hold": model.hold.to_dict() if model.hold is not None else None,
        "threshold_pct": 100.0 * model.hold.threshold / model.hold.full_speed if model.hold is not None else None,
        "healthy_false_findings": sum(len(f) for f in false),
        "healthy_runs": len(false),
        "false_examples": [x.line() for f in false for x in f][:3],
        "p_l": p_l,
        "by_share": {},
    }
    for share in LEAK_SHARES:
        ct0 = share * preset.plant.k_t * preset.plant.u_max / math.sqrt(p_l)
        rows = []
        for i, r in enumerate(runs):
            for phase, onset in rb.phase_times(r.run).items():
                for alpha in (8.0, 0.5):
                    f = FaultSpec("internal-leakage", size=ct0, alpha=alpha, onset_s=onset)
                    sim = rb.simulated_twin(r, preset, folder, seed=3000 + i, faults=[f])
                    found = [x for x in check_windows(model, log_windows([sim])) if x.time_s >= onset]
                    first = found[0] if found else None
                    leak = first is not None and first.fault == "cross-port-leak"
                    rows.append(
                        {
                            "volumetric": any(x.fault == "pump-volumetric-loss" for x in found),
                            "run": r.name,
                            "phase": phase,
                            "alpha": alpha,
                            "detected": first is not None,
                            "named": leak,
                            # named at a hold (the per-window check), not by the mean over the log's holds
                            "at_hold": leak and first.evidence.startswith("at a hold"),
                            "delay_s": None if first is None else first.time_s - onset,
                            "size_pct": first.size if leak else None,
                        }
                    )
        sizes = [x["size_pct"] for x in rows if x["size_pct"] is not None]
        delays = [x["delay_s"] for x in rows if x["named"]]
        out["by_share"][str(share)] = {
            "ct0": ct0,
            "cases": len(rows),
            "named": sum(x["named"] for x in rows),
            "detected": sum(x["detected"] for x in rows),
            "named_volumetric_loss": sum(x["volumetric"] for x in rows),
            "named_at_hold": sum(x["at_hold"] for x in rows),
            "median_delay_s": float(np.median(delays)) if delays else None,
            "median_size_pct": float(np.median(sizes)) if sizes else None,
            "size_within_30pct": (
                sum(abs(s / (100 * share) - 1.0) <= 0.3 for s in sizes) / len(sizes) if sizes else None
            ),
            "by_phase": {
                ph: sum(x["named"] for x in rows if x["phase"] == ph) for ph in sorted({x["phase"] for x in rows})
            },
        }
    return out
