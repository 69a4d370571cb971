"""Regenerate reports/diagnosis/: every fault at three sizes on the bench plant and a held-out plant, diagnosed.

    python -m pipelines.diagnosis [--out reports/diagnosis] [--quick]

Calibration as in reports/robustness/ (the bench, the detector `--detector auto` picks, healthy multisine and
pick-and-place on days 0-5, 10 min each); faults on held-out days 100-109 and noise seeds. Twice:
with the nominal bench preset as the model, and with the preset `fdtde identify` writes from one
60 s excitation log of the bench (as a bench engineer would, written beside the report). Then the
same on the held-out plant datasets/presets/bench-variant.toml (physics beyond the bench's; nothing
tuned on it), with its own preset as the model, and with the preset `fdtde identify` writes for it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pipelines.diagnosis.report import write_readme

ROOT = Path(__file__).resolve().parents[2]
HELD_OUT = "held-out plant `bench-variant` (its own Table 1)"
HELD_OUT_ID = "held-out plant `bench-variant`, identified"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "reports" / "diagnosis"))
    ap.add_argument("--quick", action="store_true", help="6 runs per cell, for trying changes")
    ap.add_argument(
        "--calibration-days",
        metavar="D1,D2,...",
        help="day seeds of the healthy calibration runs (default 0-5, spanning the oil temperature; docs/detection.md)",
    )
    args = ap.parse_args(argv)
    from fdtde.sweeps.faults import (
        CALIBRATION_DAYS,
        DiagnosisDesign,
        default_calibration,
        run_diagnosis_study,
    )
    from fdtde.model.presets import load_preset

    days = tuple(int(d) for d in args.calibration_days.split(",")) if args.calibration_days else CALIBRATION_DAYS
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    bench = load_preset("bench")
    from pipelines.robustness.__main__ import identified_preset

    identified, _ = identified_preset(out)
    identified_variant, _ = identified_preset(out, "bench-variant", "identified-variant.toml")
    design = DiagnosisDesign(runs=6, healthy_runs=20, unseen_runs=10) if args.quick else DiagnosisDesign()
    docs = {}
    variant = load_preset("bench-variant")  # the held-out plant: no fdtde setting was tuned on it
    for name, plant, model in (
        ("nominal", bench, bench),
        ("identified", bench, identified),
        (HELD_OUT, variant, variant),
        (HELD_OUT_ID, variant, identified_variant),
    ):
        cal = default_calibration(plant, "auto", 300.0 if args.quick else 600.0, model=model, days=days)
        study = run_diagnosis_study(
            plant,
            cal,
            design,
            progress=lambda m, name=name: print(
                f"[{time.time() - t0:6.0f} s] {name}: {m}", file=sys.stderr, flush=True
            ),
        )
        docs[name] = study.to_dict() | {
            "detector": cal.detector.name,
            "selection": cal.validation.get("selection"),
            "calibration_limit_cycles": cal.validation.get("calibration_limit_cycles", []),
            "mu": cal.mu,
            "bank": cal.bank.to_dict() if cal.bank else {},
        }
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(docs, indent=1, default=float))
    tmp.replace(out / "results.json")
    write_readme(out, docs, time.time() - t0, days, 300.0 if args.quick else 600.0)
    print(f"wrote {out}/README.md and results.json in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    import fdtde

    fdtde.configure_jit_cache()  # a cache keyed by the source: never stale compiled kernels (numba issue 6845)
    raise SystemExit(main())
