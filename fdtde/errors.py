"""The one family of errors fdtde raises for users' mistakes.

Each class carries the exit code the command line maps it to, so the CLI can
print a one-line message without a traceback.
"""

from __future__ import annotations

from pathlib import Path


class FdtdeError(Exception):
    """Base class of every error meant for a user, not a developer.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    path : str or Path, optional
        The file the problem is in; it is put at the front of the message.
    """

    exit_code = 1

    def __init__(self, message: str, *, path: str | Path | None = None) -> None:
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


class UsageError(FdtdeError):
    """A wrong option, an unknown name, an impossible combination of settings."""

    exit_code = 2


class InputError(FdtdeError):
    """An input file that is missing, unreadable, malformed or implausible."""

    exit_code = 3


class CalibrationError(FdtdeError):
    """Calibration refused: faulty inputs, too little data, or an unusable result."""

    exit_code = 4
