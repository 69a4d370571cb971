"""fdtde: fault diagnosis of electro-hydraulic actuators by time-delay estimation.

The package reconstructs ψ = [y, ẏ, ÿ] with Levant's second-order exact
differentiator, replays the time-delay estimate δ̂ of the lumped disturbance
(eq. 20-22 of the paper), simulates the EHA of eq. (1)-(8) in closed loop with
the FBL + adaptive integral sliding-mode + TDE controller, calibrates the alarm
threshold μ from healthy runs and detects internal leakage faults.
"""

__version__ = "0.1.0"

from fdtde import _jitcache  # noqa: E402

_jitcache.configure()

from fdtde.errors import FdtdeError, InputError, UsageError, CalibrationError  # noqa: E402

__all__ = ["__version__", "FdtdeError", "InputError", "UsageError", "CalibrationError"]
