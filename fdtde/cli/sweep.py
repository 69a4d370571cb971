"""``fdtde sweep``: detection delay and false alarms over α × C_t0."""

from __future__ import annotations

import argparse
import sys

from fdtde.cli.common import emit, positive

NAME = "sweep"
HELP = "detection delay and false-alarm rate over fault rate alpha x size C_t0"
DESCRIPTION = (
    "Sweep the fault evolution rate alpha and the leakage coefficient C_t0: for each "
    "(controller, detector, alpha, C_t0) cell, simulate --seeds faulty runs and report "
    "runs, detections, miss rate, median and 95th-percentile delay (misses right-censored); "
    "calibrate every detector on --healthy-hours of healthy runs to --target-far-per-hour "
    "and measure false alarms on as many held-out healthy hours. Healthy and faulty runs "
    "get nuisance variation (+-10 %% plant parameters, a load step, noise) unless "
    "--no-nuisance. Runs on all local cores, or on a Dask cluster with --scheduler. "
    "Finished chunks are kept in the state folder and skipped when rerun. Values: a list "
    "(1,2,4), lin:start:stop:num or log:start:stop:num. Exit code 5: some chunks failed "
    "(listed), the rest completed."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde sweep``."""
    p.add_argument("--alpha", help="fault evolution rates [1/s], e.g. log:0.5:16:6 (required without --faults)")
    p.add_argument("--ct0", help="leak sizes [m^3/(s Pa^0.5)], e.g. log:5e-9:5e-8:6 (required without --faults)")
    p.add_argument(
        "--faults",
        metavar="NAMES",
        help="measure diagnosis instead: these faults (comma-separated, or all), each at three sizes, "
        "--seeds runs per cell on --preset (use bench), diagnosed after the first of --detectors "
        "(default cusum-normalized; calibrated on healthy multisine and pick-and-place); prints and writes "
        "(-o .json) the "
        "confusion matrix, isolation delay and size error (docs/diagnosis.md); local only",
    )
    p.add_argument("--seeds", type=int, default=10, help="faulty runs per cell (default 10)")
    p.add_argument("--controllers", default="ftc", help="comma-separated (default ftc)")
    p.add_argument("--detectors", default="threshold,cusum,leakage", help="default threshold,cusum,leakage")
    p.add_argument(
        "--healthy-hours",
        type=positive(),
        default=1.0,
        metavar="H",
        help="healthy hours per controller, for calibration and again for measuring false alarms (default 1)",
    )
    p.add_argument(
        "--target-far-per-hour",
        type=positive(),
        default=0.01,
        metavar="X",
        help="false-alarm rate the thresholds are calibrated for (default 0.01: one per 100 h)",
    )
    p.add_argument("--no-nuisance", action="store_true", help="no parameter spread or load steps")
    p.add_argument(
        "--mismatch",
        action="store_true",
        help="with nuisance: controllers keep the nominal model instead of each run's own",
    )
    p.add_argument("--preset", default="paper", help="preset (default paper)")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML")
    p.add_argument("--workers", type=positive(int), help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run chunks on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--state", metavar="DIR", help="folder of finished chunks (default <output>.state)")
    p.add_argument(
        "-o", "--output", metavar="FILE", help="results .csv or .parquet (cells; .healthy and .tradeoff beside)"
    )
    p.add_argument("--figures", metavar="DIR", help="write heatmaps, the trade-off curve and sweep.json here")
    p.add_argument("--json", action="store_true", help='print {"cells": [...], "healthy": [...], ...}')
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run the sweep, write tables and figures, print the healthy summary."""
    from fdtde._util.errors import ExitCode
    from fdtde.sweeps.output import check_output_path, write_outputs
    from fdtde.api import sweep

    if args.faults:
        return _diagnosis_sweep(args)
    if args.alpha is None or args.ct0 is None:
        from fdtde._util.errors import UsageError

        raise UsageError("give --alpha and --ct0 (or --faults for a diagnosis sweep)")
    if args.output:
        check_output_path(args.output)
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        progress = lambda total, label: tqdm(total=total, desc=label, unit="chunk", file=sys.stderr)  # noqa: E731
    result = sweep(
        alpha=args.alpha,
        ct0=args.ct0,
        n_seeds=args.seeds,
        controllers=args.controllers,
        detectors=args.detectors,
        healthy_hours=args.healthy_hours,
        target_far_per_hour=args.target_far_per_hour,
        nuisance=not args.no_nuisance,
        mismatch=args.mismatch,
        preset=args.preset,
        gains=args.gains,
        workers=args.workers,
        scheduler=args.scheduler,
        state=args.state or (f"{args.output}.state" if args.output else None),
        progress=progress,
    )
    command = "fdtde sweep " + " ".join(a for a in sys.argv[2:] if a not in ("--json", "-q", "--quiet"))
    doc = write_outputs(result, output=args.output, figures=args.figures, command=command)
    lines = [
        f"{len(result.cells)} cells, {args.seeds} seeds each; thresholds for "
        f"{args.target_far_per_hour:g} false alarms per healthy hour"
    ]
    for h in result.healthy:
        lines.append(
            f"  {h['controller']}/{h['detector']:9s} healthy {h['hours']:.1f} h: "
            f"{h['false_alarms']} false alarms ({h['far_per_hour']:.3g}/h)"
        )
    for f in result.failures:
        lines.append(f"  FAILED chunk {f}")
    emit(args, doc, "\n".join(lines))
    return int(ExitCode.SWEEP_CHUNKS_FAILED if result.failures else ExitCode.OK)


def _diagnosis_sweep(args: argparse.Namespace) -> int:
    """``fdtde sweep --faults``: the diagnosis study of :mod:`fdtde.sweeps.faults`."""
    import json

    from fdtde import api
    from fdtde._util.atomic import write_text_atomic
    from fdtde._util.errors import UsageError
    from fdtde.cli.common import emit

    if args.output and not str(args.output).endswith(".json"):
        raise UsageError(f"{args.output}: a diagnosis sweep writes .json")
    # the leak sweep's default detectors are the paper's; diagnosis starts from the bench's best
    detector = (
        "cusum-normalized" if args.detectors == "threshold,cusum,leakage" else args.detectors.split(",")[0].strip()
    )
    say = None if args.quiet else (lambda m: print(f"diagnosing {m}", file=sys.stderr, flush=True))
    study = api.diagnosis_sweep(args.faults, preset=args.preset, detector=detector, runs=args.seeds, progress=say)
    doc = study.to_dict()
    if args.output:
        write_text_atomic(args.output, json.dumps(doc, indent=1, default=float))
    faulty = [c for c in study.cells if not c["fault"].startswith("healthy")]
    lines = [f"{len(faulty)} cells, {args.seeds} runs each, {detector} on {study.preset}"]
    for c in study.cells:
        if c["fault"].startswith("healthy"):
            lines.append(f"  {c['fault']}: {c['healthy_share']:.1%} of {c['runs']} diagnosed healthy")
        else:
            lines.append(
                f"  {c['fault']:22s} {c['size']:<8g} detected {c['detected']:.0%}, correct {c['correct']:.0%}, "
                f"indistinguishable {c['indistinguishable']:.0%}, unknown {c['unknown']:.0%}"
            )
    emit(args, doc, "\n".join(lines))
    return 0
