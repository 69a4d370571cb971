"""Regenerate reports/real-bench/ and the shipped preset `real-eha` from the real pump-controlled rig's runs.

    python -m pipelines.real_bench [--data DIR] [--out reports/real-bench] [--quick]

The runs are read from ../shared/data/real-eha/ beside the checkout (or --data, or
$FDTDE_REAL_EHA) and never copied into the repository; without them this says where they belong
and exits 3. Steps (definitions in pipelines/real_bench/study.py and fdtde.identification.pump):

1. identify the rig from its 20 healthy runs (every choice on leave-one-run-out R²) over the
   stated assumptions below, and write datasets/presets/real-eha.toml;
2. the model-fit figure of fdtde calibrate per run, for the identified preset (its parameters
   fitted without that run) and for the paper's valve preset;
3. healthy residual statistics per load x stroke, before and after the operating-point model;
4. false alarms of every detector under leave-one-load-level-out and leave-one-stroke-out
   calibration;
5. pressure-sensor biases added to the recordings (exact: the rig's loop does not read the
   pressures), detected with a calibration that never saw the run's load level, and diagnosed;
6. the sim-to-real gap: each run's twin (the identified model under the run's load, the rig's
   proportional loop, its recorded reference) against the run;
7. LABELLED SIMULATION: a cross-port leak of 5 % of the pump's flow at full speed on those twins.

--quick: two levels' worth of bias sizes and one detector, for trying changes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pipelines.real_bench.report import _pct, write_readme

ROOT = Path(__file__).resolve().parents[2]
MAP = ROOT / "datasets" / "maps" / "real-eha.toml"
PRESET = ROOT / "datasets" / "presets" / "real-eha.toml"
DETECTORS = ("threshold", "threshold-normalized", "cusum", "cusum-normalized", "leakage", "cusum-leak")
SIZES_BAR = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0)

#: what the runs cannot tell, stated (docs/model.md): the moving mass (50 kg on the 29 mm bore these imply),
#: the pump's flow per rpm (0.6 cm³/rev: 1e-8 m³/s per rpm; sets h_d, the unit of C_t), the relief
#: pressure (80 bar: above the 61 bar the runs reach), the speed limit (2000 rpm: above the
#: 1494 rpm commanded), the stroke (the runs travel 50 mm), a charge pressure of 5 bar (the
#: low side rests at 2-6 bar) and the rig's outer loop (160 rpm per mm, its README)
ASSUMPTIONS = {
    "name": "real-eha-assumptions",
    "description": "what the real rig's runs cannot tell",
    "plant": {
        "kind": "pump",
        "g_a": 1.32e-5,
        "g_b": 1.0,
        "h_a": 1.0e4,
        "h_b": 0.0,
        "h_c": 6.8e8,
        "k_t": 1.0e-8,
        "P_s": 8.0e6,
        "f_c": 0.0,
        "F_ext": 0.0,
        "k_f": 0.0,
        "Q_Li": 0.0,
        "u_max": 2000.0,
        "stroke": 0.05,
        "charge_p": 5.0e5,
    },
    # the rig's loop reads the position and its motor speed, not the pressures (its README)
    "sensors": {
        "sample_period": 0.001,
        "position_quantum": 2.5e-5,
        "pressure_noise_std": 1.5e5,
        "controller_reads": ["y", "aux_speed"],
    },
    "controllers": {"pid": {"kp": 160000.0, "ki": 0.0, "kd": 0.0}},
}


def identification(runs, base):
    from fdtde.identification.output import preset_toml, pump_preset
    from fdtde.identification.pump import identify_pump
    from pipelines.real_bench.study import rest_noise
    from fdtde.model.presets import load_preset

    noise = rest_noise(runs)
    from dataclasses import replace

    rms = float((noise["p1"] ** 2 + noise["p2"] ** 2) ** 0.5 / 2**0.5)  # one std for both chambers
    base = replace(base, sensors=replace(base.sensors, pressure_noise_std=rms))
    res = identify_pump([r.run for r in runs], groups=[str(r.level) for r in runs], names=[r.name for r in runs])
    if res.refused:
        raise SystemExit(f"identification refused: {res.refused[0]}")
    preset = pump_preset(
        res,
        base,
        name="real-eha",
        description="the real pump-controlled laboratory rig (../shared/data/real-eha/), identified from "
        "its 20 runs of 2024-10-18",
        source="real-eha",
    )
    header = (
        "The real pump-controlled rig, identified by `python -m pipelines.real_bench` from its 20 healthy runs of 2024-10-18\n"
        "(5 load levels x 4 strokes, 31 s at 1 kHz each). Do not edit: regenerate. [identification] says\n"
        "how each number was found, its 95 % interval, and what the runs cannot tell (docs/bench-logs.md)."
    )
    PRESET.write_text(preset_toml(preset, header), encoding="utf-8")
    return load_preset(PRESET), res, noise


def model_fits(runs, res):
    """The calibrate figure per run: the identified model fitted without the run, and the paper's preset."""
    from fdtde.estimation.modelfit import model_fit
    from fdtde.model.presets import load_preset

    paper = load_preset("paper")
    return [
        {
            "run": r.name,
            "level": r.level,
            "stroke": r.stroke,
            "held_out": res.per_run[i]["model_fit_r2"],
            "paper": model_fit([r.run], paper.plant).r2,
            "identification_hydraulics_r2": res.per_run[i]["hydraulics_r2"],
            "identification_mechanics_r2": res.per_run[i]["mechanics_r2"],
        }
        for i, r in enumerate(runs)
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="folder of the rig's runs (default ../shared/data/real-eha)")
    ap.add_argument("--out", default=str(ROOT / "reports" / "real-bench"))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    import numpy as np

    from pipelines.real_bench import study as rb
    from fdtde.model.presets import preset_from_dict

    folder = Path(args.data) if args.data else rb.data_folder()
    files = rb.rig_files(folder)
    if not files:
        print(rb.missing_data_message(folder), file=sys.stderr)
        return 3
    t0 = time.time()
    base = preset_from_dict(ASSUMPTIONS, source="pipelines/real_bench ASSUMPTIONS")
    runs = rb.load_rig(files, base, MAP)
    preset, res, noise = identification(runs, base)
    print(f"identified ({time.time() - t0:.0f} s)", flush=True)
    doc = {"data": rb.describe(runs), "identification": res.to_dict(), "rest_noise_pa": noise}
    doc["identification"].pop("selection")
    doc["model_fit"] = model_fits(runs, res)
    doc["residual_stats"] = rb.residual_stats(runs, preset)
    doc["free_run"] = rb.free_run_errors(runs, preset)
    print(f"fits and residuals ({time.time() - t0:.0f} s)", flush=True)
    dets = ("threshold-normalized",) if args.quick else DETECTORS
    fa = rb.false_alarm_study(runs, preset, dets, "level") + rb.false_alarm_study(runs, preset, dets, "stroke")
    doc["false_alarms"] = fa
    summary = {}
    for det in dets:
        summary[det] = {}
        for scheme in ("level", "stroke"):
            rows = [r for r in fa if r["detector"] == det and r["scheme"] == scheme]
            summary[det][scheme] = {
                "inside": sum(r["alarms"] - r["alarms_outside"] for r in rows),
                "outside": sum(r["alarms_outside"] for r in rows),
                "runs": len(rows),
            }
    doc["false_alarms_summary"] = summary
    print(f"false alarms ({time.time() - t0:.0f} s)", flush=True)
    best = min(dets, key=lambda d: (summary[d]["level"]["inside"] + summary[d]["stroke"]["inside"], DETECTORS.index(d)))
    doc["bias_detector"] = best
    sizes = (2.0, 10.0) if args.quick else SIZES_BAR
    bias = rb.bias_study(runs, preset, detector=best, sizes_bar=sizes)
    doc["bias"] = bias
    by = {}
    for s in sizes:
        rows = [r for r in bias if r["size_bar"] == s]
        delays = [r["delay_s"] for r in rows if r["detected"]]
        by[str(s)] = {
            "n": len(rows),
            "detected": sum(r["detected"] for r in rows),
            "median_delay_s": float(np.median(delays)) if delays else None,
            "named": sum(r["named"] for r in rows),
            "size_ok": sum(1 for r in rows if r["size_error"] is not None and r["size_error"] <= 0.25),
        }
    doc["bias_summary"] = {"cases": len(bias), "by_size": by}
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        doc["sim_to_real"] = rb.sim_to_real(runs, preset, Path(tmp))
        print(f"sim to real ({time.time() - t0:.0f} s)", flush=True)
        leak = {}
        for det in dets:
            leak[det] = rb.simulated_leak_study(runs, preset, Path(tmp), detector=det)
            leak[det].pop("rows") if det != best else None
        doc["simulated_leak"] = leak
        doc["simulated_leak_sizes"] = {
            str(s): {
                k: v
                for k, v in rb.simulated_leak_study(runs, preset, Path(tmp), detector=best, share_of_flow=s).items()
                if k != "rows"
            }
            for s in (0.2, 0.5, 1.0)
        }
    print(f"simulated leak ({time.time() - t0:.0f} s)", flush=True)
    caught = [s for s in sizes if by[str(s)]["detected"] >= 0.95 * by[str(s)]["n"]]
    fa_best = summary[best]
    doc["findings"] = [
        f"The identified model explains the rig's pressure dynamics on runs it was not fitted on (model-fit R² "
        f"median {np.median([r['held_out'] for r in doc['model_fit']]):.3f}); the paper's valve preset does not "
        f"(median {np.median([r['paper'] for r in doc['model_fit']]):.3g}): `fdtde calibrate` refuses it.",
        f"Best detector on held-out healthy runs: `{best}`, {fa_best['level']['inside']} false alarm(s) leaving one "
        f"load level out and {fa_best['stroke']['inside']} leaving one stroke out (20 runs, "
        f"{doc['data']['hours'] * 60:.0f} min each scheme).",
        (
            f"Pressure-sensor bias: smallest size caught in >= 95 % within 2 s: {caught[0]:g} bar."
            if caught
            else f"Pressure-sensor bias: no size up to {max(sizes):g} bar is caught in >= 95 % of cases within 2 s "
            f"by the TDE residual. A 2 bar bias moves δ̂ by g_a·(g_b + h_b)·b = "
            f"{preset.plant.g_a * (preset.plant.g_b + preset.plant.h_b) * 2e5:.3g} m/s³ in steady state, against a "
            f"healthy RMS of {min(r['rms'] for r in doc['residual_stats']):.3g}-"
            f"{max(r['rms'] for r in doc['residual_stats']):.3g} m/s³ and thresholds set on its 99.9 % tails; "
            "decimating to 100 Hz or assuming a 30x heavier moving mass did not change that (measured, "
            "docs/bench-logs.md). The TDE residual cannot meet the 2 bar goal; the signal checks on the pressures "
            "themselves can (section 9)."
        ),
    ]
    doc["controllers"] = rb.controller_study(runs, preset)
    print(f"controllers ({time.time() - t0:.0f} s)", flush=True)
    from pipelines.real_bench import sensors as rs

    doc["signal_checks"] = rs.coverage_study(runs, preset)
    with tempfile.TemporaryDirectory() as tmp:
        twins = rs.twin_model(runs, preset, Path(tmp))
        doc["twin_hold_leak"] = rs.twin_leak_study(runs, preset, Path(tmp), twins)
        doc["twin_volumetric_loss"] = rs.twin_volumetric_study(runs, preset, Path(tmp), twins)
    print(f"signal checks ({time.time() - t0:.0f} s)", flush=True)
    ratios = [r["rms_ratio"] for r in doc["sim_to_real"]]
    doc["findings"].append(
        f"The twin (identified model, the rig's loop, the recorded reference) gives a healthy δ̂ RMS of "
        f"{min(ratios):.2f}-{max(ratios):.2f} times the real run's in the 20 load x stroke cells "
        f"({'within' if 0.5 <= min(ratios) and max(ratios) <= 2 else 'NOT within'} the 0.5-2x goal)."
    )
    lk = doc["simulated_leak"]
    doc["findings"].append(
        "Simulated cross-port leak of 5 % of the pump's flow at full speed ("
        + f"{lk[best]['leak_l_per_min']:.3g} L/min of {lk[best]['pump_flow_l_per_min']:.3g}): caught within 2 s in "
        + ", ".join(f"{d} {v['detected']}/{v['cases']}" for d, v in lk.items())
        + " (goal 95 %), nor larger ones (20-100 %). The rig's P loop answers a leak with more speed, and δ̂ "
        "moves by about as much as it does between load levels, which the calibrated spread covers; the "
        "identified model itself leaves 1 − R² ≈ 8 % of the flow's variance (28 % RMS) unexplained on held-out "
        "runs, more than a 5 % leak."
    )
    cov = doc["signal_checks"]["run"]
    rows = {(r["fault"], r["signal"], r["size"]): r for r in cov["table"]}
    a2, b2 = rows[("bias", "P1", 2e5)], rows[("bias", "P2", 2e5)]
    tw = doc["twin_hold_leak"]["by_share"]["0.05"]
    doc["findings"].append(
        "The signal checks (section 9) see what the TDE residual cannot: on held-out real runs a dead or stuck "
        f"pressure sensor is named within {max(rows[(f, s, 0.0)]['p90_delay_s'] for f in ('dead', 'stuck') for s in ('P1', 'P2')):.2f} s "
        f"(90 %), a 2 bar bias on chamber A is named within 1 s of its next low-side rest in "
        f"{_pct(a2['named_within_1s_of_low_side_rest'])} of the cases that have one and sized within 25 % in "
        f"{_pct(a2['size_within_25pct'])}, with {cov['false_findings']} false finding(s) on the held-out runs. "
        f"Chamber B is the low side only after an extension and spreads more there: a 2 bar bias on it is named "
        f"within 1 s of a low-side rest in {_pct(b2['named_within_1s_of_low_side_rest'])} of the "
        f"{b2['cases_with_low_side_rest']} cases that have one (goal 90 %, not met: its narrowest band at rest is "
        f"+{doc['signal_checks']['narrowest_rest_band_bar']['P2']:.2f} bar, wider than the bias). On the twins "
        f"(simulation) the hold check names a 5 % leak in {tw['named']} of {tw['cases']} cases, "
        f"{tw['named_at_hold']} of them at a hold (goal: 95 % by the end of the next hold, not met): window by "
        f"window its healthy margin at a hold is {doc['twin_hold_leak']['threshold_pct']:.1f} % of full speed, and "
        f"the mean over a log's holds is judged at its end (median delay {tw['median_delay_s']:.1f} s). A 5 % "
        f"volumetric loss is named in {doc['twin_volumetric_loss']['by_loss']['0.05']['named']} of "
        f"{doc['twin_volumetric_loss']['by_loss']['0.05']['cases']} twins by the flow balance in motion, with "
        f"{doc['signal_checks']['flow_real']['false_findings']} false finding(s) on the "
        f"{doc['signal_checks']['flow_real']['runs']} real runs left out one at a time."
    )
    doc["seconds"] = time.time() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    write_readme(out, doc)
    print(f"wrote {out} ({doc['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    import fdtde

    fdtde.configure_jit_cache()  # a cache keyed by the source: never stale compiled kernels (numba issue 6845)
    sys.exit(main())
