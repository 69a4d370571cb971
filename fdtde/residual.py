"""The TDE residual of a recorded run: ψ and δ̂ from ``(y, P1, P2, u)``, offline.

It calls the same :func:`~fdtde.estimation.lumped_tde.residual_step` as the
simulated loop, so replaying a simulated log reproduces the in-loop δ̂ exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from fdtde.errors import InputError
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.estimation.soed import Soed
from fdtde.model.params import Preset, load_preset, preset_from_dict
from fdtde.run import Run

#: sample periods may differ from the median by this fraction before a log is refused
JITTER_TOLERANCE = 0.01


@dataclass
class Residual:
    """``time (T,)``, ``psi (T, 3)``, ``delta_hat (T,)``, ``p_l (T,)`` and the settings that made them."""

    time: np.ndarray
    psi: np.ndarray
    delta_hat: np.ndarray
    estimator: ResidualEstimator
    model: Preset
    p_l: np.ndarray | None = None

    def to_dataframe(self) -> pd.DataFrame:
        """Columns ``t, psi1, psi2, psi3, delta_hat``."""
        return pd.DataFrame({"t": self.time, "psi1": self.psi[:, 0], "psi2": self.psi[:, 1],
                             "psi3": self.psi[:, 2], "delta_hat": self.delta_hat})


def estimator_from_dict(d: dict) -> ResidualEstimator:
    """Rebuild a :class:`ResidualEstimator` from its ``to_dict()`` (logs, calibration files)."""
    diff = d.get("differentiator", {})
    return ResidualEstimator(soed=Soed(lipschitz=float(diff.get("lipschitz", 1.0)),
                                       discretization=str(diff.get("discretization", "implicit")),
                                       gains=tuple(diff.get("gains", (2.0, 2.12, 1.1)))),
                             psi3=str(d.get("psi3", "fused")), psi3_tc=float(d.get("psi3_tc", 0.05)))


def model_of(run: Run, preset: str | Preset | None = None) -> Preset:
    """The model to replay ``run`` with: an explicit preset, else the log's own, else ``paper``."""
    if isinstance(preset, Preset):
        return preset
    if preset is not None:
        return load_preset(preset)
    md = run.metadata.get("model") or run.metadata.get("preset")
    if isinstance(md, dict) and "plant" in md:
        return preset_from_dict(md, source="log metadata")
    return load_preset("paper")


def uniform_period(run: Run, path: str | None = None) -> float:
    """The sample period of ``run``, refusing logs that are not uniformly sampled."""
    if len(run) < 3:
        raise InputError(f"only {len(run)} samples; at least 3 are needed", path=path)
    d = np.diff(run.time)
    tau = float(np.median(d))
    recorded = run.metadata.get("sample_period_s")
    if isinstance(recorded, (int, float)) and abs(recorded - tau) <= 1e-9 * tau:
        tau = float(recorded)  # the exact period the run was sampled with
    worst = float(np.max(np.abs(d - tau)))
    if worst > JITTER_TOLERANCE * tau:
        k = int(np.argmax(np.abs(d - tau)))
        raise InputError(f"not uniformly sampled: step {d[k]:.6g} s at t = {run.time[k]:.6f} s "
                         f"against a median of {tau:.6g} s", path=path)
    return tau


def compute_residual(run: Run, *, preset: str | Preset | None = None,
                     estimator: ResidualEstimator | None = None,
                     path: str | None = None) -> Residual:
    """ψ and δ̂ of a run.

    Parameters
    ----------
    run : Run
        A log with ``y, p1, p2, u``.
    preset : str or Preset, optional
        Model parameters; default the log's own (``model`` metadata), else ``paper``.
    estimator : ResidualEstimator, optional
        SOED and ψ3 settings; default the log's own, else the defaults.
    path : str, optional
        Used in error messages.
    """
    model = model_of(run, preset)
    if estimator is None:
        est_md = run.metadata.get("estimator")
        estimator = estimator_from_dict(est_md) if isinstance(est_md, dict) else ResidualEstimator()
    tau = uniform_period(run, path)
    pl = run["p1"] - run["p2"]
    out = estimator.run(run["y"], pl, run["u"], params=model.plant.pack(), dt=tau)
    return Residual(time=run.time, psi=out[:, :3], delta_hat=out[:, 3], estimator=estimator,
                    model=model, p_l=pl)


def residuals_of_batch(batch, model: Preset, estimator: ResidualEstimator,
                       model_params: np.ndarray | None = None) -> list[Residual]:
    """The in-loop residuals of a simulated batch (identical to replaying its logs offline).

    ``model_params (n, P)``, when given, are the per-run parameters the loop assumed.
    """
    import dataclasses

    from fdtde.model.params import EhaParams
    from fdtde.sim.loop import O_P1, O_P2, O_PSI1, O_PSI3

    out = []
    for i in range(len(batch)):
        d = batch.data[i]
        m = model if model_params is None else dataclasses.replace(
            model, plant=EhaParams.from_packed(model_params[i]))
        out.append(Residual(time=batch.time, psi=d[O_PSI1:O_PSI3 + 1].T, delta_hat=batch.signal("delta_hat")[i],
                            estimator=estimator, model=m, p_l=d[O_P1] - d[O_P2]))
    return out
