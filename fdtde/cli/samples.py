"""``fdtde samples``: list or copy the shipped sample logs."""

from __future__ import annotations

import argparse

from fdtde.cli.common import emit

NAME = "samples"
HELP = "list (or copy) the sample logs shipped with fdtde"
DESCRIPTION = (
    "The sample logs: two healthy 30 s runs (healthy-1, healthy-2) and an abrupt leak of "
    "C_t0 = 5e-8 at 6 s (leak-5e-8), paper preset, FTC, with ground truth."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde samples``."""
    p.add_argument("--copy", metavar="DIR", help="copy them into DIR")
    p.add_argument("--json", action="store_true", help="print paths as JSON")


def run(args: argparse.Namespace) -> int:
    """List or copy the samples."""
    import shutil
    from pathlib import Path

    from fdtde._util.shipped import sample_logs

    logs = sample_logs()
    copied = {}
    if args.copy:
        dest = Path(args.copy)
        dest.mkdir(parents=True, exist_ok=True)
        for name, src in logs.items():
            copied[name] = str(shutil.copyfile(src, dest / src.name))
    result = {"samples": {k: str(v) for k, v in logs.items()}, "copied": copied}
    emit(args, result, "\n".join(f"{k:12s} {v}" for k, v in (copied or result["samples"]).items()))
    return 0
