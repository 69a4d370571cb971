"""Figures of the controller comparison (paper's Figs. 3, 4, 5 and 11)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from fdtde._util.figure import save_png, subplots


if TYPE_CHECKING:  # pragma: no cover
    from fdtde.paper.compare import Comparison
    from fdtde.sim.simulate import SimBatch


def write_comparison_figures(
    cmp: "Comparison", out: str | Path, *, mu: float | None = None, paper_mu: float | None = None
) -> list[str]:
    """Figures like the paper's Figs. 3-5 and 11 for one scenario; returns the file names.

    Parameters
    ----------
    cmp : Comparison
        A comparison with its traces kept.
    out : str or Path
        Folder to write into.
    mu : float, optional
        Calibrated threshold for the residual figure (no residual figure without it).
    paper_mu : float, optional
        The paper's fixed threshold, drawn beside ``mu``.

    Returns
    -------
    list of str
    """
    out = Path(out)
    s = cmp.scenario
    names = []
    if cmp.traces:
        names.append(controllers_figure(cmp, out / f"fig_scenario{s}_controllers.png"))
    ftcs = {k: b for k, b in cmp.traces.items() if k.startswith("ftc")}
    if "ftc" in ftcs and mu is not None and paper_mu is not None:
        names.append(residual_panel_figure(ftcs["ftc"], mu, paper_mu, s, out / f"fig_scenario{s}_residual.png"))
    if ftcs:
        names.append(adaptive_gain_figure(ftcs, s, out / f"fig_scenario{s}_adaptive_gain.png"))
    return names


def controllers_figure(cmp: "Comparison", path: Path) -> str:
    """Position and reference, tracking error, command per controller (first seed): Figs. 4-5.

    Parameters
    ----------
    cmp : Comparison
        With traces.
    path : Path
        PNG file.

    Returns
    -------
    str
        File name.
    """
    fig, axes = subplots(3, 1, figsize=(9, 8), sharex=True)
    first = next(iter(cmp.traces.values()))
    t = first.time
    axes[0].plot(t, first.signal("y_d")[0] * 1e3, "k--", lw=1, label="reference")
    for name, b in cmp.traces.items():
        axes[0].plot(t, b.signal("x1")[0] * 1e3, lw=0.8, label=name)
        axes[1].plot(t, (b.signal("y_d")[0] - b.signal("x1")[0]) * 1e3, lw=0.7, label=name)
        axes[2].plot(t, b.signal("u")[0], lw=0.6, label=name)
    axes[0].set_ylabel("position [mm]")
    axes[1].set_ylabel("tracking error [mm]")
    axes[1].set_yscale("symlog", linthresh=1e-3)
    axes[2].set_ylabel("command u [V]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
    fig.suptitle(f"Scenario {cmp.scenario}, preset {cmp.preset}: tracking, error (symlog) and command")
    fig.tight_layout()
    return save_png(fig, path, dpi=100, tight=False)


def residual_panel_figure(batch: "SimBatch", mu: float, paper_mu: float, scenario: int, path: Path) -> str:
    """The FTC's δ̂ against the calibrated μ and the paper's μ = 150 (Fig. 3).

    Parameters
    ----------
    batch : SimBatch
        The FTC's runs.
    mu : float
        Calibrated threshold.
    paper_mu : float
        The paper's.
    scenario : int
        1 or 2.
    path : Path
        PNG file.

    Returns
    -------
    str
        File name.
    """
    fig, ax = subplots(figsize=(9, 3.2))
    t = batch.time
    ax.plot(t, batch.signal("delta_hat")[0], lw=0.6, label=r"$\hat\delta$ (FTC's TDE)")
    ax.plot(t, batch.signal("delta")[0], "k", lw=0.8, alpha=0.6, label=r"true $\delta$")
    for sign in (1, -1):
        ax.axhline(
            sign * mu, color="tab:red", ls="--", lw=1, label=rf"calibrated $\mu$ = {mu:.1f}" if sign > 0 else None
        )
        ax.axhline(
            sign * paper_mu,
            color="tab:gray",
            ls=":",
            lw=1,
            label=rf"paper's $\mu$ = {paper_mu:g}" if sign > 0 else None,
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\hat\delta$ [m/s$^3$]")
    ax.set_title(f"Scenario {scenario}: lumped disturbance estimate (Fig. 3)", fontsize=10)
    ax.legend(fontsize=7, ncol=4, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, path, dpi=100, tight=False)


def adaptive_gain_figure(batches: dict, scenario: int, path: Path) -> str:
    """Adaptive gain η̂ of the FTC variants (Fig. 11).

    Parameters
    ----------
    batches : dict of str to SimBatch
        FTC variants.
    scenario : int
        1 or 2.
    path : Path
        PNG file.

    Returns
    -------
    str
        File name.
    """
    fig, ax = subplots(figsize=(9, 3.2))
    for name, b in batches.items():
        ax.plot(b.time, b.signal("eta_hat")[0], lw=1, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\hat\eta$ [m/s$^3$]")
    ax.set_title(f"Scenario {scenario}: adaptive gain (Fig. 11)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, path, dpi=100, tight=False)
