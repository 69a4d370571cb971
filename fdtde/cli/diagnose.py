"""``fdtde diagnose``: which fault, how big, how sure."""

from __future__ import annotations

import argparse

from fdtde.cli.common import add_input_args, emit, format_table, read_options, model_fit_text, positive, salvage_exit

NAME = "diagnose"
HELP = "tell which fault a log's alarm is, and its size"
DESCRIPTION = (
    "Detect with the calibration (its detector, and the bank's own change test where the "
    "calibration learned its threshold), then fit each fault hypothesis (internal and external leakage, "
    "valve gain loss, supply pressure drop, friction increase, pressure-sensor bias, position-sensor "
    "drift) to the change of the log's three residual equations (mechanics, hydraulics, chamber "
    "rate) after the first alarm, against the healthy segment before it. Prints the diagnosis "
    "(a fault, healthy, or unknown when no hypothesis explains the change or two explain it alike), "
    "each candidate's size with a 95 % interval and its score. See docs/diagnosis.md."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde diagnose``."""
    p.add_argument(
        "logs", nargs="+", metavar="LOG", help="input log(s) (.mcap; any format, or a rosbag2 directory, with --map)"
    )
    p.add_argument("--calibration", required=True, help="calibration.json from `fdtde calibrate`")
    p.add_argument(
        "--window",
        type=positive(),
        default=None,
        metavar="S",
        help="seconds after the first alarm that are fitted (default: the calibration's diagnosis settings, 3 s)",
    )
    p.add_argument(
        "--separation",
        metavar="LOG",
        help="a log of the same bench recorded after the alarm on `fdtde excite --separate A,B`: used when "
        "this log alone leaves two faults indistinguishable (docs/diagnosis.md)",
    )
    p.add_argument(
        "--json", action="store_true", help="print the diagnosis and every candidate as JSON (a list for several logs)"
    )
    add_input_args(p)


def run(args: argparse.Namespace) -> int:
    """Diagnose each log and print (a table after them for several logs)."""
    from fdtde import api
    from fdtde._util.errors import UsageError

    if args.separation and len(args.logs) > 1:
        raise UsageError("--separation goes with the one log it separates: give one log with --separation")
    cal = api.load_calibration(args.calibration)
    results = [_diagnose(args, cal, path) for path in args.logs]
    if len(results) == 1:
        doc, text, reports = results[0]
        emit(args, doc, text)
        return salvage_exit(reports)
    rows = [("log", "diagnosis", "first alarm [s]", "isolated [s]", "signal", "size (first candidate)")]
    for doc, _, _ in results:
        top = (doc.get("candidates") or [None])[0]
        rows.append(
            (
                str(doc["path"]),
                str(doc["diagnosis"]).upper(),
                "-" if doc.get("first_alarm_s") is None else f"{doc['first_alarm_s']:.3f}",
                "-" if not doc.get("isolated_at_s") else f"{doc['isolated_at_s']:.3f}",
                doc.get("signal") or "-",
                "-" if top is None or doc["diagnosis"] == "healthy" else f"{top['fault']} {top['size']:.3g}",
            )
        )
    table = format_table(rows)
    emit(args, [r[0] for r in results], "\n".join(r[1] for r in results) + "\n\n" + table)
    return salvage_exit([x for r in results for x in r[2]])


def _diagnose(args: argparse.Namespace, cal, path: str) -> tuple[dict, str, list]:
    """One log's diagnosis: its JSON document, its text and its load reports."""

    args.log = path
    # a map reads with its model; the bank needs the core signals only
    log = read_options(args, cal.preset).chunks(args.log, extra=False)
    det = cal.evaluate(log, path=args.log, keep_series=False)
    sep = read_options(args, cal.preset).run(args.separation) if args.separation else None
    d = cal.diagnose(log, window_s=args.window, path=args.log, detection=det, separation=sep)
    lines = [
        f"{args.log}: {d.diagnosis.upper()}"
        + (
            f" (first alarm at {d.first_alarm_s:.3f} s"
            + (f", isolated at {d.isolated_at_s:.3f} s" if d.isolated_at_s else "")
            + ")"
            if d.first_alarm_s is not None
            else ""
        ),
        f"  {d.reason}",
        "  " + model_fit_text(det.model_fit),
    ]
    if d.sensor_faults:
        lines += ["  " + f.line() for f in d.sensor_faults]
    if d.diagnosis == "healthy":
        from fdtde.sensors.summary import healthy_text

        lines.append(healthy_text(det.coverage))
    for c in d.candidates[:4]:
        lo, hi = c.size_ci95
        lines.append(f"  {c.fault:22s} size {c.size:.3g} [{lo:.3g}, {hi:.3g}] {c.unit:15s} score {c.score:.1f}")
    if d.separation is not None:
        lines.append(f"  with {args.separation}:")
        for c in d.separation[:4]:
            lo, hi = c.size_ci95
            lines.append(f"  {c.fault:22s} size {c.size:.3g} [{lo:.3g}, {hi:.3g}] {c.unit:15s} score {c.score:.1f}")
    doc = d.to_dict() | {"model_fit": det.model_fit, "coverage": det.coverage}
    if len(args.logs) > 1:  # in a list, each document names its log
        doc["path"] = str(path)
    return doc, "\n".join(lines), [log.report] + ([sep.report] if sep is not None else [])
