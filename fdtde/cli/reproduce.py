"""``fdtde reproduce``: the reproduction report of the paper's Section IV."""

from __future__ import annotations

import argparse
import json

from fdtde.cli.common import positive

NAME = "reproduce"
HELP = "regenerate the reproduction report of the paper's simulations"
DESCRIPTION = (
    "Run both scenarios with every controller and ablation, the measurements that explain "
    "each difference from the paper's Table 2 (derivative source, sensors, PID gain units, "
    "sampling, Table 1 as printed) and a robustness table (parameter mismatch, pressure "
    "noise); write README.md, figures and CSV tables."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde reproduce``."""
    p.add_argument(
        "-o", "--output", default="reports/reproduction", help="output folder (default reports/reproduction)"
    )
    p.add_argument("--seeds", type=positive(int), default=20, metavar="N", help="seeds per cell (default 20)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")


def run(args: argparse.Namespace) -> int:
    """Regenerate the report."""
    from fdtde.api import run_reproduction

    r = run_reproduction(
        args.output, n_seeds=args.seeds, progress=None if args.json else (lambda m: print(f"[reproduce] {m}"))
    )
    if args.json:
        print(json.dumps(r, indent=2, default=float))
    return 0
