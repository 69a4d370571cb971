"""``fdtde excite``: an identification reference to run on the bench (CSV and MCAP)."""

from __future__ import annotations

import argparse

from fdtde.cli.common import emit, positive

NAME = "excite"
HELP = "write an identification reference within stroke, speed and pressure limits (CSV and MCAP)"
DESCRIPTION = (
    "Write a multisine or a chirp that excites the actuator over a frequency band while staying "
    "inside the travel, speed and load-pressure limits you give (the pressure limit becomes an "
    "acceleration limit through the preset's g_a and g_b). The CSV (t, y_d in SI) runs on the bench "
    "or in `fdtde simulate --profile csv:FILE`; the MCAP opens in Foxglove. Record the bench on it "
    "for `fdtde identify`."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde excite``."""
    p.add_argument("-o", "--output", required=True, help="reference .csv (an .mcap beside it unless --no-mcap)")
    p.add_argument("--kind", choices=["multisine", "chirp"], default="multisine", help="default multisine")
    p.add_argument("--preset", default="paper", help="the bench's preset (default paper)")
    p.add_argument("--duration", type=positive(), default=60.0, metavar="S", help="seconds (default 60)")
    p.add_argument("--travel", type=positive(), default=0.015, metavar="M", help="largest |y_d| [m] (default 0.015)")
    p.add_argument("--speed", type=positive(), default=0.010, metavar="M/S", help="largest speed [m/s] (default 0.010)")
    p.add_argument(
        "--pressure", type=positive(), metavar="PA", help="largest load pressure [Pa] (default 60 %% of supply)"
    )
    p.add_argument("--f-min", type=positive(), default=0.05, metavar="HZ", help="lowest frequency (default 0.05)")
    p.add_argument("--f-max", type=positive(), default=2.0, metavar="HZ", help="highest frequency (default 2)")
    p.add_argument("--no-mcap", action="store_true", help="write the CSV only")
    p.add_argument("--json", action="store_true", help="print limits and peaks as JSON")


def run(args: argparse.Namespace) -> int:
    """Build and write the excitation."""
    from pathlib import Path

    from fdtde.analysis.excite import excitation, write_excitation
    from fdtde.io.series import output_format
    from fdtde.model.presets import load_preset

    output_format(args.output, (".csv",))
    exc = excitation(
        load_preset(args.preset),
        kind=args.kind,
        duration_s=args.duration,
        travel=args.travel,
        speed=args.speed,
        pressure=args.pressure,
        f_min=args.f_min,
        f_max=args.f_max,
    )
    files = write_excitation(exc, args.output, None if args.no_mcap else Path(args.output).with_suffix(".mcap"))
    doc = exc.to_dict() | {"files": files}
    pk = doc["peaks"]
    emit(
        args,
        doc,
        f"wrote {', '.join(files)}: {args.kind} {args.f_min:g}-{args.f_max:g} Hz, {args.duration:g} s; "
        f"peaks {pk['travel_m'] * 1e3:.2f} mm, {pk['speed_m_s'] * 1e3:.2f} mm/s, "
        f"{pk['acceleration_m_s2']:.3f} m/s^2 (limit {exc.limits['acceleration_m_s2']:.3f})",
    )
    return 0
