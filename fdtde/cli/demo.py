"""``fdtde demo``: the whole chain on built-in defaults."""

from __future__ import annotations

import argparse
import json

NAME = "demo"
HELP = "simulate, calibrate, detect and report on built-in defaults"
DESCRIPTION = (
    "Simulate healthy and faulty closed-loop runs of the paper's EHA, write them as MCAP "
    "logs, calibrate mu on two healthy runs, detect on an unseen healthy run and on two "
    "abrupt leaks (2x and 1x the paper's C_t0), and write a figure like the paper's Fig. 3 "
    "and a Markdown summary."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde demo``."""
    p.add_argument("-o", "--output", default="reports/demo", help="output folder (default reports/demo)")
    p.add_argument("--json", action="store_true", help="print the results as JSON, no progress lines")


def run(args: argparse.Namespace) -> int:
    """Run the demo and print its results."""
    from fdtde.api import run_demo

    quiet = args.json
    summary = run_demo(args.output, progress=None if quiet else (lambda m: print(f"[demo] {m}")))
    if quiet:
        print(json.dumps(summary, indent=2))
        return 0

    def r3(v):
        return v if v is None else round(v, 3)

    for name, r in summary["results"].items():
        print(
            f"  {name:12s} alarm={'yes' if r['alarm'] else 'no ':3s} first={r3(r['first_alarm_s'])} "
            f"delay={r3(r['detection_delay_s'])} peak/mu={r['peak_over_mu']:.2f}"
        )
    for name, r in summary["leakage"]["results"].items():
        print(
            f"  {name:12s} leakage detector: alarm={'yes' if r['alarm'] else 'no '} "
            f"delay={r3(r['detection_delay_s'])} C_t estimate={r['ct_hat']:.3g}"
        )
    print(f"see {args.output}/summary.md")
    return 0
