"""What a replay returns (:class:`Replay`) and its figure (:func:`replay_figure`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fdtde.io.run import Run


@dataclass(frozen=True)
class Replay:
    """Indices of each controller replayed on a log, and their traces.

    Attributes
    ----------
    mode : {"shadow", "twin"}
        How the log was replayed (see the module docstring).
    model : str
        Name of the model preset.
    controllers : dict of str to dict
        Per controller: ``rms_effort_<unit>`` and ``rms_command_diff_<unit>`` (shadow) or
        ``rms_error_mm`` (twin), ``<unit>`` the command's: ``v`` on a valve, ``rpm`` on a pump.
    logged : dict
        The same indices of the logged run.
    time : ndarray, shape (T,)
        Sample times [s].
    traces : dict of str to dict of ndarray
        Per controller: ``u`` (and ``y`` in twin mode).
    """

    mode: str
    model: str
    controllers: dict[str, dict[str, float]]
    logged: dict[str, float]
    time: np.ndarray
    traces: dict[str, dict[str, np.ndarray]]
    command_unit: str = "V"

    @property
    def effort_key(self) -> str:
        """``rms_effort_v`` or ``rms_effort_rpm``: the RMS command's key in :attr:`controllers`."""
        return f"rms_effort_{self.command_unit.lower()}"

    @property
    def diff_key(self) -> str:
        """``rms_command_diff_v`` or ``_rpm``: the shadow replay's RMS command difference's key."""
        return f"rms_command_diff_{self.command_unit.lower()}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: mode, model, the command's unit, indices per controller and of the log (no traces)."""
        return {
            "mode": self.mode,
            "model": self.model,
            "command_unit": self.command_unit,
            "controllers": self.controllers,
            "logged": self.logged,
        }

    def to_dataframe(self) -> pd.DataFrame:
        """Traces as columns ``t, <controller>_u`` (and ``<controller>_y`` in twin mode)."""
        d: dict[str, np.ndarray] = {"t": self.time}
        for name, tr in self.traces.items():
            d.update({f"{name}_{k}": v for k, v in tr.items()})
        return pd.DataFrame(d)


def replay_figure(run: Run, result: Replay, path: str | Path) -> None:
    """Logged against replayed commands (shadow) or positions and commands (twin).

    Parameters
    ----------
    run : Run
        The log that was replayed.
    result : Replay
        What :func:`replay` returned.
    path : str or Path
        The PNG file to write.
    """
    from fdtde._util.figure import save_png, subplots

    twin = result.mode == "twin"
    fig, axes = subplots(2 if twin else 1, 1, figsize=(9, 6 if twin else 3.5), sharex=True, squeeze=False)
    t = run.time
    if twin:
        axes[0, 0].plot(t, run["y_d"] * 1e3, "k--", lw=0.8, label="reference")
        axes[0, 0].plot(t, run["y"] * 1e3, lw=0.8, label="logged")
        for name, tr in result.traces.items():
            axes[0, 0].plot(t, tr["y"] * 1e3, lw=0.7, label=name)
        axes[0, 0].set_ylabel("position [mm]")
    ax = axes[-1, 0]
    ax.plot(t, run["u"], "k", lw=0.8, label="logged command")
    for name, tr in result.traces.items():
        ax.plot(t, tr["u"], lw=0.6, label=name)
    ax.set_ylabel(f"command u [{result.command_unit}]")
    ax.set_xlabel("time [s]")
    for a in axes[:, 0]:
        a.legend(fontsize=7, ncol=3)
        a.grid(alpha=0.3)
    fig.suptitle(f"replay ({result.mode}, model {result.model})", fontsize=10)
    save_png(fig, path, dpi=100)
