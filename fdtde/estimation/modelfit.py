"""How much of a log's behaviour a preset's model explains: the pressure equation's R², chunk by chunk.

Every residual fdtde computes subtracts a model from the measurements; a model that cannot
describe the actuator (a servo valve fed from 16 MPa for a pump-driven cylinder) leaves a
residual that is mostly model error, and thresholds learned on it mean nothing. This module
measures that before anything is built on it, on the preset's **pressure equation** — the one
through which the input, the leakage and every hydraulic fault act, and whose error the TDE's
``δ̂`` carries times ``g_a``. It is written in the coordinates of the input, as the feedback
linearization inverts it: the flow the measured motion and pressures *needed* against the flow
the model's input law *gives* for the logged command, integrated over consecutive windows of
``window_s`` (so no noisy pressure is differentiated)::

    needed = P_L − P_L0 + h_b·I[P_L] + h_c·(y − y0) − h_d·Q_Li·(t − t0)
    given  = h_a·I[g(P_L, u)·u]

with the preset's own parameters (nothing is fitted), ``g = √(P_s − P_L·sign u)`` for a valve and
1 for a pump. The figure is ``R² = 1 − Σ(needed − given)² / Σ(needed − mean)²`` over every window
after ``settle_s``: 1 explains everything, 0 no better than a constant, and negative numbers
(the paper's preset on the real pump rig: about −10⁹) a model whose input law predicts flows the
actuator does not pass. (The same error over the variation of ``P_L`` alone, the plain
equation-error R², is negative even for a right model whenever the leakage and piston terms
nearly cancel the input's, as on the bench preset; measured in docs/bench-logs.md.)
:data:`FLOOR` is the calibration's refusal line.

The windows are cut on the record's samples, not on its chunks: a log read in chunks gives the
same figure as the whole log (tests/test_modelfit.py).
"""

from __future__ import annotations

import dataclasses

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fdtde.io.run import Run
from fdtde.model.params import EhaParams
from fdtde.model.plant import effective_commands, input_factor
from fdtde.estimation.residual import SETTLE_S

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.estimation.residual import Residual

#: below this R² a calibration is refused: the model's input law explains less than half of the
#: flow the healthy logs needed. Measured (docs/bench-logs.md): fdtde's presets on their own
#: simulations 0.87-1.0, the identified model of the real pump rig 0.9 on runs it was not fitted
#: on, the paper's valve preset on that rig about -1e7
FLOOR = 0.5
#: a log whose unexplained share (1 − R²) exceeds this many times the calibration's is marked
WORSE_FACTOR = 2.0
WINDOW_S = 0.5
#: a command within this share of ``u_max`` (either side) is at its limit
SATURATED = 0.98
#: a healthy log's command may sit at its limit in at most this share of its samples after settling
#: (healthy bench runs: 0 %; a warm day's limit cycle at pick-and-place's holds: 27-60 %)
MAX_AT_LIMIT = 0.05


def at_limit(u: np.ndarray, u_max: float) -> np.ndarray:
    """Where a command sits at its limit: ``|u|`` within ``1 − SATURATED`` of ``u_max``, either side.

    A clipped command sits there; one far beyond is in other units (a pump's rpm read as volts),
    not saturated.

    Parameters
    ----------
    u : ndarray
        Command.
    u_max : float
        Its limit.

    Returns
    -------
    ndarray of bool
    """
    au = np.abs(np.asarray(u, float))
    return (au >= SATURATED * u_max) & (au <= (2.0 - SATURATED) * u_max)


def share_at_limit(res: Any, u_max: float, *, settle_s: float = 1.0) -> float:
    """Share of a record's samples after ``settle_s`` whose command sits at its limit (:func:`at_limit`).

    Parameters
    ----------
    res : Run or Residual
        The record (its ``u``).
    u_max : float
        The command's limit.
    settle_s : float
        Samples before this time since the record's start are not counted [s].

    Returns
    -------
    float
        0 when the record has no sample after ``settle_s``.
    """
    u = np.asarray(res["u"] if isinstance(res, Run) else res.u, float)
    keep = res.time >= res.time[0] + settle_s if len(res.time) else np.zeros(0, bool)
    return float(np.count_nonzero(at_limit(u[keep], u_max)) / np.count_nonzero(keep)) if keep.any() else 0.0


@dataclass(frozen=True)
class ModelFit:
    """The pressure equation's R² over a record, and what it rests on.

    Attributes
    ----------
    r2 : float
        ``1 − SSE/SST`` (NaN when no window was complete).
    windows : int
        Windows of ``window_s`` it rests on.
    duration_s : float
        Seconds of log in those windows.
    sse, sst_sum, sst_sq : float
        The sums it is made of (``Σe²``, ``Σm``, ``Σm²`` of the measured ``m``), so figures of
        several logs pool exactly (:meth:`pooled`).
    n : int
        Samples in the sums.
    saturated : int
        Samples after settling whose command sits at its limit (``|u|`` within ``1 ±`` (1 − :data:`SATURATED`)
        of ``u_max``; a command far beyond it is in other units, not saturated).
    samples : int
        Samples after settling.
    """

    r2: float
    windows: int
    duration_s: float
    sse: float = 0.0
    sst_sum: float = 0.0
    sst_sq: float = 0.0
    n: int = 0
    saturated: int = 0
    samples: int = 0

    @property
    def saturated_share(self) -> float:
        """Share of the samples after settling with the command at its limit (0 when there are none)."""
        return self.saturated / self.samples if self.samples else 0.0

    @classmethod
    def from_sums(cls, sse: float, s: float, s2: float, n: int, windows: int, duration_s: float) -> "ModelFit":
        """The figure of the sums.

        Parameters
        ----------
        sse : float
            ``Σe²``.
        s, s2 : float
            ``Σm`` and ``Σm²`` of the measured side.
        n : int
            Samples.
        windows : int
            Windows.
        duration_s : float
            Seconds in the windows.

        Returns
        -------
        ModelFit
        """
        sst = s2 - s * s / n if n else 0.0
        r2 = float(1.0 - sse / sst) if sst > 0 else float("nan")
        return cls(r2=r2, windows=windows, duration_s=duration_s, sse=sse, sst_sum=s, sst_sq=s2, n=n)

    @classmethod
    def pooled(cls, fits: Iterable["ModelFit"]) -> "ModelFit":
        """One figure over several logs (their windows together)."""
        fs = list(fits)
        out = cls.from_sums(
            sum(f.sse for f in fs),
            sum(f.sst_sum for f in fs),
            sum(f.sst_sq for f in fs),
            sum(f.n for f in fs),
            sum(f.windows for f in fs),
            sum(f.duration_s for f in fs),
        )
        return dataclasses.replace(out, saturated=sum(f.saturated for f in fs), samples=sum(f.samples for f in fs))

    def worse_than(self, reference: float) -> bool:
        """Whether this log's unexplained share is :data:`WORSE_FACTOR` times ``reference``'s (an R²) or more."""
        if not np.isfinite(self.r2) or not np.isfinite(reference):
            return False
        return (1.0 - self.r2) > WORSE_FACTOR * max(1.0 - reference, 0.05)

    def to_dict(self) -> dict[str, float | int]:
        """JSON-ready: the figure and what it rests on."""
        return {"r2": self.r2, "windows": self.windows, "duration_s": self.duration_s}


def _window_sums(
    y: np.ndarray, pl: np.ndarray, u: np.ndarray, plant: EhaParams, tau: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Σe², Σm, Σm²`` of each window, one per row of ``(W, n)`` arrays: ``m`` the flow the motion and
    pressures needed, ``e`` its model error (each row's sums depend on that row alone)."""
    ue = effective_commands(u, plant)
    # exclusive integrals over each window: both sides are 0 at its first sample
    t = np.arange(y.shape[1]) * tau

    def integral(x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros((x.shape[0], 1)), np.cumsum(x[:, :-1], axis=1) * tau], axis=1)

    needed = pl - pl[:, :1] + plant.h_b * integral(pl) + plant.h_c * (y - y[:, :1]) - plant.h_d * plant.Q_Li * t
    given = plant.h_a * integral(input_factor(pl, ue, plant) * ue)
    e = needed - given
    return np.sum(e * e, axis=1), np.sum(needed, axis=1), np.sum(needed * needed, axis=1)


class ModelFitStream:
    """:func:`model_fit` of a record that arrives in chunks (runs, or residuals of them).

    A :class:`~fdtde.io.run.Run` chunk gives ``y`` and ``P_L`` from its chamber pressures; a
    :class:`~fdtde.estimation.residual.Residual` chunk (what a detection streams) its ``ψ1`` and
    ``p_l``: the figure of a log is the same within the SOED's tracking of ``y`` either way.

    Parameters
    ----------
    plant : EhaParams
        The model (its ``area_ratio`` makes ``P_L`` from the chamber pressures).
    settle_s : float
        Samples before this time since the record's start are not used [s].
    window_s : float
        Window length [s].
    """

    def __init__(self, plant: EhaParams, *, settle_s: float = 1.0, window_s: float = WINDOW_S) -> None:
        self.plant, self.settle_s, self.window_s = plant, float(settle_s), float(window_s)
        self._sums = [0.0, 0.0, 0.0]
        self._n = self._windows = 0
        self._saturated = self._samples = 0
        self._tau: float | None = None
        self._t0: float | None = None
        self._carry: list[np.ndarray] | None = None

    def _signals(self, chunk: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(chunk, Run):
            pl = self.plant.load_pressure(chunk["p1"], chunk["p2"])
            return chunk.time, np.asarray(chunk["y"], float), np.asarray(pl, float), np.asarray(chunk["u"], float)
        if chunk.p_l is None or chunk.u is None:
            raise ValueError("a residual without p_l and u cannot be checked against the model")
        return chunk.time, chunk.psi[:, 0], np.asarray(chunk.p_l, float), np.asarray(chunk.u, float)

    def push(self, chunk: Any) -> None:
        """Add the record's next chunk (a Run or a Residual)."""
        time, y, pl, u = self._signals(chunk)
        if not time.size:
            return
        if self._t0 is None:
            self._t0 = float(time[0])
        if self._tau is None:
            period = getattr(chunk, "dt", None)
            self._tau = float(period) if period else (float(np.median(np.diff(time))) if time.size > 1 else None)
        keep = time >= self._t0 + self.settle_s
        if not keep.any():
            return
        self._samples += int(np.count_nonzero(keep))
        self._saturated += int(np.count_nonzero(at_limit(u[keep], self.plant.u_max)))
        parts = [y[keep], pl[keep], u[keep]]
        if self._carry is not None:
            parts = [np.concatenate([c, p]) for c, p in zip(self._carry, parts)]
        if self._tau is None:
            self._carry = parts
            return
        w = max(10, int(round(self.window_s / self._tau)))
        full = parts[0].size // w
        if full:  # every complete window at once (a day at 1 kHz is 172 800 of them)
            y, pl, u = (p[: full * w].reshape(full, w) for p in parts)
            # added window by window in the record's order: the same sums however it is cut into chunks
            for a, b, c in zip(*(v.tolist() for v in _window_sums(y, pl, u, self.plant, self._tau))):
                self._sums[0] += a
                self._sums[1] += b
                self._sums[2] += c
            self._n += full * w
            self._windows += full
        self._carry = [p[full * w :] for p in parts]

    def result(self) -> ModelFit:
        """The figure of the chunks so far."""
        sse, s, s2 = self._sums
        fit = ModelFit.from_sums(sse, s, s2, self._n, self._windows, self._windows * self.window_s)
        return dataclasses.replace(fit, saturated=self._saturated, samples=self._samples)


def model_fit(
    chunks: Iterable[Any], plant: EhaParams, *, settle_s: float = 1.0, window_s: float = WINDOW_S
) -> ModelFit:
    """The pressure equation's R² of ``plant`` over a record read in chunks.

    Parameters
    ----------
    chunks : iterable of Run or Residual
        The record (a whole :class:`~fdtde.io.run.Run` is one chunk).
    plant : EhaParams
        The model (its ``area_ratio`` makes ``P_L`` from the chamber pressures).
    settle_s : float
        Samples before this time since the record's start are not used [s].
    window_s : float
        Window length [s].

    Returns
    -------
    ModelFit
    """
    stream = ModelFitStream(plant, settle_s=settle_s, window_s=window_s)
    for chunk in chunks:
        stream.push(chunk)
    return stream.result()


def limit_cycles(
    residuals: Sequence[Residual], labels: Sequence[str], *, settle_s: float = SETTLE_S
) -> list[dict[str, Any]]:
    """The records :func:`fdtde.calibration.fitting.check_model_fit` would refuse as limit cycles.

    A record whose command sits at its limit in more than
    :data:`~fdtde.estimation.modelfit.MAX_AT_LIMIT` of its samples after settling is not a healthy
    log to calibrate on (``fdtde calibrate`` refuses it).

    Parameters
    ----------
    residuals : sequence of Residual
        Healthy records.
    labels : sequence of str
        Each one's name.
    settle_s : float
        Settling time [s].

    Returns
    -------
    list of dict
        ``{"group", "share_at_limit"}`` per such record.
    """
    out = []
    for r, g in zip(residuals, labels):
        share = share_at_limit(r, r.model.plant.u_max, settle_s=settle_s)
        if share > MAX_AT_LIMIT:
            out.append({"group": g, "share_at_limit": share})
    return out
