"""The real rig's signal checks, measured for reports/real-bench (section 9): a study, not library code.

* **Coverage on real recordings.** fdtde's signal checks (fdtde.sensors) fitted on the day's runs
  leaving one group out (one run; one load level), judged on the group left out as recorded (false
  findings) and with pressure-sensor faults added exactly (the rig's loop does not read the
  pressures): dead, stuck, +1/+2/+5/+20 bar biases (1 − e^(−8 t)), three onsets per run.
* **Hold leak on the twins (simulation).** The identified model under each run's load, driven by
  the rig's loop: the hold check fitted on 20 healthy twins, false findings on 20 other healthy
  twins, and a cross-port leak of 5, 20 and 100 % of the pump's full flow (at the runs' highest load
  pressure) with its onset in the first hold or on the first ramp, α = 8 and 0.5.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from fdtde.estimation.residual import SETTLE_S

LEAK_SHARES = (0.05, 0.2, 1.0)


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
    return out


def twin_leak_study(runs, preset, folder: Path) -> dict[str, Any]:
    """The hold check on the identified twins, LABELLED SIMULATION (module docstring)."""
    from fdtde.analysis import real_bench as rb
    from fdtde.model.faults import FaultSpec
    from fdtde.sensors import check_windows, fit_sensor_model, log_windows

    fit = _fit_kwargs(preset) | {"controller_reads": ("y",)}
    healthy = [rb.simulated_twin(r, preset, folder, seed=1000 + i) for i, r in enumerate(runs)]
    model = fit_sensor_model([log_windows([h]) for h in healthy], **fit)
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
                            "run": r.name,
                            "phase": phase,
                            "alpha": alpha,
                            "detected": first is not None,
                            "named": leak,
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


def _pct(x) -> str:
    return "–" if x is None else f"{x:.0%}"


def readme_section(doc: dict[str, Any]) -> list[str]:
    """Section 9 of reports/real-bench/README.md."""
    cov = doc["signal_checks"]
    L = [
        "",
        "## 9. Signal checks before any model (`fdtde.sensors`; docs/detection.md, Signal checks)",
        "",
        "Measured on **real recordings** with pressure-sensor faults added exactly (the rig's loop reads the "
        "position and the motor speed, not the pressures): the checks fitted on the day's runs leaving one group "
        "out, judged on that group as recorded and with each fault added at 3 onsets per run (30 %, 55 %, 80 % of "
        "the run after settling). *Low-side rest*: a rest after the onset where that chamber sits at the charge "
        "level (a narrow band), where a small bias shows; *within 1 s*: named within 1 s of that rest's start.",
        "",
    ]
    L += [
        "**What limits the small biases (measured)**: the checks fitted on all 20 runs, as `fdtde calibrate` of "
        "the day stores them, hold each chamber's level at rest and in motion in a band (its threshold: the "
        "largest persistent deviation the healthy runs, left out one at a time, show, with a 1.4x margin). A "
        "bias is named once it leaves its band; the narrowest band at rest is "
        + ", ".join(f"{k} +{v:.2f} bar" for k, v in cov["narrowest_rest_band_bar"].items() if v is not None)
        + ". Chamber B is the low side at rest only after an extension (the cases with a low-side rest below).",
        "",
        *[f"* {b}" for b in cov["bands"]],
        "",
    ]
    for scheme, what in (("run", "one run left out (20 groups)"), ("level", "one load level left out (5 groups)")):
        c = cov[scheme]
        L += [
            f"**{what}**: {c['false_findings']} false finding(s) on the held-out healthy runs "
            f"({c['held_out_hours'] * 60:.1f} min), {c['cases']} cases with faults added.",
            "",
            "| fault | signal | size [bar] | cases | detected | named | median delay [s] | p90 delay [s] "
            "| size within 25 % | cases with a low-side rest | named within 1 s of it |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in c["table"]:
            L.append(
                f"| {r['fault']} | {r['signal']} | {r['size'] / 1e5:g} | {r['cases']} | {_pct(r['detected'])} | "
                f"{_pct(r['named'])} | {_f(r['median_delay_s'])} | {_f(r['p90_delay_s'])} | "
                f"{_pct(r['size_within_25pct'])} | {r['cases_with_low_side_rest']} | "
                f"{_pct(r['named_within_1s_of_low_side_rest'])} |"
            )
        L.append("")
    tw = doc["twin_hold_leak"]
    L += [
        "**Hold leak on the identified twins (SIMULATION)**: the hold check (the speed the loop needs at a hold "
        f"against ΔP) fitted on 20 healthy twins; {tw['healthy_false_findings']} false finding(s) on "
        f"{tw['healthy_runs']} other healthy twins. A leak's size is its flow at the runs' highest load pressure "
        f"({tw['p_l'] / 1e5:.0f} bar), as a share of the pump's full flow.",
        "",
        f"The hold check's healthy line leaves {tw['threshold_pct']:.1f} % of full speed of margin at a hold "
        "(the healthy twins' spread of the speed a hold needs, leave-one-twin-out, with its margin): a leak "
        "smaller than that is not named.",
        "",
        "| leak [% of full flow] | cases | named cross-port-leak | onset in the first hold / on the first ramp "
        "| median delay [s] | median size [%] | size within 30 % |",
        "|---|---|---|---|---|---|---|",
    ]
    for share, v in tw["by_share"].items():
        ph = v["by_phase"]
        L.append(
            f"| {float(share) * 100:g} | {v['cases']} | {v['named']} | {ph.get('hold', 0)} / {ph.get('move', 0)} | "
            f"{_f(v['median_delay_s'])} | {_f(v['median_size_pct'])} | {_pct(v['size_within_30pct'])} |"
        )
    L.append("")
    return L


def _f(x, spec: str = ".2f") -> str:
    return "–" if x is None else format(x, spec)
