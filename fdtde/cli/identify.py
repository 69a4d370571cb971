"""``fdtde identify``: plant parameters by least squares from a healthy log."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, input_options, positive, salvage_exit

NAME = "identify"
HELP = "identify g_a, g_b, h_a, h_b, h_c from a healthy log and write a preset"
DESCRIPTION = (
    "Least squares on eq. (6) in integral form over short windows (no measured signal is "
    "differentiated), with 95 % intervals, R^2 on held-out data (the last 30 % of the log, fitted "
    "on the rest) and a fit figure. Refused (exit 10, nothing written) when a held-out R^2 is "
    "below 0.98 (hydraulics) or 0.95 (mechanics), a parameter is non-physical or its interval "
    "wider than +-25 %; --force writes it, "
    "marked. Friction (k_f, f_c) and the "
    "supply pressure come from the base preset (--preset, default the log's own or paper); "
    "h_c cannot be told from the data at these speeds and is held at the base value. The "
    "output is a preset the other commands accept (--preset FILE)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde identify``."""
    p.add_argument("log", help="healthy log (.mcap; any format, or a rosbag2 directory, with --map)")
    p.add_argument("-o", "--output", required=True, help="preset .toml to write")
    p.add_argument("--preset", help="base preset (friction, supply, sensors); default the log's own, else paper")
    p.add_argument("--window", type=positive(), default=0.5, metavar="S", help="integration window [s] (default 0.5)")
    p.add_argument("--figure", metavar="PNG", help="fit figure (default: beside the output)")
    p.add_argument(
        "--force",
        action="store_true",
        help="write the preset even when the identification is refused (marked as such in the file)",
    )
    p.add_argument("--json", action="store_true", help="print estimates, intervals and R^2 as JSON")
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Identify, write the preset and the figure."""
    from pathlib import Path

    from fdtde import api
    from fdtde.analysis.identify import fit_figure, write_preset
    from fdtde.estimation.residual import model_of
    from fdtde.io.series import output_format

    output_format(args.output, (".toml",))
    figure = args.figure or str(Path(args.output).with_suffix(".png"))
    output_format(figure, (".png",))
    log = api.load_log(args.log, preset=args.preset, **input_options(args))
    from fdtde._util.errors import IdentificationError

    result = api.identify(log, preset=args.preset, window_s=args.window)
    if result.refused and not result.physical:
        raise IdentificationError(
            f"identification refused: {result.refused[0]}; a non-physical model is not written, "
            "even with --force (the log may not excite the actuator, or the base preset's kind "
            "may not be this actuator's: see docs/bench-logs.md)",
            path=args.log,
        )
    if result.refused and not args.force:
        raise IdentificationError(
            f"identification refused: {result.refused[0]}"
            + (f" (and {len(result.refused) - 1} more)" if len(result.refused) > 1 else "")
            + "; nothing written (--force writes it anyway, marked)",
            path=args.log,
        )
    base = model_of(log, args.preset)
    write_preset(result, base, args.output, str(args.log))
    fit_figure(result, figure)
    doc = result.to_dict() | {"output": args.output, "figure": figure}
    lines = [f"wrote {args.output} (base {base.name}) and {figure}"]
    for k, v in result.estimates.items():
        lo, hi = result.ci95[k]
        fixed = " (held: not identifiable)" if k in result.fixed else ""
        lines.append(f"  {k:4s} = {v:.6g}  95% [{lo:.6g}, {hi:.6g}]{fixed}")
    lines.append(f"  fit R^2: mechanics {result.r2['mechanics']:.5f}, hydraulics {result.r2['hydraulics']:.5f}")
    if result.held_out_r2:
        lines.append(
            f"  held-out R^2: mechanics {result.held_out_r2['mechanics']:.5f}, "
            f"hydraulics {result.held_out_r2['hydraulics']:.5f}"
        )
    lines.append(
        "  terms beyond eq. (6), chosen on held-out windows: "
        + (", ".join(f"{k} = {v}" for k, v in result.terms.items()) or "none")
    )
    if result.free_run:
        fr = result.free_run
        lines.append(
            f"  free run ({fr['segments']} x {fr['segment_s']:g} s from the logged state): median RMS error "
            f"y {fr['y_relative']:.1%}, P_L {fr['p_l_relative']:.1%} of their variation"
        )
    for r in result.refused:
        lines.append(f"  REFUSED (written because of --force): {r}")
    emit(args, doc, "\n".join(lines))
    return salvage_exit([log.report])
