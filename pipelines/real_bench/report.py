"""The report of the real-rig study: reports/real-bench/README.md from its results."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _pct(x) -> str:
    return "–" if x is None else f"{x:.0%}"


def _fmt(v, spec=".3g"):
    return "–" if v is None else format(v, spec)


def write_readme(out: Path, doc: dict) -> None:
    d = doc["data"]
    ident = doc["identification"]
    est, ci = ident["estimates"], ident["ci95"]
    L = [
        "# The real rig: fdtde on recorded runs of a pump-controlled EHA",
        "",
        f"Measured on **real recordings**: {d['runs']} runs of one day ({d['hours'] * 60:.1f} min of healthy data, "
        f"load levels {d['levels']}, strokes {d['strokes']}), read from `../shared/data/real-eha/` (never "
        "copied here). Regenerate: `python -m pipelines.real_bench` "
        f"({doc['seconds']:.0f} s on this 2-core machine). Every run is healthy as far as anyone knows.",
        "",
        "## 1. Identification (`datasets/presets/real-eha.toml`)",
        "",
        f"Input chosen on held-out runs: `{ident['input']}` (motor-speed command; the measured, rig-filtered speed "
        f"predicts worse), delay {est['delay_s'] * 1e3:.0f} ms, area ratio {est['area_ratio']:.2f}, load engaging "
        f"from {est['load_y'] * 1e3:.0f} mm. Median leave-one-run-out R²: hydraulics "
        f"{ident['held_out_r2']['hydraulics']:.3f}, mechanics {ident['held_out_r2']['mechanics']:.3f} "
        "(plain equation error of the integral-form / force-balance regressions).",
        "",
        "| term | estimate | 95 % interval (jackknife over runs) |",
        "|---|---|---|",
    ]
    for k in ("h_a", "h_c", "h_b", "q", "b_A", "c_A", "m_A"):
        if k in est:
            L.append(f"| {k} | {est[k]:.4g} | [{ci[k][0]:.4g}, {ci[k][1]:.4g}] |")
    L += ["", "Not identified (said, not guessed): " + "; ".join(ident["not_identified"]) + ".", ""]
    L += [
        "Load per level (force per cap-side area: constant + slope beyond the engagement travel):",
        "",
        "| level | F/A [bar] | k/A [bar/mm] | runs |",
        "|---|---|---|---|",
    ]
    for lvl, v in ident["loads"].items():
        L.append(f"| {lvl} | {v['F_A'] / 1e5:.2f} | {v['k_A'] / 1e8:.3f} | {v['runs']} |")
    L += [
        "",
        "Free run of the identified model (its load level's load) from the logged state every 2 s, driven by "
        "the logged command alone, no feedback; median over a run's moving segments of the RMS error relative to "
        "the segment's own variation:",
        "",
        "| run | segments | y error / variation | y error [mm] | P_L error / variation |",
        "|---|---|---|---|---|",
    ]
    for r in doc["free_run"]:
        L.append(
            f"| {r['run']} | {r['segments']} | {_fmt(r['y_relative'], '.0%')} | {_fmt(r['y_rms_mm'], '.2f')} | "
            f"{_fmt(r['p_l_relative'], '.0%')} |"
        )
    L += [
        "",
        "## 2. Model-fit figure of `fdtde calibrate`, per run",
        "",
        "R² of the pressure equation in flow form (`fdtde.estimation.modelfit`; floor 0.5). `held-out`: the "
        "identified model fitted on the other 19 runs; `paper`: the paper's valve preset.",
        "",
        "| run | held-out | paper | identification hydraulics / mechanics (held-out) |",
        "|---|---|---|---|",
    ]
    for r in doc["model_fit"]:
        L.append(
            f"| {r['run']} | {r['held_out']:.3f} | {r['paper']:.3g} | "
            f"{r['identification_hydraulics_r2']:.2f} / {r['identification_mechanics_r2']:.2f} |"
        )
    L += [
        "",
        "## 3. Healthy residual per load x stroke",
        "",
        "`|δ̂|` [m/s³] of the identified model, and the operating-point-normalized statistic (`threshold-normalized` "
        "calibrated on all 20 runs), RMS and 99.9 % quantile; one run per cell.",
        "",
        "| run | level | stroke | RMS δ̂ | q99.9 δ̂ | RMS z | q99.9 z |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in doc["residual_stats"]:
        L.append(
            f"| {r['run']} | {r['level']} | {r['stroke']} | {r['rms']:.3g} | {r['q999']:.3g} | "
            f"{r['rms_z']:.3g} | {r['q999_z']:.3g} |"
        )
    L += [
        "",
        "## 4. False alarms on held-out healthy runs",
        "",
        "Each detector calibrated without the held-out load level (5 folds) or stroke (4 folds), then run on it. "
        "Alarms raised outside the calibration's envelope are counted apart.",
        "",
        "| detector | leave-one-level-out: alarms (outside envelope) | leave-one-stroke-out |",
        "|---|---|---|",
    ]
    for det, v in doc["false_alarms_summary"].items():
        L.append(
            f"| {det} | {v['level']['inside']} ({v['level']['outside']}) in {v['level']['runs']} runs | "
            f"{v['stroke']['inside']} ({v['stroke']['outside']}) in {v['stroke']['runs']} runs |"
        )
    b = doc["bias_summary"]
    L += [
        "",
        f"## 5. Pressure-sensor bias added to the recordings (detector `{doc['bias_detector']}`)",
        "",
        "Exact faults: the rig's loop reads position and motor speed only, so a biased pressure sensor is the "
        "recorded samples plus b(t) = b·(1 − e^(−α(t − t0))), α = 8 and 0.5 /s, chamber A and B, onset in the "
        "middle of the first hold or half-way up the first ramp; calibration without the run's load level. "
        f"Detected = an alarm inside the envelope within 2 s of the onset. {b['cases']} cases.",
        "",
        "| size [bar] | detected within 2 s | median delay [s] | named pressure-sensor-bias | size within 25 % |",
        "|---|---|---|---|---|",
    ]
    for s, v in b["by_size"].items():
        L.append(
            f"| {s} | {v['detected']}/{v['n']} | {_fmt(v['median_delay_s'])} | {v['named']}/{v['n']} | "
            f"{v['size_ok']}/{v['n']} |"
        )
    L += [
        "",
        "## 6. Sim-to-real gap: the identified model's twin of each run",
        "",
        "Each run's twin: the identified model under the run's own load (a constant and a slope in position, "
        "fitted on the run's force balance with the identified friction: the weights are an input of the run), "
        "the rig's proportional loop (160 rpm/mm), "
        "the run's recorded reference, 0.025 mm quantization and the pressure noise measured at rest "
        f"({doc['rest_noise_pa']['p1'] / 1e5:.2f} bar chamber A, {doc['rest_noise_pa']['p2'] / 1e5:.2f} bar B; the "
        "preset holds their RMS). Healthy |δ̂| of twin and run:",
        "",
        "| run | RMS δ̂ real | RMS δ̂ twin | ratio | q99.9 real | q99.9 twin | tracking RMS real / twin [mm] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in doc["sim_to_real"]:
        L.append(
            f"| {r['run']} | {r['rms_real']:.3g} | {r['rms_sim']:.3g} | {r['rms_ratio']:.2f} | "
            f"{r['q999_real']:.3g} | {r['q999_sim']:.3g} | {r['tracking_mm_real']:.2f} / {r['tracking_mm_sim']:.2f} |"
        )
    lk = doc["simulated_leak"]
    any_ = next(iter(lk.values()))
    L += [
        "",
        "## 7. SIMULATION: a cross-port leak on the identified model",
        "",
        f"C_t0 = {any_['ct0']:.3g} m³/(s·Pa½): {any_['leak_l_per_min']:.3g} L/min at P_L = {any_['p_l'] / 1e5:.0f} bar "
        f"(the 99th percentile of the runs' load pressure), 5 % of the pump's {any_['pump_flow_l_per_min']:.3g} L/min "
        "at full speed (an assumed 1e-8 m³/s per rpm). Twins of all 20 runs, onset in the first hold and on the "
        "first ramp, α = 8 and 0.5 /s; each detector calibrated on healthy twins (other seeds).",
        "",
        "| detector | healthy twins: false alarms | caught within 2 s | median delay [s] |",
        "|---|---|---|---|",
    ]
    for d, v in lk.items():
        L.append(
            f"| {d} | {v['healthy_false_alarms']} in {v['healthy_runs']} | {v['detected']}/{v['cases']} | "
            f"{_fmt(v['median_delay_s'])} |"
        )
    L += [
        "",
        f"Larger leaks, `{doc['bias_detector']}` (share of the pump's flow at full speed):",
        "",
        "| share | L/min | caught within 2 s | median delay [s] | healthy false alarms |",
        "|---|---|---|---|---|",
    ]
    for s, v in doc["simulated_leak_sizes"].items():
        L.append(
            f"| {float(s):.0%} | {v['leak_l_per_min']:.3g} | {v['detected']}/{v['cases']} | "
            f"{_fmt(v['median_delay_s'])} | {v['healthy_false_alarms']} in {v['healthy_runs']} |"
        )
    L += [
        "",
        "## 8. How other controllers would have driven the rig (`fdtde replay --mode twin`)",
        "",
        "The twin: the identified model, the log's reconstructed load injected (docs/controllers.md, Replay), "
        "the run's reference. `pid` is the rig's own loop (160 rpm/mm): its twin against the log checks the "
        "twin; `bctde` and `ftc` run with the paper's gains (not tuned for this rig). Medians over the 20 runs:",
        "",
        "| controller | tracking RMS [mm] | logged [mm] | effort RMS [rpm] | share at the 2000 rpm limit | diverged |",
        "|---|---|---|---|---|---|",
    ]

    for name in ("pid", "bctde", "ftc"):
        rows = [r for r in doc["controllers"] if r["controller"] == name]
        ok = [r for r in rows if not r["diverged"]]
        med = lambda k: float(np.median([r[k] for r in ok])) if ok else None
        L.append(
            f"| {name} | {_fmt(med('rms_error_mm'))} | {_fmt(med('logged_rms_error_mm'))} | "
            f"{_fmt(med('rms_effort'), '.0f')} | {_fmt(med('saturated'), '.0%')} | {len(rows) - len(ok)}/{len(rows)} |"
        )
    L += readme_section(doc)
    L += ["", "## What this says", ""] + [f"* {x}" for x in doc["findings"]] + [""]
    (out / "README.md").write_text("\n".join(L), encoding="utf-8")


def _share(hold: dict[str, Any] | None, key: str) -> str:
    """A hold speed of ``hold`` as a share of full speed [%]."""
    if not hold or hold.get(key) is None:
        return "–"
    return f"{100.0 * hold[key] / hold['full_speed']:.1f}"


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
        f"Window by window the hold check's healthy line leaves {tw['threshold_pct']:.1f} % of full speed of "
        "margin at a hold (a bound on the next twin's from the healthy twins' own, with its margin): a smaller "
        "leak is not named at the hold itself. Over all of a log's holds the mean excess scatters less: its "
        f"bound is {_share(tw['hold'], 'mean_threshold')} % of full speed, and where the flow balance finds a "
        f"deficit in motion the largest healthy twin's mean, {_share(tw['hold'], 'mean_healthy_max')} %, tells a "
        "leak from a worn pump; those are judged at the end of the log (the delays below).",
        "",
        "| leak [% of full flow] | cases | named cross-port-leak | onset in the first hold / on the first ramp "
        "| named at a hold | median delay [s] | median size [%] | size within 30 % | named volumetric loss |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for share, v in tw["by_share"].items():
        ph = v["by_phase"]
        L.append(
            f"| {float(share) * 100:g} | {v['cases']} | {v['named']} | {ph.get('hold', 0)} / {ph.get('move', 0)} | "
            f"{v.get('named_at_hold', '–')} | "
            f"{_f(v['median_delay_s'])} | {_f(v['median_size_pct'])} | {_pct(v['size_within_30pct'])} | "
            f"{v.get('named_volumetric_loss', 0)} |"
        )
    L.append("")
    vol = doc.get("twin_volumetric_loss")
    if vol and vol["flow"]:
        fl = vol["flow"]
        real = cov.get("flow_real") or {}
        kr = real.get("k_range") or [float("nan")] * 2
        L += [
            "**Pump volumetric loss: the flow balance in motion** (`fdtde.sensors.flow`): the rod speed against "
            "the pump's speed, ΔP and the chamber pressures' rates over the steady-motion windows, its gain "
            "`k = Σ v·v̂ / Σ v̂²` judged over each log. On the **real recordings** (the measured motor speed), "
            f"left out one run at a time, `k` spread {_f(real.get('spread_pct'))} % ({_f(kr[0], '.3f')}-"
            f"{_f(kr[1], '.3f')}) and the threshold came to "
            f"{_f(real.get('threshold_pct'))} %: {real.get('false_findings', '–')} false volumetric-loss finding(s) "
            f"in {real.get('runs', '–')} runs leaving one run out, {real.get('false_findings_level', '–')} leaving "
            "one load level out. A volumetric loss cannot be added to a recording (the loop closes through the "
            "rod), so its detection is measured on the **twins (SIMULATION)**: the check fitted on the 20 healthy "
            f"twins (threshold {100 * fl['threshold']:.1f} %, spread {100 * fl['spread']:.1f} %), a pump that "
            "delivers less flow per revolution over a whole run.",
            "",
            "| volumetric loss [%] | runs | named pump-volumetric-loss | other findings | median size [%] "
            "| size within 30 % |",
            "|---|---|---|---|---|---|",
        ]
        for loss, v in vol["by_loss"].items():
            L.append(
                f"| {float(loss) * 100:g} | {v['cases']} | {v['named']} | {v['other_findings']} | "
                f"{_f(v['median_size_pct'])} | {_pct(v['size_within_30pct'])} |"
            )
        L += [
            "",
            "The last column of the leak table counts leak cases named a volumetric loss: a leak lowers `k` too "
            "(the two share a direction in motion); only the holds tell them apart, and a leak whose holds stay "
            "within the healthy twins' spread is taken for a worn pump.",
            "",
        ]
    return L


def _f(x, spec: str = ".2f") -> str:
    return "–" if x is None else format(x, spec)
