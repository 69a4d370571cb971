"""``fdtde detect``: alarms of a log against a calibration."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, format_table, read_options, model_fit_text, salvage_exit

NAME = "detect"
HELP = "raise alarms on a log against a calibration"
DESCRIPTION = (
    "Compute the TDE residual of a log with the calibration's model and estimator "
    "settings and raise an alarm while the calibrated detector's statistic exceeds mu. "
    "Reports alarm times, the first alarm, the leak-size estimate (leakage detector) and, "
    "when the log carries simulated ground truth, the detection delay. With -o, writes "
    "the statistic and the alarm signal as .csv, .parquet or .mcap."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde detect``."""
    p.add_argument(
        "logs", nargs="+", metavar="LOG", help="input log(s) (.mcap; any format, or a rosbag2 directory, with --map)"
    )
    p.add_argument("--calibration", required=True, help="calibration.json from `fdtde calibrate`")
    p.add_argument(
        "-o", "--output", metavar="FILE", help="write t, statistic, alarm (.csv, .parquet, .mcap); one log only"
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (alarm, first_alarm_s, detection_delay_s, ...); a list of them for several logs",
    )
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Detect on each log and print the results (a table after them for several logs)."""
    from fdtde import api
    from fdtde._util.errors import UsageError
    from fdtde.io.series import output_format

    if args.output:
        if len(args.logs) > 1:
            raise UsageError("-o writes one log's series: give one log with -o")
        output_format(args.output)
    cal = api.load_calibration(args.calibration)
    results = [_detect(args, cal, path) for path in args.logs]
    if len(results) == 1:
        doc, text, report = results[0]
        emit(args, doc, text)
        return salvage_exit([report])
    emit(args, [r[0] for r in results], "\n".join(r[1] for r in results) + "\n\n" + results_table(results))
    return salvage_exit([r[2] for r in results])


def results_table(results: list[tuple[dict, str, object]]) -> str:
    """One row per log: what it came to, its first alarm, its peak statistic, its sensor findings."""
    rows = [("log", "result", "first alarm [s]", "peak/mu", "sensor findings")]
    for doc, _, _ in results:
        found = doc.get("sensor_faults") or []
        result = "SENSOR FAULT" if found else ("ALARM" if doc["alarm"] else "no alarm")
        first = doc.get("first_alarm_s")
        rows.append(
            (
                str(doc.get("input") or "?"),
                result,
                "-" if first is None else f"{first:.3f}",
                "-" if doc.get("peak_over_mu") is None else f"{doc['peak_over_mu']:.2f}",
                ", ".join(f"{f['fault']} {f['signal']}" for f in found) or "-",
            )
        )
    return format_table(rows)


def _detect(args: argparse.Namespace, cal, path: str) -> tuple[dict, str, object]:
    """One log's detection: its JSON document, its text and its load report."""
    import numpy as np

    from fdtde.io.series import SeriesWriter

    args.log = path
    # a map reads with its model; without --output only the core signals are needed
    log = read_options(args, cal.preset).chunks(args.log, extra=bool(args.output))
    # read, detected and written chunk by chunk: memory does not grow with the log
    if args.output:
        with SeriesWriter(args.output) as w:
            r = cal.evaluate(
                log,
                path=args.log,
                keep_series=False,
                on_chunk=lambda chunk, cols: w.write(
                    {k: np.asarray(v, dtype=float) for k, v in cols.items()}, run=chunk
                ),
            )
    else:
        r = cal.evaluate(log, path=args.log, keep_series=False)
    if r.alarm:
        n_out = int(r.alarm_outside_calibration.sum())
        text = (
            f"{args.log}: ALARM, {r.alarms} event(s), first at {r.first_alarm_s:.3f} s"
            + (f" (change began at {r.change_time_s:.3f} s)" if r.change_time_s is not None else "")
            + (f", detection delay {r.detection_delay_s:.3f} s" if r.detection_delay_s is not None else "")
            + (
                (
                    f", leak estimate {r.leak['reading']}"
                    if r.leak is not None
                    else f", leak estimate {r.ct_hat:.3g} ± {r.ct_hat_std:.2g} m^3/(s Pa^0.5) (formal σ; the "
                    "calibration has no healthy spread of it)"
                    if r.ct_hat > 0
                    else ", leak estimate at or below the healthy level"
                )
                if r.ct_hat is not None
                else ""
            )
            + (
                f"; {n_out} of them OUTSIDE CALIBRATION (the log left the operating envelope the "
                "calibration saw: not evidence of a leak)"
                if n_out
                else ""
            )
        )
    else:
        text = (
            f"{args.log}: no alarm (peak statistic = {r.peak_over_mu:.2f} mu"
            f"{' after the fault onset' if r.fault else ''})"
        )
    from fdtde.sensors.summary import healthy_text

    if r.sensor_faults:  # a named sensor or circuit fault comes first; the detector's own answer after it
        detector_said = text.split(": ", 1)[1]
        text = "\n".join(
            [f"{args.log}: SENSOR FAULT"]
            + ["  " + f.line() for f in r.sensor_faults]
            + [f"  detector: {detector_said}"]
        )
    elif not r.alarm:
        text += "\n" + healthy_text(r.coverage)
    doc = r.to_dict()
    frac = doc["outside_envelope_fraction"]
    if frac:
        text += f"\n  {frac:.2%} of the log is outside the calibration's operating envelope"
    text += "\n  " + model_fit_text(r.model_fit)
    return doc, text, log.report
