"""``--detector auto`` on a plant it was not tuned on, judged on days and profiles its calibration never saw.

OWN SIMULATION of the held-out bench variant (``datasets/presets/bench-variant.toml``; nothing in
fdtde was tuned on it), read through the identified bench model a team would have
(``--model``: the bench preset by default, or the identified one,
``reports/diagnosis/identified-variant.toml``). Calibrated with ``auto`` on a quarter hour of
healthy logs over six days and two profiles (sine, multisine; 75 s runs), grouped ``day+profile``
(each fold leaves out one day of one profile and is calibrated on the other days' other
profiles); judged on 0.5 h of healthy logs of six other days and all four profiles. Writes
``reports/robustness/auto-unseen-<model>.json`` and prints a summary; ``python -m pipelines.robustness.auto_unseen``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CAL_DAYS = (0, 1, 2, 3, 4, 5)
CAL_PROFILES = ("sine", "multisine")
TEST_DAYS = (101, 102, 103, 104, 105, 106)
TEST_PROFILES = ("sine", "multisine", "trapezoid", "pick-and-place")
RUN_S = 75.0


def main(argv: list[str] | None = None) -> int:
    import fdtde

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plant", default=str(ROOT / "datasets" / "presets" / "bench-variant.toml"))
    ap.add_argument(
        "--model",
        default="bench",
        help="the model a team has: a preset name or TOML (e.g. reports/diagnosis/identified-variant.toml)",
    )
    ap.add_argument("--out", default=None, help="default reports/robustness/auto-unseen-MODEL.json")
    ap.add_argument(
        "--target", type=float, default=None, help="false alarms per hour asked of auto (default: none held out)"
    )
    ap.add_argument("--group", default="day+profile", help="auto's folds (default day+profile; log for contrast)")
    args = ap.parse_args(argv)
    t0 = time.time()
    from fdtde.model.presets import load_preset

    model = load_preset(args.model)

    def run(profile: str, day: int, seed: int):
        return fdtde.simulate(preset=args.plant, profile=profile, duration_s=RUN_S, seed=seed, day=day)

    cal_runs = [run(p, d, 10 * d + i) for d in CAL_DAYS for i, p in enumerate(CAL_PROFILES)]
    test_runs = [(p, d, run(p, d, 1000 + 10 * d + i)) for d in TEST_DAYS for i, p in enumerate(TEST_PROFILES)]
    print(f"simulated {len(cal_runs)} + {len(test_runs)} runs ({time.time() - t0:.0f} s)", flush=True)
    cal = fdtde.calibrate(cal_runs, preset=model, detector="auto", group_by=args.group, target_far_per_hour=args.target)
    print(f"calibrated: {cal.detector.name} ({time.time() - t0:.0f} s)", flush=True)
    rows = []
    for p, d, r in test_runs:
        det = cal.evaluate(r)
        rows.append(
            {
                "profile": p,
                "day": d,
                "alarms": int(det.alarms),
                "outside": int(np.count_nonzero(det.alarm_outside_calibration)),
                "sensor_findings": len(det.sensor_faults),
            }
        )
    hours = len(test_runs) * RUN_S / 3600
    doc = {
        "simulation": True,
        "plant": Path(args.plant).name,
        "model": Path(args.model).name,
        "calibration_hours": len(cal_runs) * RUN_S / 3600,
        "calibration": {"days": CAL_DAYS, "profiles": CAL_PROFILES, "runs": len(cal_runs)},
        "judged": {"days": TEST_DAYS, "profiles": TEST_PROFILES, "runs": len(test_runs), "hours": hours},
        "target_far_per_hour": args.target,
        "group_by": args.group,
        "detector": cal.detector.name,
        "why": cal.validation.get("selection"),
        "held_out": {k: cal.validation.get(k) for k in ("groups", "hours", "alarms", "group_by")},
        "false_alarms": sum(r["alarms"] for r in rows),
        "false_sensor_findings": sum(r["sensor_findings"] for r in rows),
        "by_profile": {p: sum(r["alarms"] for r in rows if r["profile"] == p) for p in TEST_PROFILES},
        "rows": rows,
        "seconds": time.time() - t0,
    }
    out = Path(
        args.out
        or ROOT
        / "reports"
        / "robustness"
        / f"auto-unseen-{Path(args.model).stem}{'' if args.group == 'day+profile' else '-' + args.group}.json"
    )
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    tmp.replace(out)
    print(
        f"auto picked {doc['detector']}: {doc['false_alarms']} false alarm(s) and {doc['false_sensor_findings']} "
        f"false sensor finding(s) in {hours:.2f} h of unseen days and profiles ({doc['by_profile']}); "
        f"why: {doc['why']} ({doc['seconds']:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    import fdtde

    fdtde.configure_jit_cache()
    sys.exit(main())
