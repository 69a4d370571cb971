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

from fdtde._util.errors import CalibrationError, ExitCode, FdtdeError, InputError, UsageError
from fdtde._util.jitcache import configure as configure_jit_cache
from fdtde._util.version import __version__

#: the names of :mod:`fdtde.api` (its ``__all__``, which linters need written out there; the two
#: lists are held equal by tests/test_package.py)
_API = (
    "load_log",
    "open_log",
    "simulate_to",
    "write_residual",
    "LogChunks",
    "residual",
    "calibrate",
    "load_calibration",
    "evaluate",
    "diagnose",
    "excitation",
    "design_separation",
    "simulate",
    "identify",
    "replay",
    "compare",
    "sweep",
    "write_series",
    "sample_logs",
    "run_demo",
    "run_nightly",
    "run_reproduction",
    "write_results_report",
    "Run",
    "Residual",
    "Calibration",
    "CalibrationSettings",
    "Detection",
    "Identification",
    "Replay",
    "Comparison",
    "SweepResult",
    "ResidualEstimator",
    "Diagnosis",
    "DiagnosisSettings",
    "FaultSpec",
)

__all__ = [
    "__version__",
    "FdtdeError",
    "InputError",
    "UsageError",
    "CalibrationError",
    "ExitCode",
    "configure_jit_cache",
    *_API,
]


def __getattr__(name: str):
    if name in _API:
        from fdtde import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fdtde' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
