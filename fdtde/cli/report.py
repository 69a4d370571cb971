"""``fdtde report``: one self-contained report folder from result JSON files."""

from __future__ import annotations

import argparse

from fdtde.cli.common import emit

NAME = "report"
HELP = "an offline HTML + Markdown report from results of detect, compare, sweep, replay"
DESCRIPTION = (
    "Collect the JSON results of `fdtde detect --json`, `compare --json`, `sweep --json` and "
    "`replay --json` (saved to files) into one self-contained folder: index.html (no scripts, "
    "fonts or CDNs), summary.md, PNG figures with units and captions, CSV tables."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde report``."""
    p.add_argument("results", nargs="+", help="result .json files")
    p.add_argument("-o", "--output", default="reports/report", help="output folder (default reports/report)")
    p.add_argument("--title", default="fdtde report", help="report title")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")


def run(args: argparse.Namespace) -> int:
    """Write the report."""
    from fdtde.api import write_results_report

    out, titles = write_results_report(args.results, args.output, args.title)
    emit(args, {"output": str(out), "sections": titles}, f"wrote {out}/index.html ({', '.join(titles)})")
    return 0
