"""fdtde: fault diagnosis of electro-hydraulic actuators by time-delay estimation.

The package reconstructs ψ = [y, ẏ, ÿ] with Levant's second-order exact
differentiator, replays the time-delay estimate δ̂ of the lumped disturbance
(eq. 20-22 of the paper), simulates the EHA of eq. (1)-(8) in closed loop with
the FBL + adaptive integral sliding-mode + TDE controller, calibrates the alarm
threshold μ from healthy runs and detects internal leakage faults.

The public API (:mod:`fdtde.api`) is available at the top level and imported on
first use, so ``import fdtde`` stays cheap::

    import fdtde
    cal = fdtde.calibrate(["healthy-1.mcap", "healthy-2.mcap"])
    det = cal.evaluate(fdtde.load_log("leak.mcap"))

Importing fdtde changes nothing outside it: no environment variable, no matplotlib backend, no
file. The ``fdtde`` command points Numba's on-disk cache at a folder keyed by fdtde's sources
(:func:`configure_jit_cache`); a script or notebook that wants the same calls it first.
"""

from typing import TYPE_CHECKING, Any

# the redundant aliases say "re-exported" (``__all__`` is computed: :func:`__getattr__`)
from fdtde._util.errors import CalibrationError as CalibrationError
from fdtde._util.errors import ExitCode as ExitCode
from fdtde._util.errors import FdtdeError as FdtdeError
from fdtde._util.errors import InputError as InputError
from fdtde._util.errors import UsageError as UsageError
from fdtde._util.jitcache import configure as _configure
from fdtde._util.version import __version__ as __version__

#: point Numba's on-disk cache at a folder keyed by fdtde's sources (what the ``fdtde`` command does)
configure_jit_cache = _configure

#: what the top level has without importing :mod:`fdtde.api`; its names (``api.__all__``, the one
#: list of public names) are re-exported on first use
_OWN = ["__version__", "FdtdeError", "InputError", "UsageError", "CalibrationError", "ExitCode", "configure_jit_cache"]

if TYPE_CHECKING:  # the re-exported names, for type checkers and editors
    from fdtde.api import *  # noqa: F403


def _api() -> Any:
    import importlib

    return importlib.import_module("fdtde.api")


def _api_names() -> list[str]:
    return list(_api().__all__)


def __getattr__(name: str) -> Any:
    if name == "__all__":  # ``from fdtde import *``
        return _OWN + _api_names()
    if not name.startswith("_") and name != "api" and name in _api_names():
        value = getattr(_api(), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fdtde' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_api_names()))
