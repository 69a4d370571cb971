"""``fdtde isolability``: which faults the logged sensors can tell apart."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, input_options, salvage_exit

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
    import numpy as np

    from fdtde import api
    from fdtde._util.errors import UsageError
    from fdtde.diagnosis.isolability import on_log, structural
    from fdtde.diagnosis.equations import equation_residuals
    from fdtde.model.presets import load_preset

    preset = load_preset(args.preset)
    doc = {"preset": preset.name, **structural(two_chambers=preset.bench is not None)}
    lines = [
        f"fault signature matrix ({preset.name}: "
        + ("two chamber pressures" if preset.bench is not None else "eq. (6), P1 + P2 = P_s")
        + ")"
    ]
    for f, eqs in doc["matrix"].items():
        lines.append(f"  {f:22s} " + (", ".join(eqs) or "— (not detectable)"))
    lines.append("pairs not structurally isolable (only by signature shape):")
    lines += [f"  {a} / {b}" for a, b, v in doc["pairs"] if v != "isolable"]
    if args.log:
        if not args.calibration:
            raise UsageError("--log needs --calibration (the model to compute the residuals with)")
        cal = api.load_calibration(args.calibration)
        log = api.load_log(args.log, **input_options(args))
        res = equation_residuals(log, cal.preset.plant, command_delay=cal.estimator.command_delay)
        t = res.time
        first = cal.evaluate(log).first_alarm_s
        split = first if first is not None and first > t[0] + 3.0 else t[0] + 0.5 * (t[-1] - t[0])
        base = slice(int(np.searchsorted(t, t[0] + 1.0)), int(np.searchsorted(t, split - 0.5)))
        win = slice(int(np.searchsorted(t, split)), t.size)
        doc["on_log"] = {
            "log": str(args.log),
            "from_s": float(split),
            "pairs": on_log(res, cal.preset.plant, base, win),
        }
        lines.append(f"on {args.log} (from {split:.2f} s): pairs alike (|cos| > 0.99), not isolable there:")
        lines += [f"  {a} / {b}: {c:.3f}" for a, b, c, v in doc["on_log"]["pairs"] if v != "isolable"] or ["  none"]
    emit(args, doc, "\n".join(lines))
    return salvage_exit([log.report] if args.log else [])
