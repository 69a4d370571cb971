"""What the subcommands share: the one-line argument parser, argument groups, printing, exit codes."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any
from collections.abc import Sequence

from fdtde._util.errors import ExitCode, exit_codes_text


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``fdtde: error: ...``), exit 2."""

    def error(self, message: str):
        """Print ``message`` on one line and exit with :attr:`ExitCode.USAGE`."""
        self.exit(int(ExitCode.USAGE), f"{self.prog}: error: {message} (see {self.prog} --help)\n")


EPILOG_EXIT = exit_codes_text()


def positive(kind: type = float):
    """An argparse type: a finite number > 0 of ``kind``."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
        return v

    return parse


def nonneg(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def add_estimator_args(p: argparse.ArgumentParser) -> None:
    """``--lipschitz``, ``--discretization``, ``--psi3``: the residual estimator's settings."""
    g = p.add_argument_group("residual estimator (default: the log's own settings; a flag changes only its own)")
    g.add_argument(
        "--lipschitz",
        type=positive(),
        metavar="L",
        help="SOED Lipschitz constant, a bound on the jerk |y'''| [m/s^3] (default 1)",
    )
    g.add_argument("--discretization", choices=["implicit", "euler"], help="SOED discretization (default implicit)")
    g.add_argument(
        "--psi3",
        choices=["fused", "model", "soed"],
        help="acceleration psi3: pressure model corrected at low frequency by the SOED "
        "(fused, default), pressure model only (model), or SOED only (soed)",
    )
    g.add_argument(
        "--psi3-tc",
        type=positive(),
        metavar="S",
        help="time constant of the fused psi3's SOED correction [s] (default 0.05)",
    )


def estimator(args: argparse.Namespace) -> dict[str, Any] | None:
    """The estimator settings the flags change (on top of the log's own or the preset's), or None."""
    d = {
        k: v
        for k, v in (
            ("lipschitz", args.lipschitz),
            ("discretization", args.discretization),
            ("psi3", args.psi3),
            ("psi3_tc", args.psi3_tc),
        )
        if v is not None
    }
    return d or None


def add_input_args(p: argparse.ArgumentParser) -> None:
    """``--map``, ``--repair``, ``--salvage``: reading logs of other tools."""
    g = p.add_argument_group("reading logs of other tools")
    g.add_argument(
        "--map",
        metavar="FILE",
        help="signal map (TOML, or a shipped one by name: real-eha, csv-bench, ros2-bench, ...) for an MCAP, CSV, "
        "MAT or TDMS log or a rosbag2 bag directory not written by fdtde",
    )
    g.add_argument(
        "--repair",
        action="store_true",
        help="drop repeated, backward and NaN samples and bridge gaps up to 0.05 s (counted)",
    )
    g.add_argument(
        "--salvage",
        action="store_true",
        help="recover the complete chunks of a cut-short MCAP file (exit code 6 when data was lost)",
    )


def read_options(args: argparse.Namespace, preset: Any = None) -> Any:
    """The :class:`~fdtde.io.source.ReadOptions` the input arguments name.

    Parameters
    ----------
    args : argparse.Namespace
        With ``map``, ``repair``, ``salvage`` (:func:`add_input_args`).
    preset : str or Preset, optional
        The preset a foreign log is read with.

    Returns
    -------
    ReadOptions
    """
    from fdtde.io.source import ReadOptions

    return ReadOptions(map=args.map, preset=preset, repair=args.repair, salvage=args.salvage)


def salvage_exit(reports: Sequence[Any]) -> int:
    """Warn about each lossy salvage; :attr:`ExitCode.SALVAGED_WITH_LOSS` if there was one."""
    lossy = [r for r in reports if r is not None and r.lossy]
    for r in lossy:
        s = r.salvage
        lost = s.get("lost_s", s.get("lost_s_at_least"))
        print(
            f"fdtde: warning: {r.path}: salvaged, recovered until t = {s.get('recovered_until_s', 0):.3f} s"
            + (f", {lost:.3f} s lost" if lost is not None else "")
            + (f", corrupt chunk(s) at byte {s['corrupt_chunks_at_byte']}" if "corrupt_chunks_at_byte" in s else ""),
            file=sys.stderr,
        )
    return int(ExitCode.SALVAGED_WITH_LOSS if lossy else ExitCode.OK)


def emit(args: argparse.Namespace, result: dict[str, Any] | list[dict[str, Any]], text: str) -> None:
    """Print ``result`` as JSON with ``--json``, else ``text``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    result : dict or list of dict
        The machine-readable result (a list: one per log).
    text : str
        The human-readable one.
    """
    if getattr(args, "json", False):
        print(json.dumps(result, indent=2, allow_nan=False, default=float))
    else:
        print(text)


def model_fit_text(fit: dict | None) -> str:
    """One line: how much of a log the calibration's model explains, marked when much worse than calibration's."""
    if not fit or fit.get("r2") is None:
        return "model fit: not measured (too short a log)"
    ref = fit.get("calibration_r2")
    text = f"model fit: R^2 = {fit['r2']:.3f} of the pressure dynamics ({fit.get('windows', 0)} windows"
    text += f"; calibration {ref:.3f})" if ref is not None else "; the calibration did not measure it)"
    if fit.get("worse_than_calibration"):
        text += (
            " -- MUCH WORSE THAN CALIBRATION: the model does not describe this log as it did the healthy "
            "ones (a large fault, or an actuator the model no longer fits: the residual then carries model error)"
        )
    if fit.get("calibration_below_floor"):
        text += (
            "\n  WARNING: THE CALIBRATION ITSELF IS BELOW THE MODEL-FIT FLOOR "
            f"(R^2 {ref:.3g} < {fit.get('floor', 0.5):g} on its healthy logs, forced with --min-model-fit off): "
            "its model does not describe these logs, and "
            "every result of it rests on model error"
        )
    elif fit.get("below_floor"):
        text += f" -- BELOW THE MODEL-FIT FLOOR ({fit.get('floor', 0.5):g}): the model does not describe this log"
    return text


def format_table(rows: Sequence[Sequence[str]]) -> str:
    """Rows of strings (the first is the header) as columns padded to their widest cell."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
