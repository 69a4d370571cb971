"""The TDE residual of a recorded run: ψ and δ̂ from ``(y, P1, P2, u)``, offline.

It calls the same :func:`~fdtde.estimation.lumped_tde.residual_step` as the
simulated loop, so replaying a simulated log reproduces the in-loop δ̂ exactly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dataclasses import dataclass

import numpy as np

from fdtde._util.errors import InputError
from fdtde.estimation.lumped_tde import EstimatorState, ResidualEstimator
from fdtde.model.params import Preset
from fdtde.model.presets import load_preset, preset_from_dict
from fdtde.io.chunks import LogChunks
from fdtde.io.run import Run

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: the estimator's start-up transient [s]: statistics, alarms and fits ignore the samples before it
SETTLE_S = 1.0

#: sample periods may differ from the median by this fraction before a log is checked for stamp jitter
JITTER_TOLERANCE = 0.01
#: time stamps within this fraction of a period of a uniform grid are taken as jittered stamps of
#: samples taken on time (a logging thread's jitter); a missing or extra sample moves them by a period
STAMP_JITTER_MAX = 0.45


@dataclass
class Residual:
    """``time (T,)``, ``psi (T, 3)``, ``delta_hat (T,)``, ``p_l (T,)``, ``u (T,)`` and the settings that made them.

    A chunk of a longer record (:class:`ResidualStream`) also carries the record's sample period
    ``dt``. (The operating conditions a detection needs, which depend on the chunks before it, are
    the detection layer's: :class:`fdtde.detect.conditions.ConditionedResidual`.)
    """

    time: np.ndarray
    psi: np.ndarray
    delta_hat: np.ndarray
    estimator: ResidualEstimator
    model: Preset
    p_l: np.ndarray | None = None
    u: np.ndarray | None = None
    dt: float | None = None

    @property
    def period(self) -> float:
        """The sample period the residual was computed with [s] (else the median step; 1 for one sample)."""
        if self.dt is not None:
            return float(self.dt)
        return float(np.median(np.diff(self.time))) if self.time.size > 1 else 1.0

    def to_dataframe(self) -> pd.DataFrame:
        """Columns ``t, psi1, psi2, psi3, delta_hat``."""
        import pandas as pd  # imported on use: a detection does not need it

        return pd.DataFrame(
            {
                "t": self.time,
                "psi1": self.psi[:, 0],
                "psi2": self.psi[:, 1],
                "psi3": self.psi[:, 2],
                "delta_hat": self.delta_hat,
            }
        )


def estimator_of(run: Run | LogChunks, model: Preset | None = None, *, explicit: bool = False) -> ResidualEstimator:
    """The estimator to replay a log with.

    An explicitly chosen preset's ``[estimator]`` table first (it states the bench's command
    delay, which an identification found), else the estimator the log was made with (its
    ``estimator`` metadata), else the model preset's table, else the defaults.

    Parameters
    ----------
    run : Run
        A log.
    model : Preset, optional
        The preset it is replayed with.
    explicit : bool
        ``model`` was chosen by the user (``--preset``), not read from the log.

    Returns
    -------
    ResidualEstimator
    """
    if explicit and model is not None and model.estimator is not None:
        return ResidualEstimator.from_preset_table(model.estimator)
    md = run.metadata.get("estimator")
    if isinstance(md, dict):
        return ResidualEstimator.from_dict(md)
    return ResidualEstimator.from_preset_table(model.estimator if model is not None else None)


def resolve_estimator(
    chosen: "ResidualEstimator | dict | None", run: Run | LogChunks, model: Preset, *, explicit: bool = False
) -> ResidualEstimator:
    """The estimator to replay ``run`` with, given what the caller chose.

    Parameters
    ----------
    chosen : ResidualEstimator, dict or None
        An estimator (used as it is), some settings (:meth:`ResidualEstimator.with_overrides`: on top
        of :func:`estimator_of`'s and the model's ``[detection]`` table), or None (those).
    run : Run or LogChunks
        The log.
    model : Preset
        The preset it is replayed with.
    explicit : bool
        ``model`` was chosen by the user.

    Returns
    -------
    ResidualEstimator
    """
    if isinstance(chosen, ResidualEstimator):
        return chosen
    return replay_estimator(estimator_of(run, model, explicit=explicit), model, chosen)


def replay_estimator(loop: ResidualEstimator, model: Preset, changes: dict | None = None) -> ResidualEstimator:
    """The estimator a residual is replayed with: the loop's, the model's ``[detection]`` on top, then ``changes``.

    Parameters
    ----------
    loop : ResidualEstimator
        The estimator the log was made with (or its preset's ``[estimator]``).
    model : Preset
        The preset it is replayed with (its ``detection`` table: the replay's settings, not the loop's).
    changes : dict, optional
        A caller's settings (:meth:`ResidualEstimator.with_overrides`), on top of both.

    Returns
    -------
    ResidualEstimator
        ``loop`` itself when nothing changes.
    """
    merged = {**(model.detection or {}), **(changes or {})}
    return loop.with_overrides(merged) if merged else loop


def model_of(run: Run | LogChunks, preset: str | Preset | None = None) -> Preset:
    """The model to replay ``run`` with: an explicit preset, else the log's own, else ``paper``.

    Parameters
    ----------
    run : Run
        The log.
    preset : str or Preset, optional
        An explicit choice.

    Returns
    -------
    Preset
    """
    if isinstance(preset, Preset):
        return preset
    if preset is not None:
        return load_preset(preset)
    md = run.metadata.get("model") or run.metadata.get("preset")
    if isinstance(md, dict) and "plant" in md:
        return preset_from_dict(md, source="log metadata")
    return load_preset("paper")


def uniform_period(run: Run, path: str | None = None) -> float:
    """The sample period of ``run``, refusing logs that are not uniformly sampled.

    Parameters
    ----------
    run : Run
        The log.
    path : str, optional
        Named in errors.

    Returns
    -------
    float
        [s]

    Steps off the median by more than 1 % are accepted when every stamp lies within
    :data:`STAMP_JITTER_MAX` of a period of a straight line through them (samples taken on
    time, stamped with jitter); the period is then the line's slope.

    Raises
    ------
    InputError
        Fewer than 3 samples, or steps that are neither uniform nor stamp jitter.
    """
    if len(run) < 3:
        raise InputError(f"only {len(run)} samples; at least 3 are needed", path=path)
    d = np.diff(run.time)
    tau = float(np.median(d))
    recorded = run.metadata.get("sample_period_s")
    if isinstance(recorded, (int, float)) and abs(recorded - tau) <= 1e-9 * tau:
        tau = float(recorded)  # the exact period the run was sampled with
    worst = float(np.max(np.abs(d - tau)))
    if worst > JITTER_TOLERANCE * tau:
        k_idx = np.arange(len(run), dtype=float)
        slope, icpt = np.polyfit(k_idx, run.time - run.time[0], 1)
        dev = run.time - run.time[0] - (icpt + slope * k_idx)
        if float(np.max(np.abs(dev))) < STAMP_JITTER_MAX * slope:
            if isinstance(recorded, (int, float)) and abs(recorded - slope) <= 1e-6 * slope:
                return float(recorded)
            return float(slope)  # jittered stamps of uniformly taken samples
        k = int(np.argmax(np.abs(d - tau)))
        raise InputError(
            f"not uniformly sampled: step {d[k]:.6g} s at t = {run.time[k]:.6f} s "
            f"against a median of {tau:.6g} s (and not a stamp jitter of uniformly taken "
            "samples: a sample is missing or extra)",
            path=path,
        )
    return tau


def compute_residual(
    run: Run,
    *,
    preset: str | Preset | None = None,
    estimator: ResidualEstimator | dict | None = None,
    path: str | None = None,
) -> Residual:
    """ψ and δ̂ of a run.

    Parameters
    ----------
    run : Run
        A log with ``y, p1, p2, u``.
    preset : str or Preset, optional
        Model parameters; default the log's own (``model`` metadata), else ``paper``.
    estimator : ResidualEstimator or dict, optional
        SOED and ψ3 settings; default the log's own, else the defaults; a dict changes only those
        settings of the log's own (:func:`resolve_estimator`).
    path : str, optional
        Used in error messages.

    Returns
    -------
    Residual

    Raises
    ------
    InputError
        A log that is not uniformly sampled or too short.
    """
    model = model_of(run, preset)
    est = resolve_estimator(estimator, run, model, explicit=preset is not None)
    return ResidualStream(model, est, path=path).push(run)  # a record of one chunk


def _on_grid(t: np.ndarray, period: float) -> bool:
    """Whether stamps ``t`` lie within ``STAMP_JITTER_MAX`` of a grid of ``period`` (uniform, or jittered)."""
    dev = t - t[0] - np.arange(t.size) * period
    dev -= np.median(dev)
    return bool(np.max(np.abs(dev)) < STAMP_JITTER_MAX * period)


class ResidualStream:
    """ψ and δ̂ of a record that arrives in chunks: :func:`compute_residual` is a record of one chunk.

    The SOED, TDE and damping state is carried from chunk to chunk (a record cut anywhere gives
    the whole record's residual bit for bit, tests/test_stream.py); the first chunk sets the
    sample period (the recorded one when the stamps lie on its grid, else
    :func:`uniform_period`'s), and every later step, also across a boundary, is checked against it.

    Parameters
    ----------
    model : Preset
        The model.
    estimator : ResidualEstimator
        SOED and ψ3 settings.
    path : str, optional
        Named in errors.
    """

    def __init__(self, model: Preset, estimator: ResidualEstimator, *, path: str | None = None) -> None:
        self.model = model
        self.estimator = estimator
        self.path = path
        self.dt: float | None = None
        self._params = np.ascontiguousarray(model.plant.pack())
        self._state = EstimatorState()
        self._last_t: float | None = None
        self.samples = 0

    def _check(self, run: Run) -> None:
        t = run.time
        if self.dt is None:
            # the first chunk sets the period: the recorded one when the stamps lie on its grid (so
            # the period does not depend on where the record is cut), else uniform_period's
            recorded = run.metadata.get("sample_period_s")
            if isinstance(recorded, (int, float)) and recorded > 0 and t.size and _on_grid(t, float(recorded)):
                self.dt = float(recorded)
            else:
                self.dt = uniform_period(run, self.path)
            return
        if not t.size:
            return
        tt = np.concatenate([[self._last_t], t])
        steps = np.diff(tt)
        worst = np.abs(steps - self.dt)
        if float(worst.max()) > JITTER_TOLERANCE * self.dt:
            # stamps with jitter of samples taken on time lie within STAMP_JITTER_MAX of a line
            k = np.arange(tt.size, dtype=float)
            slope, icpt = np.polyfit(k, tt - tt[0], 1)
            if float(np.max(np.abs(tt - tt[0] - (icpt + slope * k)))) >= STAMP_JITTER_MAX * slope:
                j = int(np.argmax(worst))
                raise InputError(
                    f"not uniformly sampled: step {steps[j]:.6g} s at t = {t[j]:.6f} s against "
                    f"a period of {self.dt:.6g} s (and not a stamp jitter of uniformly taken "
                    "samples: a sample is missing or extra)",
                    path=self.path,
                )

    def push(self, run: Run) -> Residual:
        """The residual of the record's next chunk.

        Parameters
        ----------
        run : Run
            The chunk (its ``time`` is the record's time).

        Returns
        -------
        Residual
            With ``dt``.

        Raises
        ------
        InputError
            Time stamps that are not uniform (also across the boundary with the previous chunk).
        """
        self._check(run)
        pl = self.model.plant.load_pressure(run["p1"], run["p2"])
        assert self.dt is not None  # set by _check on the first chunk
        out = self.estimator.run_chunk(self._state, run["y"], pl, run["u"], params=self._params, dt=self.dt)
        res = Residual(
            time=run.time,
            psi=out[:, :3],
            delta_hat=out[:, 3],
            estimator=self.estimator,
            model=self.model,
            p_l=pl,
            u=np.asarray(run["u"], float),
            dt=self.dt,
        )
        if run.time.size:
            self._last_t = float(run.time[-1])
        self.samples += run.time.size
        return res
