"""The ``fdtde`` command: subcommands over simulation, logs, calibration and detection.

Errors meant for users (:class:`fdtde.errors.FdtdeError`) print one line,
``fdtde: error: <file>: <what is wrong>``, and exit with the error's code:
2 usage, 3 bad input, 4 calibration refused, 1 other. No traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Sequence

from fdtde import __version__
from fdtde.errors import FdtdeError, UsageError

EPILOG_EXIT = ("exit codes: 0 success, 1 error, 2 usage error, 3 bad input file, "
               "4 calibration refused, 5 sweep finished with failed chunks, 6 salvaged with data lost, "
               "130 interrupted")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``fdtde: error: ...``), exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _positive(kind: type = float):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
        return v
    return parse


def _nonneg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def _estimator_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("residual estimator (default: the log's own settings)")
    g.add_argument("--lipschitz", type=_positive(), metavar="L",
                   help="SOED Lipschitz constant, a bound on the jerk |y'''| [m/s^3] (default 1)")
    g.add_argument("--discretization", choices=["implicit", "euler"],
                   help="SOED discretization (default implicit)")
    g.add_argument("--psi3", choices=["fused", "model", "soed"],
                   help="acceleration psi3: pressure model corrected at low frequency by the SOED "
                        "(fused, default), pressure model only (model), or SOED only (soed)")


def _input_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("reading logs of other tools")
    g.add_argument("--map", metavar="FILE",
                   help="signal map (TOML) for an MCAP, CSV, MAT or TDMS log not written by fdtde")
    g.add_argument("--repair", action="store_true",
                   help="drop repeated, backward and NaN samples and bridge gaps up to 0.05 s (counted)")
    g.add_argument("--salvage", action="store_true",
                   help="recover the complete chunks of a cut-short MCAP file (exit code 6 when data was lost)")


def _load_options(args: argparse.Namespace) -> dict:
    return {"map_file": args.map, "repair": args.repair, "salvage": args.salvage}


def _salvage_exit(reports) -> int:
    lossy = [r for r in reports if r.lossy]
    for r in lossy:
        s = r.salvage
        lost = s.get("lost_s", s.get("lost_s_at_least"))
        print(f"fdtde: warning: {r.path}: salvaged, recovered until t = {s.get('recovered_until_s', 0):.3f} s"
              + (f", {lost:.3f} s lost" if lost is not None else "")
              + (f", corrupt chunk(s) at byte {s['corrupt_chunks_at_byte']}" if "corrupt_chunks_at_byte" in s else ""),
              file=sys.stderr)
    return 6 if lossy else 0


def _estimator(args: argparse.Namespace):
    if args.lipschitz is None and args.discretization is None and args.psi3 is None:
        return None
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.soed import Soed
    return ResidualEstimator(soed=Soed(lipschitz=args.lipschitz or 1.0,
                                       discretization=args.discretization or "implicit"),
                             psi3=args.psi3 or "fused")


def _emit(args: argparse.Namespace, result: dict[str, Any], text: str) -> None:
    if getattr(args, "json", False):
        print(json.dumps(result, indent=2, allow_nan=False))
    else:
        print(text)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``fdtde simulate``: one closed-loop run to an MCAP log."""
    from fdtde.commands import simulate_to_file
    r = simulate_to_file(preset=args.preset, scenario=args.scenario, out=args.output,
                         controller=args.controller, duration=args.duration, seed=args.seed,
                         ct0=args.ct0, alpha=args.alpha, fault_time=args.fault_time,
                         estimator=_estimator(args), pressure_noise=args.pressure_noise,
                         position_quantum=args.position_quantum, gains=args.gains)
    _emit(args, r, f"wrote {r['output']}: {r['samples']} samples, scenario {r['scenario']}, "
                   f"RMS error {r['rms_error_mm']:.4f} mm, RMS command {r['rms_effort_v']:.3f} V")
    return 0


def cmd_residual(args: argparse.Namespace) -> int:
    """``fdtde residual``: ψ and δ̂ of a log to CSV."""
    from fdtde.commands import residual_to_csv
    reports: list = []
    r = residual_to_csv(args.log, args.output, preset=args.preset, estimator=_estimator(args),
                        load=_load_options(args), reports=reports)
    _emit(args, r, f"wrote {r['output']}: {r['samples']} samples, max |delta_hat| "
                   f"{r['max_abs_delta_hat']:.3f} m/s^3")
    return _salvage_exit(reports)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``fdtde calibrate``: μ from healthy logs."""
    from fdtde.commands import calibrate_files, check_inputs_exist
    from fdtde.detect.calibration import CalibrationSettings
    check_inputs_exist(args.logs)
    method = args.method or ("pot" if args.target_far_per_hour is not None else "max-margin")
    if method != "pot" and args.target_far_per_hour is not None:
        raise UsageError("--target-far-per-hour goes with --method pot (or no --method)")
    window = args.window if args.window is not None else (5.0 if method == "pot" else 1.0)
    settings = CalibrationSettings(method=method,
                                   margin=args.margin if args.margin is not None else
                                   (1.2 if method == "max-margin" else 1.0),
                                   settle_s=args.settle, quantile=args.quantile, window_s=window,
                                   target_far_per_hour=args.target_far_per_hour or 0.01)
    reports: list = []
    cal = calibrate_files(args.logs, args.output, settings=settings, preset=args.preset,
                          estimator=_estimator(args), detector=args.detector,
                          load=_load_options(args), reports=reports)
    d = cal.to_dict()
    _emit(args, d, f"wrote {args.output}: mu = {cal.mu:.4g} ({args.detector}, {cal.method}, "
                   f"{cal.healthy['runs']} healthy run(s), {cal.healthy['duration_s']:.0f} s)")
    return _salvage_exit(reports)


def cmd_detect(args: argparse.Namespace) -> int:
    """``fdtde detect``: alarms of a log against a calibration."""
    from fdtde.commands import detect_file
    reports: list = []
    r = detect_file(args.log, args.calibration, load=_load_options(args), reports=reports)
    if r["alarm"]:
        text = (f"{args.log}: ALARM, {r['alarms']} event(s), first at {r['first_alarm_s']:.3f} s"
                + (f", detection delay {r['detection_delay_s']:.3f} s"
                   if r["detection_delay_s"] is not None else ""))
    else:
        text = (f"{args.log}: no alarm (peak statistic = {r['peak_over_mu']:.2f} mu"
                f"{' after the fault onset' if r['fault'] else ''})")
    _emit(args, r, text)
    return _salvage_exit(reports)


def cmd_demo(args: argparse.Namespace) -> int:
    """``fdtde demo``: the whole chain on built-in defaults."""
    from fdtde.demo import run_demo
    quiet = args.json
    summary = run_demo(args.output, progress=None if quiet else (lambda m: print(f"[demo] {m}")))
    if quiet:
        print(json.dumps(summary, indent=2))
    else:
        for name, r in summary["results"].items():
            delay = r["detection_delay_s"]
            print(f"  {name:12s} alarm={'yes' if r['alarm'] else 'no ':3s} "
                  f"first={r['first_alarm_s'] if r['first_alarm_s'] is None else round(r['first_alarm_s'], 3)} "
                  f"delay={delay if delay is None else round(delay, 3)} "
                  f"peak/mu={r['peak_over_mu']:.2f}")
        for name, r in summary["leakage"]["results"].items():
            print(f"  {name:12s} leakage detector: alarm={'yes' if r['alarm'] else 'no '} "
                  f"delay={r['detection_delay_s'] if r['detection_delay_s'] is None else round(r['detection_delay_s'], 3)} "
                  f"C_t estimate={r['ct_hat']:.3g}")
        print(f"see {args.output}/summary.md")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """``fdtde compare``: the paper's performance indices per controller."""
    from fdtde.compare import compare, healthy_threshold, scenario_name, write_figures
    from fdtde.control import load_gains, parse_controller_list
    from fdtde.io.atomic import write_text_atomic
    from fdtde.model.params import load_preset

    scenario_name(args.scenario)
    names = parse_controller_list(args.controllers)
    gains = load_gains(args.gains) if args.gains else None
    preset = load_preset(args.preset)
    cmp = compare(preset, int(args.scenario), names, seeds=args.seeds, gains=gains,
                  gains_source=args.gains or "defaults", keep_traces=bool(args.output))
    result = cmp.to_dict()
    if args.output:
        result["figures"] = write_figures(cmp, args.output, mu=healthy_threshold(preset))
        write_text_atomic(f"{args.output}/results.json", json.dumps(result, indent=2) + "\n")
    lines = [f"scenario {cmp.scenario}, preset {cmp.preset}, {args.seeds} seed(s)",
             f"{'controller':12s} {'index 1 [mm]':>14s} {'index 2 [V]':>12s} {'paper 1':>9s} {'paper 2':>9s}"]
    for name, d in result["controllers"].items():
        lines.append(f"{name:12s} {d['rms_error_mm']:14.4f} {d['rms_effort_v']:12.4f} "
                     f"{d.get('paper_rms_error_mm', float('nan')):9.4f} "
                     f"{d.get('paper_rms_effort_v', float('nan')):9.4f}")
    _emit(args, result, "\n".join(lines))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``fdtde reproduce``: the reproduction report of the paper's Section IV."""
    from fdtde.reproduce import run_reproduction
    r = run_reproduction(args.output, seeds=args.seeds,
                         progress=None if args.json else (lambda m: print(f"[reproduce] {m}")))
    if args.json:
        print(json.dumps(r, indent=2, default=float))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """``fdtde sweep``: detection delay and false alarms over α × C_t0."""
    from pathlib import Path

    from fdtde.control import load_gains, parse_controller_list
    from fdtde.detect import parse_detector_list
    from fdtde.io.atomic import write_text_atomic
    from fdtde.model.params import load_preset
    from fdtde.sweep.grid import parse_values
    from fdtde.sweep.output import (check_output_path, heatmaps, markdown_report, tradeoff_figure,
                                    write_tables)
    from fdtde.sweep.runner import Executor, SweepConfig, run_sweep

    cfg = SweepConfig(alphas=parse_values(args.alpha, "alpha"), ct0s=parse_values(args.ct0, "ct0"),
                      seeds=args.seeds, controllers=parse_controller_list(args.controllers),
                      detectors=parse_detector_list(args.detectors), healthy_hours=args.healthy_hours,
                      target_far_per_hour=args.target_far_per_hour, nuisance=not args.no_nuisance,
                      mismatch=args.mismatch, preset=args.preset,
                      gains=load_gains(args.gains) if args.gains else None)
    load_preset(cfg.preset)
    if args.output:
        check_output_path(args.output)
    state = args.state or (f"{args.output}.state" if args.output else None)
    progress = None
    if not args.quiet:
        from tqdm import tqdm
        progress = lambda total, label: tqdm(total=total, desc=label, unit="chunk", file=sys.stderr)  # noqa: E731
    ex = Executor(workers=args.workers, scheduler=args.scheduler, state_dir=state, progress=progress)
    try:
        result = run_sweep(cfg, ex)
    finally:
        ex.close()
    doc = result.to_dict()
    if args.output:
        doc["tables"] = write_tables(result, args.output)
    if args.figures:
        Path(args.figures).mkdir(parents=True, exist_ok=True)
        doc["figures"] = heatmaps(result, args.figures) + [tradeoff_figure(result, args.figures)]
        write_text_atomic(Path(args.figures) / "sweep.json", json.dumps(doc, indent=2, default=float) + "\n")
        command = "fdtde sweep " + " ".join(a for a in sys.argv[2:] if a not in ("--json", "-q", "--quiet"))
        write_text_atomic(Path(args.figures) / "README.md", markdown_report(result, command))
    lines = [f"{len(result.cells)} cells, {cfg.seeds} seeds each; thresholds for "
             f"{cfg.target_far_per_hour:g} false alarms per healthy hour"]
    for h in result.healthy:
        lines.append(f"  {h['controller']}/{h['detector']:9s} healthy {h['hours']:.1f} h: "
                     f"{h['false_alarms']} false alarms ({h['far_per_hour']:.3g}/h)")
    for f in result.failures:
        lines.append(f"  FAILED chunk {f}")
    _emit(args, doc, "\n".join(lines))
    return 5 if result.failures else 0


def cmd_identify(args: argparse.Namespace) -> int:
    """``fdtde identify``: plant parameters by least squares from a healthy log."""
    from pathlib import Path

    from fdtde.identify import fit_figure, identify, write_preset
    from fdtde.io.load import load_log
    from fdtde.residual import model_of

    run, report = load_log(args.log, map_file=args.map, preset=args.preset, repair=args.repair,
                           salvage=args.salvage)
    if run.healthy is False:
        raise UsageError(f"{args.log}: its metadata says the run is faulty; identify on a healthy log")
    base = model_of(run, args.preset)
    result = identify(run, base, window_s=args.window)
    write_preset(result, base, args.output, str(args.log))
    figure = args.figure or str(Path(args.output).with_suffix(".png"))
    fit_figure(result, figure)
    doc = {k: v for k, v in result.items() if k != "fit"} | {"output": args.output, "figure": figure}
    lines = [f"wrote {args.output} (base {base.name}) and {figure}"]
    for k, v in result["estimates"].items():
        lo, hi = result["ci95"][k]
        fixed = " (held: not identifiable)" if k in result.get("fixed", {}) else ""
        lines.append(f"  {k:4s} = {v:.6g}  95% [{lo:.6g}, {hi:.6g}]{fixed}")
    lines.append(f"  fit R^2: mechanics {result['r2']['mechanics']:.5f}, hydraulics {result['r2']['hydraulics']:.5f}")
    _emit(args, doc, "\n".join(lines))
    return _salvage_exit([report])


def cmd_replay(args: argparse.Namespace) -> int:
    """``fdtde replay``: a log through alternative controllers (shadow or twin)."""
    from pathlib import Path

    from fdtde.control import load_gains, parse_controller_list
    from fdtde.io.atomic import write_text_atomic
    from fdtde.io.load import load_log
    from fdtde.replay import replay, replay_figure

    names = parse_controller_list(args.controllers)
    gains = load_gains(args.gains) if args.gains else None
    run, report = load_log(args.log, map_file=args.map, preset=args.preset, repair=args.repair,
                           salvage=args.salvage)
    result = replay(run, names, args.mode, preset=args.preset if args.map is None else None,
                    gains=gains, path=str(args.log))
    doc = {k: v for k, v in result.items() if k != "traces"}
    if args.output:
        Path(args.output).mkdir(parents=True, exist_ok=True)
        replay_figure(run, result, Path(args.output) / f"replay_{args.mode}.png")
        write_text_atomic(Path(args.output) / f"replay_{args.mode}.json", json.dumps(doc, indent=2) + "\n")
    key = "rms_command_diff_v" if args.mode == "shadow" else "rms_error_mm"
    lines = [f"{args.log}: {args.mode} replay on model {result['model']}"]
    for name, d in result["controllers"].items():
        lines.append(f"  {name:12s} {key} = {d[key]:.4g}   rms_effort_v = {d['rms_effort_v']:.4g}")
    _emit(args, doc, "\n".join(lines))
    return _salvage_exit([report])


def cmd_report(args: argparse.Namespace) -> int:
    """``fdtde report``: one self-contained report folder from result JSON files."""
    import tempfile
    from pathlib import Path

    from fdtde.report.html import write_report
    from fdtde.report.inputs import BUILDERS, load_results

    groups = load_results(args.results)
    with tempfile.TemporaryDirectory() as figdir:
        sections = [BUILDERS[k](items, Path(figdir)) for k, items in groups.items()]
        out = write_report(args.output, args.title, sections, figures_dir=figdir,
                           intro=f"{len(args.results)} result file(s): "
                                 + ", ".join(Path(p).name for p in args.results))
    doc = {"output": str(out), "sections": [s.title for s in sections]}
    _emit(args, doc, f"wrote {out}/index.html ({', '.join(doc['sections'])})")
    return 0


def cmd_nightly(args: argparse.Namespace) -> int:
    """``fdtde nightly``: the scheduled pipeline (see fdtde.nightly)."""
    import os

    from fdtde.nightly import EXIT_LOCKED, Locked, run_nightly
    crash = os.environ.get("FDTDE_NIGHTLY_CRASH_AFTER")  # tests only: kill after N logs
    try:
        code = run_nightly(args.config, night=args.date, crash_after=int(crash) if crash else None)
    except Locked as exc:
        print(f"fdtde: another nightly run is in progress (lock {exc}); exiting", file=sys.stderr)
        return EXIT_LOCKED
    if args.verbose:
        print({0: "new logs processed", 7: "nothing new", 8: "some logs rejected"}.get(code, str(code)))
    return code


def cmd_samples(args: argparse.Namespace) -> int:
    """``fdtde samples``: list or copy the shipped sample logs."""
    import shutil
    from pathlib import Path

    from fdtde.datasets import sample_logs
    logs = sample_logs()
    copied = {}
    if args.copy:
        dest = Path(args.copy)
        dest.mkdir(parents=True, exist_ok=True)
        for name, src in logs.items():
            copied[name] = str(shutil.copyfile(src, dest / src.name))
    result = {"samples": {k: str(v) for k, v in logs.items()}, "copied": copied}
    lines = [f"{k:12s} {v}" for k, v in (copied or result["samples"]).items()]
    _emit(args, result, "\n".join(lines))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``fdtde`` command."""
    from fdtde.control import CONTROLLERS
    from fdtde.sim.scenarios import SCENARIOS

    top = _Parser(
        prog="fdtde",
        description="Fault diagnosis of electro-hydraulic actuators from recorded or simulated logs: "
                    "SOED differentiation, TDE residuals, threshold calibration, leak detection.",
        epilog=EXTRA_HELP + "\n" + EPILOG_EXIT, formatter_class=argparse.RawDescriptionHelpFormatter)
    top.add_argument("--version", action="version", version=f"fdtde {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def add(name: str, help_: str, desc: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help_, description=desc, epilog=EPILOG_EXIT,
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    p = add("demo", "simulate, calibrate, detect and report on built-in defaults",
            "Simulate healthy and faulty closed-loop runs of the paper's EHA, write them as MCAP "
            "logs, calibrate mu on two healthy runs, detect on an unseen healthy run and on two "
            "abrupt leaks (2x and 1x the paper's C_t0), and write a figure like the paper's Fig. 3 "
            "and a Markdown summary.")
    p.add_argument("-o", "--output", default="reports/demo", help="output folder (default reports/demo)")
    p.add_argument("--json", action="store_true", help="print the results as JSON, no progress lines")
    p.set_defaults(func=cmd_demo)

    p = add("samples", "list (or copy) the sample logs shipped with fdtde",
            "The sample logs: two healthy 30 s runs (healthy-1, healthy-2) and an abrupt leak of "
            "C_t0 = 5e-8 at 6 s (leak-5e-8), paper preset, FTC, with ground truth.")
    p.add_argument("--copy", metavar="DIR", help="copy them into DIR")
    p.add_argument("--json", action="store_true", help="print paths as JSON")
    p.set_defaults(func=cmd_samples)

    p = add("simulate", "simulate one closed-loop run and write an MCAP log",
            "Simulate the EHA of eq. (6)-(8) under the chosen controller, sampled at 5 ms with "
            "quantized position and noisy pressures, and write the run (with ground truth) as an "
            "MCAP log that opens in Foxglove and PlotJuggler.")
    p.add_argument("--preset", default="paper", help="preset name (paper, paper-literal) or TOML path")
    p.add_argument("--scenario", default="healthy", choices=sorted(SCENARIOS),
                   help="healthy, leak-abrupt (alpha 8) or leak-incipient (alpha 0.2); default healthy")
    p.add_argument("--controller", default="ftc", choices=CONTROLLERS, help="default ftc")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML (default: the paper's)")
    p.add_argument("--duration", type=_positive(), metavar="S", help="seconds (default 30)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--ct0", type=_nonneg, metavar="X", help="leak size C_t0 [m^3/(s Pa^0.5)] (default 2.5e-8)")
    p.add_argument("--alpha", type=_positive(), metavar="X", help="fault evolution rate [1/s]")
    p.add_argument("--fault-time", type=_nonneg, metavar="S", help="fault onset T_m [s] (default 6)")
    p.add_argument("--pressure-noise", type=_nonneg, metavar="PA",
                   help="std of the white noise on each chamber pressure [Pa] (default: the preset's)")
    p.add_argument("--position-quantum", type=_nonneg, metavar="M",
                   help="position transducer resolution [m], 0 for none (default: the preset's)")
    p.add_argument("-o", "--output", required=True, help="output .mcap file")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _estimator_args(p)
    p.set_defaults(func=cmd_simulate)

    p = add("compare", "performance indices of controllers on the paper's scenarios (Table 2)",
            "Simulate each controller on scenario 1 (disturbances, no fault) or 2 (plus the abrupt "
            "leak C_t0 = 2.5e-8 at 6 s) and print index 1 (RMS tracking error, mm) and index 2 "
            "(RMS command, V) of eq. (39), with the paper's Table 2 beside them. With -o, also "
            "figures like Figs. 3-5 and 11 and results.json. Controllers: pid, bctde, bctde-notde, "
            "ftc, ftc-notde, ftc-fixed.")
    p.add_argument("--preset", default="paper", help="preset name or TOML path (default paper)")
    p.add_argument("--scenario", default="1", help="1 or 2 (default 1)")
    p.add_argument("--controllers", default="pid,bctde,ftc", help="comma-separated (default pid,bctde,ftc)")
    p.add_argument("--seeds", type=_positive(int), default=1, metavar="N",
                   help="noise seeds; mean and spread are reported (default 1)")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML (default: the paper's)")
    p.add_argument("-o", "--output", metavar="DIR", help="write figures and results.json here")
    p.add_argument("--json", action="store_true", help='print {"scenario": ..., "controllers": {...}}')
    p.set_defaults(func=cmd_compare)

    p = add("reproduce", "regenerate the reproduction report of the paper's simulations",
            "Run both scenarios with every controller and ablation, the measurements that explain "
            "each difference from the paper's Table 2 (derivative source, sensors, PID gain units, "
            "sampling, Table 1 as printed) and a robustness table (parameter mismatch, pressure "
            "noise); write README.md, figures and CSV tables.")
    p.add_argument("-o", "--output", default="reports/reproduction",
                   help="output folder (default reports/reproduction)")
    p.add_argument("--seeds", type=_positive(int), default=20, metavar="N", help="seeds per cell (default 20)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=cmd_reproduce)

    p = add("sweep", "detection delay and false-alarm rate over fault rate alpha x size C_t0",
            "Sweep the fault evolution rate alpha and the leakage coefficient C_t0: for each "
            "(controller, detector, alpha, C_t0) cell, simulate --seeds faulty runs and report "
            "runs, detections, miss rate, median and 95th-percentile delay (misses right-censored); "
            "calibrate every detector on --healthy-hours of healthy runs to --target-far-per-hour "
            "and measure false alarms on as many held-out healthy hours. Healthy and faulty runs "
            "get nuisance variation (+-10 %% plant parameters, a load step, noise) unless "
            "--no-nuisance. Runs on all local cores, or on a Dask cluster with --scheduler. "
            "Finished chunks are kept in the state folder and skipped when rerun. Values: a list "
            "(1,2,4), lin:start:stop:num or log:start:stop:num. Exit code 5: some chunks failed "
            "(listed), the rest completed.")
    p.add_argument("--alpha", required=True, help="fault evolution rates [1/s], e.g. log:0.5:16:6")
    p.add_argument("--ct0", required=True, help="leak sizes [m^3/(s Pa^0.5)], e.g. log:5e-9:5e-8:6")
    p.add_argument("--seeds", type=int, default=10, help="faulty runs per cell (default 10)")
    p.add_argument("--controllers", default="ftc", help="comma-separated (default ftc)")
    p.add_argument("--detectors", default="threshold,cusum,leakage", help="default threshold,cusum,leakage")
    p.add_argument("--healthy-hours", type=_positive(), default=1.0, metavar="H",
                   help="healthy hours per controller, for calibration and again for measuring false alarms (default 1)")
    p.add_argument("--target-far-per-hour", type=_positive(), default=0.01, metavar="X",
                   help="false-alarm rate the thresholds are calibrated for (default 0.01: one per 100 h)")
    p.add_argument("--no-nuisance", action="store_true", help="no parameter spread or load steps")
    p.add_argument("--mismatch", action="store_true",
                   help="with nuisance: controllers keep the nominal model instead of each run's own")
    p.add_argument("--preset", default="paper", help="preset (default paper)")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML")
    p.add_argument("--workers", type=_positive(int), help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run chunks on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--state", metavar="DIR", help="folder of finished chunks (default <output>.state)")
    p.add_argument("-o", "--output", metavar="FILE", help="results .csv or .parquet (cells; .healthy and .tradeoff beside)")
    p.add_argument("--figures", metavar="DIR", help="write heatmaps, the trade-off curve and sweep.json here")
    p.add_argument("--json", action="store_true", help='print {"cells": [...], "healthy": [...], ...}')
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = add("identify", "identify g_a, g_b, h_a, h_b, h_c from a healthy log and write a preset",
            "Least squares on eq. (6) in integral form over short windows (no measured signal is "
            "differentiated), with 95 % intervals and a fit figure. Friction (k_f, f_c) and the "
            "supply pressure come from the base preset (--preset, default the log's own or paper); "
            "h_c cannot be told from the data at these speeds and is held at the base value. The "
            "output is a preset the other commands accept (--preset FILE).")
    p.add_argument("log", help="healthy log (.mcap, or any format with --map)")
    p.add_argument("-o", "--output", required=True, help="preset .toml to write")
    p.add_argument("--preset", help="base preset (friction, supply, sensors); default the log's own, else paper")
    p.add_argument("--window", type=_positive(), default=0.5, metavar="S", help="integration window [s] (default 0.5)")
    p.add_argument("--figure", metavar="PNG", help="fit figure (default: beside the output)")
    p.add_argument("--json", action="store_true", help="print estimates, intervals and R^2 as JSON")
    _input_args(p)
    p.set_defaults(func=cmd_identify)

    p = add("replay", "replay a log through alternative controllers (shadow or twin)",
            "shadow: feed each controller the recorded measurements and reference and compare its "
            "commands with the logged command (the controller that made a simulated log reproduces "
            "it exactly). twin: close each controller's loop on the model (--preset, e.g. one from "
            "`fdtde identify`, else the log's own) driven by the log's reference and by the part of "
            "the TDE-reconstructed lumped disturbance the model lacks (a leak in the log reaches "
            "the twin); Table-2 indices per controller.")
    p.add_argument("log", help="log (.mcap, or any format with --map)")
    p.add_argument("--controllers", default="pid,bctde,ftc", help="comma-separated (default pid,bctde,ftc)")
    p.add_argument("--mode", choices=["shadow", "twin"], default="shadow", help="default shadow")
    p.add_argument("--preset", help="model (default: the log's own, else paper)")
    p.add_argument("--gains", metavar="FILE", help="controller gains TOML")
    p.add_argument("-o", "--output", metavar="DIR", help="write the figure and the JSON here")
    p.add_argument("--json", action="store_true",
                   help='print {"mode": ..., "controllers": {"ftc": {"rms_effort_v": ..., ...}}}')
    _input_args(p)
    p.set_defaults(func=cmd_replay)

    p = add("report", "an offline HTML + Markdown report from results of detect, compare, sweep, replay",
            "Collect the JSON results of `fdtde detect --json`, `compare --json`, `sweep --json` and "
            "`replay --json` (saved to files) into one self-contained folder: index.html (no scripts, "
            "fonts or CDNs), summary.md, PNG figures with units and captions, CSV tables.")
    p.add_argument("results", nargs="+", help="result .json files")
    p.add_argument("-o", "--output", default="reports/report", help="output folder (default reports/report)")
    p.add_argument("--title", default="fdtde report", help="report title")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=cmd_report)

    p = add("nightly", "the scheduled pipeline: new inbox logs -> history, night report, trend page",
            "Process the logs in the inbox that the history does not know, record them (one transaction "
            "per log), write reports/<date>/ and the trend page. Quiet; logs to <reports>/nightly.log. "
            "Idempotent, crash-safe, one run at a time. Exit codes: 0 new logs processed, 7 nothing new, "
            "8 some logs rejected (moved to <inbox>/rejected/), 9 another run holds the lock, 1 failure.")
    p.add_argument("--config", required=True, help="nightly.toml (see pipelines/nightly.toml)")
    p.add_argument("--date", help="night to file the logs under (default today, YYYY-MM-DD)")
    p.add_argument("-v", "--verbose", action="store_true", help="say what happened")
    p.set_defaults(func=cmd_nightly)

    p = add("residual", "write psi and the TDE residual of a log as CSV",
            "Reconstruct psi = [y, y', y''] with the SOED and compute the TDE residual delta_hat "
            "(eq. 20-22) of a log, offline; write columns t, psi1, psi2, psi3, delta_hat (SI units).")
    p.add_argument("log", help="input .mcap log")
    p.add_argument("-o", "--output", required=True, help="output .csv file")
    p.add_argument("--preset", help="model for the residual (default: the log's own, else paper)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _estimator_args(p)
    _input_args(p)
    p.set_defaults(func=cmd_residual)

    p = add("calibrate", "compute the threshold mu from healthy logs",
            "Compute the detection threshold mu from the TDE residuals of healthy logs. "
            "max-margin: margin x the largest healthy |delta_hat| (the paper's practice); "
            "quantile: margin x the q-quantile of window maxima of |delta_hat|; pot: the level "
            "giving --target-far-per-hour false alarms per hour, from a generalized Pareto fit "
            "to window maxima. --detector cusum or leakage calibrates those statistics instead. "
            "Logs whose metadata says they are faulty are refused.")
    p.add_argument("logs", nargs="+", help="healthy .mcap logs")
    p.add_argument("-o", "--output", default="calibration.json", help="default calibration.json")
    p.add_argument("--method", choices=["max-margin", "quantile", "pot"],
                   help="default max-margin, or pot when --target-far-per-hour is given")
    p.add_argument("--detector", choices=["threshold", "cusum", "leakage"], default="threshold",
                   help="statistic to calibrate: |delta_hat| (the paper's), a CUSUM of it, or the "
                        "leakage estimate C_t_hat (default threshold)")
    p.add_argument("--target-far-per-hour", type=_positive(), metavar="X",
                   help="pot method: threshold for X false alarms per healthy hour (GPD tail fit)")
    p.add_argument("--margin", type=_positive(), help="factor on the statistic (default 1.2 max-margin, 1.0 quantile)")
    p.add_argument("--quantile", type=_positive(), default=0.95, metavar="Q", help="quantile method: q (default 0.95)")
    p.add_argument("--window", type=_positive(), metavar="S",
                   help="quantile and pot methods: window [s] (default 1, pot 5)")
    p.add_argument("--settle", type=_nonneg, default=1.0, metavar="S",
                   help="ignore the first S seconds of each log (default 1)")
    p.add_argument("--preset", help="model for the residual (default: the logs' own, else paper)")
    p.add_argument("--json", action="store_true", help="print the calibration as JSON")
    _estimator_args(p)
    _input_args(p)
    p.set_defaults(func=cmd_calibrate)

    p = add("detect", "raise alarms on a log against a calibration",
            "Compute the TDE residual of a log with the calibration's model and estimator "
            "settings and raise an alarm while |delta_hat| > mu. Reports alarm times, the first "
            "alarm and, when the log carries simulated ground truth, the detection delay.")
    p.add_argument("log", help="input .mcap log")
    p.add_argument("--calibration", required=True, help="calibration.json from `fdtde calibrate`")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (alarm, first_alarm_s, detection_delay_s, ...)")
    _input_args(p)
    p.set_defaults(func=cmd_detect)
    return top


EXTRA_HELP = """examples:
  fdtde demo
  fdtde samples --copy logs/
  fdtde simulate --scenario healthy --seed 1 -o h1.mcap
  fdtde simulate --scenario leak-abrupt --ct0 5e-8 -o leak.mcap
  fdtde calibrate h1.mcap h2.mcap -o calibration.json
  fdtde detect leak.mcap --calibration calibration.json --json
  fdtde residual leak.mcap -o residual.csv
  fdtde compare --scenario 2 --controllers pid,bctde,ftc --seeds 20 --json
  fdtde reproduce -o reports/reproduction
  fdtde sweep --alpha log:0.5:16:6 --ct0 log:5e-9:5e-8:6 --seeds 10 -o sweep.csv --figures sweep/
"""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fdtde`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FdtdeError as exc:
        print(f"fdtde: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("fdtde: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"fdtde: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
