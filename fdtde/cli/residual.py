"""``fdtde residual``: ψ and δ̂ of a log to CSV, Parquet or MCAP."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_estimator_args, add_input_args, emit, estimator, read_options, salvage_exit

NAME = "residual"
HELP = "write psi and the TDE residual of a log (CSV, Parquet or MCAP)"
DESCRIPTION = (
    "Reconstruct psi = [y, y', y''] with the SOED and compute the TDE residual delta_hat "
    "(eq. 20-22) of a log, offline; write columns t, psi1, psi2, psi3, delta_hat (SI units). "
    "The format follows the output's extension: .csv, .parquet, or .mcap (the log's own "
    "signals with the residual beside them, for Foxglove and PlotJuggler)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde residual``."""
    p.add_argument("log", help="input log (.mcap; any format, or a rosbag2 directory, with --map)")
    p.add_argument("-o", "--output", required=True, help="output .csv, .parquet or .mcap file")
    p.add_argument("--preset", help="model for the residual (default: the log's own, else paper)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_estimator_args(p)
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Compute the residual and write it."""
    from fdtde import api
    from fdtde.io.series import output_format

    output_format(args.output)
    # read, computed and written chunk by chunk: memory does not grow with the log
    log = read_options(args, args.preset).chunks(args.log)
    # a log read through a map carries the preset it was read with
    doc = api.write_residual(
        log, args.output, preset=args.preset if args.map is None else None, estimator=estimator(args)
    )
    doc["input"] = str(args.log)
    emit(
        args,
        doc,
        f"wrote {args.output} ({doc['format']}): {doc['samples']} samples, max |delta_hat| "
        f"{doc['max_abs_delta_hat']:.3f} m/s^3",
    )
    return salvage_exit([log.report])
