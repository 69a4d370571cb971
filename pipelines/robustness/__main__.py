"""Regenerate reports/robustness/: detectors on the bench-grade plant, on profiles and days they were not calibrated on.

    python -m pipelines.robustness [--out reports/robustness] [--quick]

Steps (pipelines/robustness/study.py has the definitions):

1. identify the bench from one 60 s excitation log (`fdtde excite` + the bench on day 1), the
   way a bench engineer would, and keep the identified preset beside the report;
2. for the nominal preset and the identified one: calibrate every detector on healthy runs of
   two profiles x three days, evaluate on held-out days and all four profiles;
3. the same calibration and evaluation on a held-out plant, datasets/presets/bench-variant.toml
   (physics beyond the bench preset's; no fdtde setting tuned on it);
4. write results.json, README.md (tables with run counts) and a figure.

--quick runs a small design (a few minutes on two cores) for trying changes; the committed
report is the full design.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from pipelines.robustness.report import HELD_OUT, HELD_OUT_ID, figure, write_readme

ROOT = Path(__file__).resolve().parents[2]
DETECTORS = ("threshold", "threshold-normalized", "cusum", "cusum-normalized", "cusum-leak", "leakage")


def identified_preset(out: Path, plant: str = "bench", name: str = "identified.toml"):
    """Identify ``plant`` from an excitation log against its own preset; write ``name`` into ``out``."""
    import fdtde
    from fdtde.experiments.excite import excitation, write_excitation
    from fdtde.identification.identify import identify
    from fdtde.identification.output import write_preset
    from fdtde.model.presets import load_preset

    base = load_preset(plant)
    with tempfile.TemporaryDirectory() as tmp:
        ref = Path(tmp) / "excite.csv"
        write_excitation(excitation(base), ref, None)
        run = fdtde.simulate(preset=base, profile=f"csv:{ref}", duration_s=60.0, seed=1, day=1)
    result = identify(run, base)
    if result.refused:
        raise SystemExit(f"identification of {plant} refused: {result.refused[0]}")
    write_preset(result, base, out / name, f"the {plant} plant's 60 s excitation log (day 1, seed 1)")
    return load_preset(out / name), result


def design(quick: bool, calibration_days: tuple[int, ...] | None = None):
    from pipelines.robustness.study import StudyDesign

    # calibration: a continuous profile and one with holds (so that rest and breakaway are calibrated);
    # the paper's sine and the trapezoid are seen only at evaluation
    base: dict = dict(calibration_profiles=("multisine", "pick-and-place"), detectors=DETECTORS)
    if calibration_days:
        base["calibration_days"] = tuple(calibration_days)
    if quick:
        return StudyDesign(
            **base,
            calibration_s=300.0,
            healthy_s=300.0,
            evaluation_days=tuple(range(100, 103)),
            faulty_runs=6,
            smallest_runs=4,
            smallest_grid=(1e-8, 2.5e-8),
            drift_runs=1,
            drift_s=600.0,
        )
    return StudyDesign(**base)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "reports" / "robustness"))
    ap.add_argument("--quick", action="store_true", help="a small design, for trying changes")
    ap.add_argument(
        "--held-out-replay-psi3-tc",
        type=float,
        metavar="S",
        help="replay the held-out plant's residuals with this ψ3 time constant (its loop keeps the preset's)",
    )
    ap.add_argument(
        "--calibration-days",
        metavar="D1,D2,...",
        help="day seeds of the calibration runs (default 0-5: +9 .. -10 K on the bench; docs/detection.md); "
        "the committed report is the default",
    )
    args = ap.parse_args(argv)
    days = tuple(int(d) for d in args.calibration_days.split(",")) if args.calibration_days else None
    from pipelines.robustness.study import run_study
    from fdtde.model.presets import load_preset

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    ident_preset, ident = identified_preset(out)
    bench = load_preset("bench")
    result = run_study(
        bench,
        {"nominal": bench, "identified": ident_preset},
        design(args.quick, days),
        progress=lambda m: print(f"[{time.time() - t0:6.0f} s] {m}", file=sys.stderr, flush=True),
    )
    # the held-out plant: a bench variant no fdtde setting was tuned on, calibrated and judged the same way
    variant = load_preset("bench-variant")
    held_design = design(args.quick, days)
    if args.held_out_replay_psi3_tc is not None:
        import dataclasses

        held_design = dataclasses.replace(held_design, replay={"psi3_tc": args.held_out_replay_psi3_tc})
    held = run_study(
        variant,
        {HELD_OUT: variant},
        held_design,
        progress=lambda m: print(f"[{time.time() - t0:6.0f} s] {m}", file=sys.stderr, flush=True),
    )
    # and with the model `fdtde identify` writes for it, as a bench engineer would do first
    ident_variant, ident_v = identified_preset(out, "bench-variant", "identified-variant.toml")
    held_id = run_study(
        variant,
        {HELD_OUT_ID: ident_variant},
        held_design,
        progress=lambda m: print(f"[{time.time() - t0:6.0f} s] {m}", file=sys.stderr, flush=True),
    )
    doc = result.to_dict() | {"identification": ident.to_dict(), "held_out_identification": ident_v.to_dict()}
    doc["models"][HELD_OUT] = held.models[HELD_OUT] | {"plant": variant.name, "replay": dict(held_design.replay)}
    doc["models"][HELD_OUT_ID] = held_id.models[HELD_OUT_ID] | {"plant": variant.name}
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1, default=float))
    tmp.replace(out / "results.json")
    write_readme(out, doc, ident, time.time() - t0)
    figure(out, doc)
    print(
        f"wrote {out}/README.md, results.json, smallest_leak.png, identified.toml, identified-variant.toml "
        f"in {time.time() - t0:.0f} s"
    )
    return 0


if __name__ == "__main__":
    import fdtde

    fdtde.configure_jit_cache()  # a cache keyed by the source: never stale compiled kernels (numba issue 6845)
    raise SystemExit(main())
