"""Figures people would rather look at than read (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from collections.abc import Sequence

from fdtde._util.figure import save_png, subplots
import numpy as np  # noqa: E402


def residual_figure(
    panels: Sequence[dict],
    mu: float,
    out: str | Path,
    *,
    title: str = "Lumped disturbance estimate against the threshold",
) -> None:
    """A figure like the paper's Fig. 3: δ̂ of each run against ``±μ``.

    Parameters
    ----------
    panels : sequence of dict
        Each with ``time``, ``delta_hat``, ``label`` and optional ``onset``,
        ``first_alarm``.
    mu : float
        The calibrated threshold.
    out : path
        PNG file, written atomically.
    title : str
        Figure title.
    """
    fig, axes = subplots(len(panels), 1, figsize=(9, 2.6 * len(panels)), sharex=True, squeeze=False)
    for ax, p in zip(axes[:, 0], panels):
        ax.plot(p["time"], p["delta_hat"], lw=0.6, color="tab:blue", label=r"$\hat\delta$ (TDE)")
        if "delta" in p:
            ax.plot(p["time"], p["delta"], lw=0.8, color="k", alpha=0.6, label=r"true $\delta$")
        ax.axhline(mu, color="tab:red", ls="--", lw=1, label=rf"$\pm\mu$ = {mu:.1f}")
        ax.axhline(-mu, color="tab:red", ls="--", lw=1)
        if p.get("onset") is not None:
            ax.axvline(p["onset"], color="tab:orange", lw=1, label=f"fault onset {p['onset']:g} s")
        if p.get("first_alarm") is not None:
            ax.axvline(
                p["first_alarm"], color="tab:green", ls=":", lw=1.5, label=f"first alarm {p['first_alarm']:.3f} s"
            )
        ax.set_ylabel(r"$\hat\delta$ [m/s$^3$]")
        ax.set_title(p["label"], fontsize=10, loc="left")
        ax.legend(loc="upper right", fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=11)
    save_png(fig, out, dpi=110)


def tracking_figure(time: np.ndarray, runs: Sequence[dict], out: str | Path) -> None:
    """Position against reference, tracking error and command of runs.

    Parameters
    ----------
    time : ndarray
        Sample times [s].
    runs : sequence of dict
        Each with ``y, y_d, u, label``.
    out : str or Path
        PNG file.
    """
    fig, axes = subplots(3, 1, figsize=(9, 7), sharex=True)
    for r in runs:
        axes[0].plot(time, r["y"] * 1e3, lw=0.8, label=r["label"])
        axes[1].plot(time, (r["y_d"] - r["y"]) * 1e3, lw=0.6, label=r["label"])
        axes[2].plot(time, r["u"], lw=0.6, label=r["label"])
    axes[0].plot(time, runs[0]["y_d"] * 1e3, "k--", lw=0.8, label="reference")
    axes[0].set_ylabel("position [mm]")
    axes[1].set_ylabel("error [mm]")
    axes[2].set_ylabel("command [V]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    save_png(fig, out, dpi=110)
