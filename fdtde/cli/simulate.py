"""``fdtde simulate``: one closed-loop run to an MCAP log."""

from __future__ import annotations

import argparse
import sys

from fdtde.cli.common import add_estimator_args, emit, estimator, nonneg, positive

NAME = "simulate"
HELP = "simulate one closed-loop run and write an MCAP log"
DESCRIPTION = (
    "Simulate the EHA of eq. (6)-(8) under the chosen controller, sampled at 5 ms with "
    "quantized position and noisy pressures, and write the run (with ground truth) as an "
    "MCAP log that opens in Foxglove and PlotJuggler."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde simulate``."""
    from fdtde.control import CONTROLLERS
    from fdtde.sim.scenarios import SCENARIOS

    p.add_argument(
        "--preset",
        default="paper",
        help="preset name (paper, paper-literal, bench: the bench-grade plant) or TOML path",
    )
    p.add_argument(
        "--scenario",
        default="healthy",
        choices=sorted(SCENARIOS),
        help="healthy, leak-abrupt (alpha 8) or leak-incipient (alpha 0.2); default healthy",
    )
    p.add_argument("--controller", default="ftc", choices=CONTROLLERS, help="default ftc")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML (default: the paper's)")
    p.add_argument("--duration", type=positive(), metavar="S", help="seconds (default 30)")
    p.add_argument(
        "--profile",
        default="sine",
        metavar="NAME",
        help="reference: sine (the paper's, default), multisine, trapezoid (moves with holds), "
        "pick-and-place (seeded random jerk-limited moves) or csv:FILE (columns t [s], y_d [m])",
    )
    p.add_argument("--profile-seed", type=int, default=0, metavar="N", help="seed of a pick-and-place profile")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument(
        "--day",
        type=int,
        default=0,
        metavar="N",
        help="day seed of a bench preset: oil temperature and pressure-sensor biases (default 0)",
    )
    p.add_argument("--ct0", type=nonneg, metavar="X", help="leak size C_t0 [m^3/(s Pa^0.5)] (default 2.5e-8)")
    from fdtde.model.faults import ALL, UNITS

    p.add_argument(
        "--fault",
        action="append",
        choices=ALL,
        metavar="NAME",
        help="a fault (repeatable, each with its --fault-size; --alpha and --fault-time once for all "
        "or once per fault): " + ", ".join(f"{n} [{UNITS[n]}]" for n in ALL),
    )
    p.add_argument("--fault-size", action="append", type=float, metavar="X", help="size of each --fault, in its unit")
    p.add_argument("--alpha", type=positive(), metavar="X", action="append", help="fault evolution rate [1/s]")
    p.add_argument("--fault-time", type=nonneg, metavar="S", action="append", help="fault onset T_m [s] (default 6)")
    p.add_argument(
        "--pressure-noise",
        type=nonneg,
        metavar="PA",
        help="std of the white noise on each chamber pressure [Pa] (default: the preset's)",
    )
    p.add_argument(
        "--position-quantum",
        type=nonneg,
        metavar="M",
        help="position transducer resolution [m], 0 for none (default: the preset's)",
    )
    p.add_argument("-o", "--output", required=True, help="output .mcap file")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_estimator_args(p)


def run(args: argparse.Namespace) -> int:
    """Simulate, write the log, print a summary."""
    from fdtde import api
    from fdtde.io.series import output_format

    output_format(args.output, (".mcap",))
    faults = _faults(args)
    # without --fault, --alpha and --fault-time (given at most once) shape the scenario's leak
    alpha = None if faults or not args.alpha else args.alpha[0]
    onset_s = None if faults or not args.fault_time else args.fault_time[0]
    kw = dict(
        preset=args.preset,
        scenario=args.scenario,
        controller=args.controller,
        gains=args.gains,
        duration_s=args.duration,
        seed=args.seed,
        ct0=args.ct0,
        alpha=alpha,
        onset_s=onset_s,
        estimator=estimator(args),
        faults=faults,
        pressure_noise=args.pressure_noise,
        position_quantum=args.position_quantum,
        profile=args.profile,
        profile_seed=args.profile_seed,
        day=args.day,
    )

    # simulated and written chunk by chunk: a day at 1 kHz in bounded memory, with a progress bar
    # on stderr when it takes a while (more than about a minute of simulated time)
    def bar(total):
        from tqdm import tqdm

        return tqdm(
            total=total,
            unit="sample",
            unit_scale=True,
            file=sys.stderr,
            desc="simulate",
            disable=total < 60_000 or not sys.stderr.isatty(),
        )

    r = api.simulate_to(args.output, progress=bar, **kw)
    e_mm, u_v = r["rms_error_mm"], r["rms_effort_v"]
    md = r["metadata"]
    doc = {
        "output": str(args.output),
        "samples": r["samples"],
        "preset": md["preset"]["name"],
        "scenario": md["scenario"],
        "seed": md["seed"],
        "fault": md["fault"],
        "faults": md["faults"],
        "controller": args.controller,
        "rms_error_mm": e_mm,
        "rms_effort_v": u_v,
    }
    doc["profile"] = md["reference"]["type"]
    emit(
        args,
        doc,
        f"wrote {args.output}: {r['samples']} samples, scenario {md['scenario']}, {doc['profile']} reference, "
        f"RMS error {e_mm:.4f} mm, RMS command {u_v:.3f} V",
    )
    return 0


def _faults(args: argparse.Namespace) -> list:
    """``--fault NAME --fault-size X`` pairs, with ``--alpha``/``--fault-time`` once for all or once each."""
    from fdtde._util.errors import UsageError
    from fdtde.model.faults import FaultSpec

    names, sizes = args.fault or [], args.fault_size or []
    if not names:
        if sizes:
            raise UsageError("--fault-size needs a --fault")
        if len(args.alpha or []) > 1 or len(args.fault_time or []) > 1:
            raise UsageError("--alpha and --fault-time are given once without --fault")
        return []
    if len(sizes) != len(names):
        raise UsageError(f"{len(names)} --fault but {len(sizes)} --fault-size: give one size per fault")

    def per(values, default, what):
        values = values or []
        if len(values) in (0, 1):
            return [values[0] if values else default] * len(names)
        if len(values) != len(names):
            raise UsageError(f"give {what} once for all faults or once per fault ({len(names)})")
        return values

    alphas = per(args.alpha, 8.0, "--alpha")
    onsets = per(args.fault_time, 6.0, "--fault-time")
    return [FaultSpec(n, s, a, t) for n, s, a, t in zip(names, sizes, alphas, onsets)]
