"""``fdtde replay``: a log through alternative controllers (shadow or twin)."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, read_options, salvage_exit

NAME = "replay"
HELP = "replay a log through alternative controllers (shadow or twin)"
DESCRIPTION = (
    "shadow: feed each controller the recorded measurements and reference and compare its "
    "commands with the logged command (the controller that made a simulated log reproduces "
    "it exactly). twin: close each controller's loop on the model (--preset, e.g. one from "
    "`fdtde identify`, else the log's own) driven by the log's reference and by the part of "
    "the TDE-reconstructed lumped disturbance the model lacks (a leak in the log reaches "
    "the twin); Table-2 indices per controller."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde replay``."""
    from fdtde.replays import MODES

    p.add_argument("log", help="log (.mcap; any format, or a rosbag2 directory, with --map)")
    p.add_argument("--controllers", default="pid,bctde,ftc", help="comma-separated (default pid,bctde,ftc)")
    p.add_argument("--mode", choices=MODES, default="shadow", help="default shadow")
    p.add_argument("--preset", help="model (default: the log's own, else paper)")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML")
    p.add_argument("-o", "--output", metavar="DIR", help="write the figure, the JSON and the traces here")
    p.add_argument(
        "--window",
        metavar="T0,T1",
        help="replay only the samples with T0 <= t <= T1 [s of log time], read alone (a log of more than "
        "1 M samples is replayed by windows); the controllers start afresh at T0",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help='print {"mode": ..., "command_unit": "V", "controllers": {"ftc": {"rms_effort_v": ..., ...}}} '
        "(rms_effort_rpm on a pump)",
    )
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Replay and print the indices."""
    import json
    from pathlib import Path

    from fdtde import api
    from fdtde._util.atomic import write_text_atomic
    from fdtde.replays import replay_figure
    from fdtde.control import parse_controller_list
    from fdtde.io.series import write_series

    from fdtde._util.errors import UsageError
    from fdtde.replays import bounded_run

    names = parse_controller_list(args.controllers)
    window = None
    if args.window:
        try:
            t0, t1 = (float(x) for x in args.window.split(","))
        except ValueError:
            raise UsageError(f"--window takes T0,T1 in seconds, got {args.window!r}") from None
        window = (t0, t1)
    log = bounded_run(read_options(args, args.preset).chunks(args.log), window, path=str(args.log))
    result = api.replay(log, names, mode=args.mode, preset=args.preset if args.map is None else None, gains=args.gains)
    doc = result.to_dict()
    if args.output:
        out = Path(args.output)
        replay_figure(log, result, out / f"replay_{args.mode}.png")
        write_text_atomic(out / f"replay_{args.mode}.json", json.dumps(doc, indent=2) + "\n")
        df = result.to_dataframe()
        write_series(out / f"replay_{args.mode}.parquet", {k: df[k].to_numpy() for k in df.columns})
    key = result.diff_key if args.mode == "shadow" else "rms_error_mm"
    lines = [f"{args.log}: {args.mode} replay on model {result.model}" + (f", t = {args.window} s" if window else "")]
    for name, d in result.controllers.items():
        if d.get("diverged"):
            lines.append(
                f"  {name:12s} DIVERGED: the twin left the cylinder's travel (|y| > 2 x stroke); the model or "
                "this controller's gains do not hold on this actuator, no figure is given"
            )
            continue
        lines.append(f"  {name:12s} {key} = {d[key]:.4g}   {result.effort_key} = {d[result.effort_key]:.4g}")
    emit(args, doc, "\n".join(lines))
    return salvage_exit([log.report])
