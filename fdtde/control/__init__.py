"""Controllers behind one interface (:class:`fdtde.control.base.Controller`), by name."""

from __future__ import annotations

from fdtde.control.base import Controller
from fdtde.control.ftc import Ftc, FtcGains
from fdtde.errors import UsageError

CONTROLLERS: dict[str, type[Controller]] = {"ftc": Ftc}


def make_controller(name: str) -> Controller:
    """Return the controller called ``name`` with its default (the paper's) gains.

    Raises
    ------
    UsageError
        Unknown name; the message lists the known ones.
    """
    try:
        return CONTROLLERS[name]()
    except KeyError:
        raise UsageError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})") from None


__all__ = ["CONTROLLERS", "Controller", "Ftc", "FtcGains", "make_controller"]
