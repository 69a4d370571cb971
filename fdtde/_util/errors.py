"""The one family of errors fdtde raises for users' mistakes, and the exit codes.

Each error class carries the :class:`ExitCode` the command line maps it to, so the
CLI can print a one-line message without a traceback.
"""

from __future__ import annotations

from enum import IntEnum
from pathlib import Path


class ExitCode(IntEnum):
    """Exit codes of every ``fdtde`` command; the ``--help`` epilog is generated from this list."""

    OK = 0
    ERROR = 1
    USAGE = 2
    BAD_INPUT = 3
    CALIBRATION_REFUSED = 4
    SWEEP_CHUNKS_FAILED = 5
    SALVAGED_WITH_LOSS = 6
    NOTHING_NEW = 7
    REJECTED = 8
    LOCKED = 9
    IDENTIFICATION_REFUSED = 10
    SEPARATION_REFUSED = 11
    INTERRUPTED = 130
    CLOSED_PIPE = 141

    @property
    def meaning(self) -> str:
        """What the code means, in a few words."""
        return _MEANINGS[self]


_MEANINGS = {
    ExitCode.OK: "success",
    ExitCode.ERROR: "error",
    ExitCode.USAGE: "usage error",
    ExitCode.BAD_INPUT: "bad input file",
    ExitCode.CALIBRATION_REFUSED: "calibration refused",
    ExitCode.SWEEP_CHUNKS_FAILED: "sweep finished with failed chunks",
    ExitCode.SALVAGED_WITH_LOSS: "salvaged with data lost",
    ExitCode.NOTHING_NEW: "nightly: nothing new",
    ExitCode.REJECTED: "nightly: some logs rejected",
    ExitCode.LOCKED: "nightly: another run holds the lock",
    ExitCode.IDENTIFICATION_REFUSED: "identification refused",
    ExitCode.SEPARATION_REFUSED: "no experiment separates the faults",
    ExitCode.INTERRUPTED: "interrupted",
    ExitCode.CLOSED_PIPE: "the reader of the output went away (| head): 128 + SIGPIPE, as Unix tools end",
}


def exit_codes_text() -> str:
    """One line listing every exit code, for ``--help``."""
    return "exit codes: " + ", ".join(f"{int(c)} {c.meaning}" for c in ExitCode)


class FdtdeError(Exception):
    """Base class of every error meant for a user, not a developer.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    path : str, Path or Remote, optional
        The file (or object in a store) the problem is in; its ``str`` is put at the front of the message.
    """

    exit_code = int(ExitCode.ERROR)

    def __init__(self, message: str, *, path: str | Path | object | None = None) -> None:
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


class UsageError(FdtdeError):
    """A wrong option, an unknown name, an impossible combination of settings."""

    exit_code = int(ExitCode.USAGE)


class InputError(FdtdeError):
    """An input file that is missing, unreadable, malformed or implausible."""

    exit_code = int(ExitCode.BAD_INPUT)


class CalibrationError(FdtdeError):
    """Calibration refused: faulty inputs, too little data, or an unusable result."""

    exit_code = int(ExitCode.CALIBRATION_REFUSED)


class IdentificationError(FdtdeError):
    """Identification refused: a poor fit on held-out data, a non-physical or undetermined parameter."""

    exit_code = int(ExitCode.IDENTIFICATION_REFUSED)


class SeparationError(FdtdeError):
    """No experiment within the limits separates two fault hypotheses on the model (``fdtde excite --separate``)."""

    exit_code = int(ExitCode.SEPARATION_REFUSED)
