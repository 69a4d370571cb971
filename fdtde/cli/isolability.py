"""``fdtde isolability``: which faults the logged sensors can tell apart."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, salvage_exit

NAME = "isolability"
HELP = "which pairs of faults y, P1, P2 and u can tell apart"
DESCRIPTION = (
    "Print the fault signature matrix (which of the mechanics, hydraulics and chamber-sum residuals "
    "each fault enters) and, for every pair of faults, whether they are structurally isolable or only "
    "by the shape of their signatures. With --log and --calibration, also how alike each pair looks "
    "on that log (cosine of their whitened signatures after its first alarm, or over the whole log)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde isolability``."""
    p.add_argument("--preset", default="bench", help="bench (chamber pressures are states, default) or paper (eq. 6)")
    p.add_argument("--log", help="a log to judge the signatures' shapes on")
    p.add_argument("--calibration", help="calibration.json (its model; needed with --log)")
    p.add_argument("--json", action="store_true", help="print the matrix and the pairs as JSON")
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Analyse and print."""
    from fdtde import api
    from fdtde.cli.common import read_options

    found = api.isolability(
        args.preset, log=args.log, calibration=args.calibration, read=read_options(args) if args.log else None
    )
    doc = found.to_dict()
    lines = [
        f"fault signature matrix ({doc['preset']}: "
        + ("two chamber pressures" if doc["two_chambers"] else "eq. (6), P1 + P2 = P_s")
        + ")"
    ]
    for f, eqs in doc["matrix"].items():
        lines.append(f"  {f:22s} " + (", ".join(eqs) or "— (not detectable)"))
    lines.append("pairs not structurally isolable (only by signature shape):")
    lines += [f"  {a} / {b}" for a, b, v in doc["pairs"] if v != "isolable"]
    if "on_log" in doc:
        split = doc["on_log"]["from_s"]
        lines.append(f"on {args.log} (from {split:.2f} s): pairs alike (|cos| > 0.99), not isolable there:")
        lines += [f"  {a} / {b}: {c:.3f}" for a, b, c, v in doc["on_log"]["pairs"] if v != "isolable"] or ["  none"]
    emit(args, doc, "\n".join(lines))
    return salvage_exit([found.report])
