"""``fdtde compare``: the paper's performance indices per controller."""

from __future__ import annotations

import argparse

from fdtde.cli.common import emit, positive

NAME = "compare"
HELP = "performance indices of controllers on the paper's scenarios (Table 2)"
DESCRIPTION = (
    "Simulate each controller on scenario 1 (disturbances, no fault) or 2 (plus the abrupt "
    "leak C_t0 = 2.5e-8 at 6 s) and print index 1 (RMS tracking error, mm) and index 2 "
    "(RMS command, V) of eq. (39), with the paper's Table 2 beside them. With -o, also "
    "figures like Figs. 3-5 and 11 and results.json. Controllers: pid, bctde, bctde-notde, "
    "ftc, ftc-notde, ftc-fixed."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde compare``."""
    p.add_argument("--preset", default="paper", help="preset name or TOML path (default paper)")
    p.add_argument("--scenario", default="1", help="1 or 2 (default 1)")
    p.add_argument("--controllers", default="pid,bctde,ftc", help="comma-separated (default pid,bctde,ftc)")
    p.add_argument(
        "--seeds",
        type=positive(int),
        default=1,
        metavar="N",
        help="noise seeds; mean and spread are reported (default 1)",
    )
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML (default: the paper's)")
    p.add_argument("-o", "--output", metavar="DIR", help="write figures and results.json here")
    p.add_argument("--json", action="store_true", help='print {"scenario": ..., "controllers": {...}}')


def run(args: argparse.Namespace) -> int:
    """Compare and print the table."""
    import json

    from fdtde import api
    from fdtde._util.atomic import write_text_atomic
    from fdtde.control import parse_controller_list
    from fdtde.model.presets import load_preset
    from fdtde.paper.compare import PAPER_MU, calibrated_mu
    from fdtde.paper.compare_figures import write_comparison_figures

    names = parse_controller_list(args.controllers)
    preset = load_preset(args.preset)
    cmp = api.compare(
        args.scenario, names, n_seeds=args.seeds, preset=preset, gains=args.gains, keep_traces=bool(args.output)
    )
    result = cmp.to_dict()
    if args.output:
        result["figures"] = write_comparison_figures(cmp, args.output, mu=calibrated_mu(preset), paper_mu=PAPER_MU)
        write_text_atomic(f"{args.output}/results.json", json.dumps(result, indent=2) + "\n")
    lines = [
        f"scenario {cmp.scenario}, preset {cmp.preset}, {args.seeds} seed(s)",
        f"{'controller':12s} {'index 1 [mm]':>14s} {'index 2 [V]':>12s} {'paper 1':>9s} {'paper 2':>9s}",
    ]
    for name, d in result["controllers"].items():
        lines.append(
            f"{name:12s} {d['rms_error_mm']:14.4f} {d['rms_effort_v']:12.4f} "
            f"{d.get('paper_rms_error_mm', float('nan')):9.4f} "
            f"{d.get('paper_rms_effort_v', float('nan')):9.4f}"
        )
    emit(args, result, "\n".join(lines))
    return 0
