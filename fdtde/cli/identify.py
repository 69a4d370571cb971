"""``fdtde identify``: plant parameters by least squares from a healthy log."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, read_options, positive, salvage_exit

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
    "output is a preset the other commands accept (--preset FILE). With a pump-controlled base "
    'preset ([plant] kind = "pump", e.g. --preset real-eha), several healthy logs are identified '
    "together, every model term chosen on leave-one-run-out R^2, intervals by jackknife over the runs "
    "(--groups names each log's load level); docs/bench-logs.md."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde identify``."""
    p.add_argument(
        "log",
        nargs="+",
        help="healthy log(s) (.mcap; any format, or a rosbag2 directory, with --map); "
        "one for a valve-controlled preset, several for a pump-controlled one",
    )
    p.add_argument(
        "--groups",
        metavar="G1,G2,...",
        help="pump-controlled: each log's load level (logs of a level share their load terms; default one level)",
    )
    p.add_argument("-o", "--output", required=True, help="preset .toml to write")
    p.add_argument("--preset", help="base preset (friction, supply, sensors); default the log's own, else paper")
    p.add_argument("--window", type=positive(), default=0.5, metavar="S", help="integration window [s] (default 0.5)")
    p.add_argument(
        "--pressure-lag",
        type=float,
        metavar="S",
        help="the pressure sensors' time constant [s], from their datasheet (default the base preset's "
        "[bench] p_lag_s, else 0); held, never fitted: the data trade it against the mass",
    )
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
    from fdtde.identification.output import fit_figure, write_preset
    from fdtde.estimation.residual import model_of
    from fdtde.io.series import output_format

    output_format(args.output, (".toml",))
    from fdtde._util.errors import UsageError
    from fdtde.model.presets import load_preset

    if args.preset is None and args.map:  # a map may name its actuator's preset
        from fdtde.io.foreign.signalmap import load_map

        args.preset = load_map(args.map).default_preset()
    if args.preset and load_preset(args.preset).plant.pump:
        return _run_pump(args)
    if len(args.log) != 1:
        raise UsageError(
            "a valve-controlled preset is identified from one log; several logs go with a pump-controlled "
            'base preset (--preset real-eha, or one with [plant] kind = "pump")'
        )
    args.log = args.log[0]
    figure = args.figure or str(Path(args.output).with_suffix(".png"))
    output_format(figure, (".png",))
    log = read_options(args, args.preset).chunks(args.log, extra=False)
    from fdtde._util.errors import IdentificationError

    result = api.identify(log, preset=args.preset, window_s=args.window, pressure_lag_s=args.pressure_lag)
    from fdtde.identification.identify import Identification

    assert isinstance(result, Identification)  # a valve preset's (a pump's went to _run_pump)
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
    st = result.settings.get("stretch")
    if st:
        lines.append(
            f"  identified on t = {st['t0_s']:.0f}-{st['t1_s']:.0f} s of a {st['log_s'] / 3600:.3g} h log "
            f"({st['chosen_by']}; docs/bench-logs.md)"
        )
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
    chosen = {k: v for k, v in result.terms.items() if k != "pressure_lag_s"}
    lines.append(
        "  terms beyond eq. (6), chosen on held-out windows: "
        + (", ".join(f"{k} = {v}" for k, v in chosen.items()) or "none")
    )
    lines.append(
        f"  pressure sensors' lag {result.terms.get('pressure_lag_s', 0.0) * 1e3:g} ms, given (--pressure-lag)"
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


def _run_pump(args: argparse.Namespace) -> int:
    """Identify a pump-controlled EHA from several logs and write its preset."""
    from pathlib import Path

    from fdtde import api
    from fdtde._util.atomic import write_text_atomic
    from fdtde._util.errors import IdentificationError, UsageError
    from fdtde.identification.output import preset_toml, pump_preset
    from fdtde.model.presets import load_preset

    base = load_preset(args.preset)
    groups = args.groups.split(",") if args.groups else ["1"] * len(args.log)
    if len(groups) != len(args.log):
        raise UsageError(f"--groups names {len(groups)} load level(s) for {len(args.log)} log(s)")
    result = api.identify(args.log, preset=base, groups=groups, window_s=args.window, read=read_options(args))
    from fdtde.identification.pump import PumpIdentification

    assert isinstance(result, PumpIdentification)  # the base preset is a pump's
    runs = args.log
    if result.refused and not args.force:
        raise IdentificationError(
            f"identification refused: {result.refused[0]}; nothing written (--force writes it anyway, marked)",
            path=args.log[0],
        )
    preset = pump_preset(
        result,
        base,
        name=Path(args.output).stem,
        description=f"identified by fdtde identify from {len(runs)} logs over {base.name!r}",
        source=str(args.output),
    )
    marked = "REFUSED identification written because of --force: " + "; ".join(result.refused) if result.refused else ""
    write_text_atomic(args.output, preset_toml(preset, marked))
    e, ci = result.estimates, result.ci95
    lines = [f"wrote {args.output} (base {base.name}, {len(runs)} logs, input {result.input})"]
    for k in ("h_a", "h_c", "h_b", "q", "b_A", "c_A", "m_A"):
        if k in e:
            lines.append(f"  {k:4s} = {e[k]:.6g}  95% [{ci[k][0]:.6g}, {ci[k][1]:.6g}] (jackknife over runs)")
    lines.append(
        f"  area ratio {e['area_ratio']:.2f}, delay {e['delay_s'] * 1e3:.0f} ms, load from {e['load_y'] * 1e3:.0f} mm"
    )
    lines.append(
        f"  median leave-one-run-out R^2: hydraulics {result.held_out_r2['hydraulics']:.3f}, "
        f"mechanics {result.held_out_r2['mechanics']:.3f}; the calibrate figure of each run for the model "
        f"fitted without it: median {result.held_out_r2['model_fit']:.3f}"
    )
    lines += [f"  not identified: {n}" for n in result.not_identified]
    lines += [f"  REFUSED (written because of --force): {r}" for r in result.refused]
    emit(args, result.to_dict() | {"output": args.output}, "\n".join(lines))
    return 0
