"""The ``fdtde`` command: one small module per subcommand, each a parser and a call into the API.

Errors meant for users (:class:`fdtde.FdtdeError`) print one line,
``fdtde: error: <file>: <what is wrong>``, and exit with the error's
:class:`~fdtde._util.errors.ExitCode`. No traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from fdtde._util.errors import ExitCode, FdtdeError
from fdtde._util.jitcache import configure as configure_jit_cache
from fdtde._util.version import __version__
from fdtde.cli.common import EPILOG_EXIT, Parser

#: subcommand modules, in the order ``--help`` lists them
COMMANDS = (
    "demo",
    "samples",
    "preset",
    "simulate",
    "residual",
    "calibrate",
    "detect",
    "diagnose",
    "isolability",
    "excite",
    "identify",
    "replay",
    "compare",
    "reproduce",
    "sweep",
    "report",
    "nightly",
)

EXAMPLES = """examples:
  fdtde demo
  fdtde samples --copy logs/
  fdtde simulate --scenario healthy --seed 1 -o h1.mcap
  fdtde simulate --scenario leak-abrupt --ct0 5e-8 -o leak.mcap
  fdtde calibrate h1.mcap h2.mcap -o calibration.json
  fdtde detect leak.mcap --calibration calibration.json --json
  fdtde residual leak.mcap -o residual.parquet
  fdtde compare --scenario 2 --controllers pid,bctde,ftc --seeds 20 --json
  fdtde reproduce -o reports/reproduction
  fdtde sweep --alpha log:0.5:16:6 --ct0 log:5e-9:5e-8:6 --seeds 10 -o sweep.csv --figures sweep/
"""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``fdtde`` command.

    Parameters
    ----------
    only : str, optional
        Build the arguments of this subcommand only (the others are listed with their one-line
        help but get no arguments): what :func:`main` does, so that ``fdtde --help`` and each
        command do not import what the other commands' options need (``fdtde --help`` ≤ 0.3 s).

    Returns
    -------
    argparse.ArgumentParser
    """
    top = Parser(
        prog="fdtde",
        description="Fault diagnosis of electro-hydraulic actuators from recorded or simulated "
        "logs: SOED differentiation, TDE residuals, threshold calibration, leak "
        "detection.",
        epilog=EXAMPLES + "\n" + EPILOG_EXIT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    top.add_argument("--version", action="version", version=f"fdtde {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        mod = importlib.import_module(f"fdtde.cli.{name}")
        p = sub.add_parser(
            mod.NAME,
            help=mod.HELP,
            description=mod.DESCRIPTION,
            epilog=EPILOG_EXIT,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if only is None or only == mod.NAME:
            mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return top


def command() -> NoReturn:
    """The installed ``fdtde`` command and ``python -m fdtde.cli``: :func:`main`, then a quick exit.

    The process ends as soon as the command's output is flushed and its exit handlers have run
    (:func:`fdtde._util.fastexit.exit_now`: 0.25-0.75 s of interpreter teardown saved a command).
    """
    from fdtde._util.fastexit import exit_now

    exit_now(main())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fdtde`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code (:class:`~fdtde._util.errors.ExitCode`).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    configure_jit_cache()  # the command's, not the library's: import has no side effects
    from fdtde._util.malloc import tune_malloc

    tune_malloc()  # peak memory that does not drift from run to run (fdtde/_util/malloc.py)
    names = set(COMMANDS)
    # the subcommand is the first word that names one; options before it are the top level's
    chosen = next((a for a in argv if a in names), None)
    parser = build_parser(only=chosen or "")
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return int(ExitCode.USAGE)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler below, not at the interpreter's exit
        return code
    except FdtdeError as exc:
        print(f"fdtde: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("fdtde: interrupted", file=sys.stderr)
        return int(ExitCode.INTERRUPTED)
    except BrokenPipeError:  # `fdtde detect ... | head -1`: the reader left; end quietly, as Unix tools do
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush must not fail again
        return int(ExitCode.CLOSED_PIPE)
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"fdtde: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return int(ExitCode.ERROR)
