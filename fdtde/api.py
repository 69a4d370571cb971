"""The public Python API: what every ``fdtde`` subcommand calls, for notebooks and scripts.

A facade: each name is defined by the module that owns its concept and re-exported here (and at
the top level, ``fdtde.calibrate``). Each function takes explicit keyword arguments whose defaults
are the command line's defaults, and returns a typed result with ``to_dict()`` (exactly the
command's ``--json`` output) and, where it holds series, ``to_dataframe()``. A log is a path (or
URL), a :class:`Run` in memory or an open log (:func:`open_log`); how a path is read is one
``read=`` (:class:`ReadOptions`: a signal map for a log of another tool, the preset it is read
with, repair, salvage)::

    import fdtde
    cal = fdtde.calibrate(["healthy-1.mcap", "healthy-2.mcap"], detector="leakage")
    cal.save("calibration.json")
    det = cal.evaluate(fdtde.load_log("leak.mcap"))
    det.alarm, det.first_alarm_s, det.detection_delay_s, det.ct_hat

    rig = fdtde.ReadOptions(map="real-eha", preset="real-eha")
    cal = fdtde.calibrate(bench_csvs, read=rig)

=====================  ==============================================  ==========================
name                   what                                            owner
=====================  ==============================================  ==========================
load_log, open_log     read a log (any format, a map for others')      :mod:`fdtde.io.reader`
ReadOptions            how a path is read                              :mod:`fdtde.io.source`
simulate, simulate_to  one closed-loop run, in memory or to a file     :mod:`fdtde.sim.one_run`
residual,              ψ (SOED) and δ̂ (TDE) of a log                   :mod:`fdtde.estimation.log_residual`
write_residual
calibrate              μ and the detector from healthy logs            :mod:`fdtde.calibration.from_logs`
evaluate, diagnose     a calibration applied to a log                  :mod:`fdtde.calibration.apply`
identify               plant parameters from healthy logs              :mod:`fdtde.identification.plant`
replay                 a log through other controllers                 :mod:`fdtde.replays`
compare                the paper's Table 2 indices                     :mod:`fdtde.paper.compare`
sweep                  detection delay and false alarms over α, C_t0   :mod:`fdtde.sweeps.runner`
diagnosis_sweep        diagnosis of each fault over sizes              :mod:`fdtde.sweeps.faults`
isolability            which faults a bench's sensors can tell apart   :mod:`fdtde.calibration.apply`
excitation,            experiments to identify or separate faults      :mod:`fdtde.experiments`
design_separation
run_demo,              the demo, the paper's reproduction, the         :mod:`fdtde.paper`,
run_reproduction,      nightly report pipeline, the results report     :mod:`fdtde.ops`,
run_nightly,                                                           :mod:`fdtde.report`
write_results_report
=====================  ==============================================  ==========================
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from fdtde._util.shipped import sample_logs
from fdtde.calibration.apply import diagnose, evaluate, isolability
from fdtde.calibration.from_logs import calibrate
from fdtde.calibration.result import Calibration, load_calibration
from fdtde.calibration.settings import CalibrationSettings
from fdtde.detect.detection import Detection
from fdtde.diagnosis.result import Diagnosis
from fdtde.diagnosis.settings import DiagnosisSettings
from fdtde.estimation.log_residual import residual, write_residual
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.residual import Residual
from fdtde.io.chunks import LogChunks
from fdtde.io.reader import load_log, open_log
from fdtde.io.run import Run
from fdtde.io.source import ReadOptions
from fdtde.model.faults import FaultSpec
from fdtde.sim.one_run import simulate, simulate_to

if TYPE_CHECKING:  # the lazy names below, for type checkers and linters
    from fdtde.experiments.excite import excitation
    from fdtde.experiments.separation import design_separation
    from fdtde.identification.identify import Identification
    from fdtde.identification.plant import identify
    from fdtde.io.series import write_series
    from fdtde.ops.nightly import run_nightly
    from fdtde.paper.compare import Comparison, compare
    from fdtde.paper.demo import run_demo
    from fdtde.paper.reproduce import run_reproduction
    from fdtde.replays import Replay, replay
    from fdtde.report.inputs import write_results_report
    from fdtde.sweeps.faults import diagnosis_sweep
    from fdtde.sweeps.runner import SweepResult, sweep

#: re-exported names whose modules are heavy (SciPy fits, Matplotlib, Dask, pandas, Numba kernels):
#: imported on first use, so that ``fdtde detect`` does not pay for ``fdtde identify``'s or the reports'
_LAZY = {
    "identify": "fdtde.identification.plant",
    "Identification": "fdtde.identification.identify",
    "replay": "fdtde.replays",
    "Replay": "fdtde.replays",
    "compare": "fdtde.paper.compare",
    "Comparison": "fdtde.paper.compare",
    "sweep": "fdtde.sweeps.runner",
    "SweepResult": "fdtde.sweeps.runner",
    "diagnosis_sweep": "fdtde.sweeps.faults",
    "excitation": "fdtde.experiments.excite",
    "design_separation": "fdtde.experiments.separation",
    "write_series": "fdtde.io.series",
    "run_demo": "fdtde.paper.demo",
    "run_reproduction": "fdtde.paper.reproduce",
    "run_nightly": "fdtde.ops.nightly",
    "write_results_report": "fdtde.report.inputs",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fdtde.api' has no attribute {name!r}")


#: the public names, the one list (``fdtde``'s top level re-exports it)
__all__ = [
    "load_log",
    "open_log",
    "ReadOptions",
    "LogChunks",
    "simulate",
    "simulate_to",
    "residual",
    "write_residual",
    "calibrate",
    "load_calibration",
    "evaluate",
    "diagnose",
    "identify",
    "replay",
    "compare",
    "sweep",
    "diagnosis_sweep",
    "isolability",
    "excitation",
    "design_separation",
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
]
