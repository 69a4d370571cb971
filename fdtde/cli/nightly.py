"""``fdtde nightly``: the scheduled pipeline (see :mod:`fdtde.ops.nightly`)."""

from __future__ import annotations

import argparse
import sys

NAME = "nightly"
HELP = "the scheduled pipeline: new inbox logs -> history, night report, trend page"
DESCRIPTION = (
    "Process the logs in the inbox that the history does not know, record them (one transaction "
    "per log), write reports/<date>/ and the trend page. Quiet; logs to <reports>/nightly.log. "
    "Idempotent, crash-safe, one run at a time. Exit codes: 0 new logs processed, 7 nothing new, "
    "8 some logs rejected (moved to <inbox>/rejected/), 9 another run holds the lock, 1 failure. "
    "A configuration with [benches.NAME] tables runs a fleet: one history, pages per bench under "
    "<reports>/NAME/ and <reports>/fleet/ ranking the benches (docs/reports-and-nightly.md)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde nightly``."""
    p.add_argument("--config", required=True, help="nightly.toml (see pipelines/nightly.toml)")
    p.add_argument("--date", help="night to file the logs under (default today, YYYY-MM-DD)")
    p.add_argument("-v", "--verbose", action="store_true", help="say what happened")


def run(args: argparse.Namespace) -> int:
    """Run the pipeline once."""
    from fdtde._util.errors import ExitCode
    from fdtde.api import run_nightly
    from fdtde.ops.nightly import Locked

    try:
        code = run_nightly(args.config, night=args.date)
    except Locked as exc:
        print(f"fdtde: another nightly run is in progress (lock {exc}); exiting", file=sys.stderr)
        return int(ExitCode.LOCKED)
    if args.verbose:
        print(ExitCode(code).meaning)
    return int(code)
