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
    p.add_argument(
        "--separate",
        metavar="A,B",
        help="instead of an identification reference, the experiment that best separates two faults the "
        "bank called indistinguishable (e.g. internal-leakage,valve-gain-loss), checked in simulation on "
        "the preset; refused (exit 11) when none separates them (docs/diagnosis.md)",
    )
    p.add_argument(
        "--sizes", metavar="SA,SB", help="with --separate: the two faults' sizes (those `fdtde diagnose` fitted)"
    )
    p.add_argument(
        "--force", action="store_true", help="with --separate: write the best candidate even if it does not separate"
    )
    p.add_argument("--no-mcap", action="store_true", help="write the CSV only")
    p.add_argument("--json", action="store_true", help="print limits and peaks as JSON")


def run(args: argparse.Namespace) -> int:
    """Build and write the excitation."""
    from pathlib import Path

    from fdtde import api
    from fdtde.experiments.excite import write_excitation
    from fdtde.io.series import output_format

    output_format(args.output, (".csv",))
    if args.separate:
        return _separate(args)
    exc = api.excitation(
        args.preset,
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


def _separate(args: argparse.Namespace) -> int:
    """``--separate A,B``: design, check on the model, write or refuse."""
    import sys
    from pathlib import Path

    from fdtde._util.errors import SeparationError, UsageError
    from fdtde import api
    from fdtde.experiments.excite import write_excitation

    pair = tuple(s.strip() for s in args.separate.split(","))
    if len(pair) != 2:
        raise UsageError("--separate takes two faults, comma-separated")
    sizes = None
    if args.sizes:
        try:
            sizes = tuple(float(s) for s in args.sizes.split(","))
        except ValueError:
            raise UsageError(f"--sizes takes two numbers, got {args.sizes!r}") from None
        if len(sizes) != 2:
            raise UsageError("--sizes takes two numbers, comma-separated")
    say = None if args.json else (lambda m: print(f"[excite] {m}", file=sys.stderr, flush=True))
    d = api.design_separation(
        args.preset,
        (pair[0], pair[1]),
        sizes=None if sizes is None else (sizes[0], sizes[1]),
        travel=args.travel,
        speed=args.speed,
        pressure=args.pressure,
        progress=say,
    )
    worst = d.margins[d.family]["worst"]
    verdict = (
        f"{d.family} separates {pair[0]} from {pair[1]} on {d.excitation.settings['preset']}'s model: the true "
        f"hypothesis leads by at least {worst:.1%} of its score (the bank needs {d.required:.1%})"
        if d.separates
        else f"no experiment within the limits separates {pair[0]} from {pair[1]} on "
        f"{d.excitation.settings['preset']}'s model: best {d.family}, worst case {worst:+.1%} of the true "
        f"hypothesis' score (the bank needs +{d.required:.1%})"
    )
    if not d.separates and not args.force:
        raise SeparationError(f"{verdict}; nothing written (--force writes the best anyway)")
    files = write_excitation(
        d.excitation, args.output, None if args.no_mcap else Path(args.output).with_suffix(".mcap")
    )
    emit(
        args,
        d.to_dict() | {"files": files},
        f"wrote {', '.join(files)}: {d.excitation.time[-1]:.1f} s; {verdict}"
        + ("" if d.separates else " (written with --force: it does not separate them)")
        + ". Record the bench on it, then: fdtde diagnose LOG --calibration CAL --separation RECORDED_LOG",
    )
    return 0
