"""``fdtde calibrate``: μ from healthy logs."""

from __future__ import annotations

import argparse
from typing import Any

from fdtde.cli.common import (
    add_estimator_args,
    add_input_args,
    emit,
    estimator,
    read_options,
    nonneg,
    positive,
    salvage_exit,
)

NAME = "calibrate"
HELP = "compute the threshold mu from healthy logs"
DESCRIPTION = (
    "Compute the detection threshold mu from the TDE residuals of healthy logs. "
    "max-margin: margin x the largest healthy |delta_hat| (the paper's practice); "
    "quantile: margin x the q-quantile of window maxima of |delta_hat|; pot: the level "
    "giving --target-far-per-hour false alarms per hour, from a generalized Pareto fit "
    "to window maxima. --detector cusum or leakage calibrates those statistics instead. "
    "Logs whose metadata says they are faulty are refused."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde calibrate``."""
    from fdtde.calibration.settings import METHODS
    from fdtde.detect.factory import DETECTORS
    from fdtde.estimation.residual import SETTLE_S

    p.add_argument("logs", nargs="+", help="healthy logs (.mcap; any format, or a rosbag2 directory, with --map)")
    p.add_argument("-o", "--output", default="calibration.json", help="default calibration.json")
    p.add_argument(
        "--method",
        choices=METHODS,
        help="max-margin, quantile or pot; default max-margin, or pot when --target-far-per-hour is given",
    )
    p.add_argument(
        "--detector",
        choices=[*DETECTORS, "auto"],
        default=None,
        help="statistic to calibrate: |delta_hat| (the paper's), a CUSUM of it, the "
        "leakage estimate C_t_hat, their operating-point-normalized forms, a CUSUM of the normalized "
        "residual along the leak's direction (cusum-leak), or auto: the most sensitive whose "
        "held-out groups meet the rate. Default: auto where the logs allow its held-out check (two groups "
        "or more and 0.25 h of healthy logs), else threshold; the output says which and why",
    )
    p.add_argument(
        "--group",
        default="log",
        metavar="KEY|L1,L2,...",
        help="what a held-out group is: log (each log; default), a metadata key (day, profile, seed, "
        "scenario, bench), two keys joined by + (day+profile: each fold holds out one day of one profile and "
        "is calibrated on the other days' other profiles), or one label per log, comma-separated",
    )
    p.add_argument("--no-validate", action="store_true", help="skip the cross-validation on held-out groups")
    p.add_argument(
        "--held-out-alarms",
        choices=["mark", "refuse"],
        default="mark",
        help="a calibration that alarms on its own held-out groups is written marked (default) or refused (exit 4)",
    )
    p.add_argument(
        "--target-far-per-hour",
        type=positive(),
        metavar="X",
        help="pot method: threshold for X false alarms per healthy hour (GPD tail fit)",
    )
    p.add_argument(
        "--margin",
        type=positive(),
        help="factor on the calibrated level (default 1.2 max-margin, 1.0 quantile and pot)",
    )
    p.add_argument("--quantile", type=positive(), default=0.95, metavar="Q", help="quantile method: q (default 0.95)")
    p.add_argument(
        "--window", type=positive(), metavar="S", help="quantile and pot methods: window [s] (default 1, pot 5)"
    )
    p.add_argument(
        "--settle",
        type=nonneg,
        default=SETTLE_S,
        metavar="S",
        help=f"ignore the first S seconds of each log (default {SETTLE_S:g})",
    )
    p.add_argument("--preset", help="model for the residual (default: the logs' own, else paper)")
    p.add_argument(
        "--diagnosis",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a setting of the diagnosis bank, saved in the calibration (repeatable; e.g. min_score=50, "
        "window_s=4; every name: docs/diagnosis.md)",
    )
    p.add_argument(
        "--min-model-fit",
        type=_r2_floor,
        default=0.5,
        metavar="R2",
        help="refuse (exit 4) when the preset's model explains less of the healthy logs than this R^2 of "
        "its pressure equation (default 0.5; 'off' measures and stores it without refusing)",
    )
    p.add_argument("--json", action="store_true", help="print the calibration as JSON")
    add_estimator_args(p)
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Calibrate and write the calibration file."""
    from fdtde import api
    from fdtde.io.series import output_format

    output_format(args.output, (".json",))
    opts = read_options(args, args.preset)
    runs = [opts.chunks(p, extra=False) for p in args.logs]
    cal = api.calibrate(
        runs,
        detector=args.detector,
        method=args.method,
        target_far_per_hour=args.target_far_per_hour,
        margin=args.margin,
        quantile=args.quantile,
        window_s=args.window,
        settle_s=args.settle,
        preset=args.preset,
        estimator=estimator(args),
        diagnosis=_diagnosis_settings(args.diagnosis),
        min_model_fit=args.min_model_fit,
        validate=not args.no_validate,
        group_by=args.group.split(",") if "," in args.group else args.group,
        held_out_alarms=args.held_out_alarms,
    )
    cal.save(args.output)
    import sys

    warnings = cal.coverage_warnings(args.target_far_per_hour)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    emit(
        args,
        cal.to_dict() | {"warnings": warnings},
        f"wrote {args.output}: mu = {cal.mu:.4g} ({cal.detector.name}, {cal.method}, "
        f"{cal.healthy.n_runs} healthy run(s), {cal.healthy.duration_s:.0f} s)\n"
        + model_fit_line(cal)
        + validation_lines(cal)
        + sensor_lines(cal),
    )
    return salvage_exit([r.report for r in runs])


def sensor_lines(cal: Any) -> str:
    """The signal checks' lines: what they learned, their held-out false findings and what they see."""
    from fdtde.sensors.summary import healthy_text

    model = getattr(cal, "sensors", None)
    if model is None:
        return "\nsignal checks: none (no log long enough)"
    cov = getattr(cal, "sensor_coverage", {}) or {}
    out = (
        f"\nsignal checks: {len(model.limits)} signals"
        + (f", {len(model.bands)} charge bands, a hold-speed line" if model.kind == "pump" and model.hold else "")
        + (", a flow balance in motion" if getattr(model, "flow", None) is not None else "")
    )
    out += ":\n" + healthy_text(cal.coverage_summary())
    if cov and cov.get("false_findings"):
        out += (
            f"\nWARNING: the signal checks raised {cov['false_findings']} finding(s) on held-out healthy logs "
            f"({cov['logs_with_findings']} group(s)): expect false sensor-fault findings on logs like those"
        )
    return out


def validation_lines(cal: object) -> str:
    """The cross-validation's lines: the held-out record, why ``auto`` chose, and a loud mark when it alarmed."""
    v = getattr(cal, "validation", None) or {}
    out = f"\ndetector: {v['default']}" if v.get("default") else ""
    if not set(v) - {"default"}:
        return out + "\nheld-out check: not made (--no-validate)"
    if not v.get("groups"):
        return out + (
            f"\nheld-out check: not possible, one {v.get('group_by', 'log')} group (give more logs, or --group)"
        )
    if v.get("selection"):
        out += f"\ndetector auto: {v['selection']}"
    out += (
        f"\nheld-out check ({v['groups']} {v['group_by']} groups, each left out of a calibration on the others): "
        f"{v['alarms']} false alarm(s) in {v['hours']:.3g} h ({v['alarms_per_hour']:.3g} per h)"
        + (f", {v['alarms_outside']} more outside the envelope" if v.get("alarms_outside") else "")
    )
    if not v["passed"]:
        out += (
            "\nWARNING: this calibration ALARMS ON ITS OWN HELD-OUT DATA: expect false alarms on logs like those "
            "(marked in the file; --held-out-alarms refuse refuses, --detector auto may find one that holds)"
        )
    return out


def _r2_floor(text: str) -> float | None:
    """``--min-model-fit``: an R² or ``off``."""
    if text.strip().lower() in ("off", "none"):
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an R^2 or 'off', got {text!r}") from None


def model_fit_line(cal: object) -> str:
    """One line: how much of the healthy logs the calibration's model explains."""
    from fdtde.estimation.modelfit import FLOOR as MODEL_FIT_FLOOR

    fit = getattr(cal, "model_fit", None) or {}
    if not fit:
        return "model fit: not measured (a calibration of residuals alone, or an older file)"
    r2 = fit.get("r2")
    logs = fit.get("per_log") or []
    worst = min((v for v in logs if v is not None), default=None)
    floor = fit.get("floor")
    return (
        f"model fit: preset {cal.preset.name!r} explains R^2 = "  # type: ignore[attr-defined]
        f"{'n/a' if r2 is None else format(r2, '.3f')} of the healthy pressure dynamics "
        f"({fit.get('windows', 0)} windows, {fit.get('duration_s', 0):.0f} s"
        + (f"; worst log {worst:.3f}" if worst is not None and len(logs) > 1 else "")
        + (f"; floor {floor:g})" if floor is not None else "; not checked against a floor)")
        + (
            "\nWARNING: THIS CALIBRATION IS BELOW THE MODEL-FIT FLOOR "
            f"({MODEL_FIT_FLOOR:g}): written because --min-model-fit is off; every detect, diagnose and nightly "
            "result of it will say so"
            if getattr(cal, "below_model_fit_floor", False)
            else ""
        )
    )


def _diagnosis_settings(pairs: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` pairs as settings by name (validated by :class:`~fdtde.diagnosis.settings.DiagnosisSettings`)."""
    from fdtde._util.errors import UsageError

    out: dict[str, float] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise UsageError(f"--diagnosis {pair!r}: expected NAME=NUMBER (e.g. min_score=50)")
    return out
