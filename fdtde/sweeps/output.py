"""Write sweep results: tables (CSV or Parquet) and figures (heatmaps, trade-off curves)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from fdtde._util.figure import save_png, subplots
import numpy as np  # noqa: E402

from fdtde._util.atomic import atomic_output  # noqa: E402
from fdtde.io.series import output_format  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.sweeps.runner import SweepResult


def check_output_path(path: str | Path) -> None:
    """Refuse an output that cannot be written, before any work (its extension names the format)."""
    output_format(path, (".csv", ".parquet"))


def write_outputs(
    result: "SweepResult", *, output: str | Path | None, figures: str | Path | None, command: str
) -> dict:
    """Tables, figures, ``sweep.json`` and the Markdown report of a sweep; returns the JSON document.

    Parameters
    ----------
    result : SweepResult
        A finished sweep.
    output : path, optional
        The cells table (``.csv`` or ``.parquet``); healthy and trade-off tables beside it.
    figures : path, optional
        Folder for heatmaps, the trade-off curve, ``sweep.json`` and ``README.md``.
    command : str
        The command line, recorded in the report.

    Returns
    -------
    dict
        ``result.to_dict()`` plus the files written.
    """
    import json

    from fdtde._util.atomic import write_text_atomic

    doc = result.to_dict()
    if output:
        doc["tables"] = write_tables(result, output)
    if figures:
        Path(figures).mkdir(parents=True, exist_ok=True)
        doc["figures"] = heatmaps(result, figures) + [tradeoff_figure(result, figures)]
        write_text_atomic(Path(figures) / "sweep.json", json.dumps(doc, indent=2, default=float) + "\n")
        write_text_atomic(Path(figures) / "README.md", markdown_report(result, command))
    return doc


def write_tables(result: "SweepResult", path: str | Path) -> list[str]:
    """``path`` holds the cells; ``<stem>.healthy<ext>`` and ``<stem>.tradeoff<ext>`` beside it.

    Parameters
    ----------
    result : SweepResult
        A finished sweep.
    path : str or Path
        ``.csv`` or ``.parquet``.

    Returns
    -------
    list of str
        Files written.
    """
    import pandas as pd  # here: 0.3-0.5 s to import, which a sweep does on a thread meanwhile

    path = Path(path)
    written = []
    for suffix, rows in (("", result.cells), (".healthy", result.healthy), (".tradeoff", result.tradeoff)):
        target = path.with_name(path.stem + suffix + path.suffix)
        df = pd.DataFrame(rows)
        with atomic_output(target, "wb") as fh:
            if path.suffix.lower() == ".parquet":
                df.to_parquet(fh, index=False)
            else:  # a few hundred rows: pandas formats them well enough
                fh.write(df.to_csv(index=False).encode())
        written.append(str(target))
    return written


def _grid(cells: list[dict], key: str, alphas: list[float], ct0s: list[float]) -> np.ndarray:
    g = np.full((len(alphas), len(ct0s)), np.nan)
    for c in cells:
        v = c[key]
        if v is None:
            v = np.inf
        g[alphas.index(c["alpha"]), ct0s.index(c["ct0"])] = v
    return g


def heatmaps(result: "SweepResult", out: str | Path) -> list[str]:
    """One PNG per controller: median delay and miss rate over α × C_t0, a column per detector.

    Parameters
    ----------
    result : SweepResult
        A finished sweep.
    out : str or Path
        Folder.

    Returns
    -------
    list of str
        File names written.
    """
    cfg = result.config
    alphas, ct0s = list(cfg["alphas"]), list(cfg["ct0s"])
    names = []
    for ctrl in cfg["controllers"]:
        dets = cfg["detectors"]
        fig, axes = subplots(2, len(dets), figsize=(4.2 * len(dets), 7), squeeze=False)
        for j, det in enumerate(dets):
            cells = [c for c in result.cells if c["controller"] == ctrl and c["detector"] == det]
            for i, (key, label, cmap) in enumerate(
                (("median_delay_s", "median delay [s]", "viridis_r"), ("miss_rate", "miss rate", "magma_r"))
            ):
                g = _grid(cells, key, alphas, ct0s)
                finite = np.where(np.isfinite(g), g, np.nan)
                vmax = np.nanmax(finite) if np.isfinite(finite).any() else 1.0
                shown = np.where(np.isinf(g), vmax, g)
                ax = axes[i, j]
                im = ax.imshow(
                    shown,
                    origin="lower",
                    aspect="auto",
                    cmap=cmap,
                    vmin=0,
                    vmax=1.0 if key == "miss_rate" else max(vmax, 1e-3),
                )
                top = 1.0 if key == "miss_rate" else max(vmax, 1e-3)
                for a in range(len(alphas)):
                    for c in range(len(ct0s)):
                        v = g[a, c]
                        txt = "miss" if np.isinf(v) else ("" if np.isnan(v) else f"{v:.2g}")
                        light = np.isfinite(v) and v < 0.5 * top  # light end of both colormaps
                        ax.text(c, a, txt, ha="center", va="center", fontsize=6, color="k" if light else "w")
                ax.set_xticks(range(len(ct0s)), [f"{c:.1e}" for c in ct0s], rotation=60, fontsize=6)
                ax.set_yticks(range(len(alphas)), [f"{a:g}" for a in alphas], fontsize=6)
                ax.set_xlabel(r"$C_{t0}$ [m$^3$/(s Pa$^{1/2}$)]")
                ax.set_ylabel(r"$\alpha$ [1/s]")
                ax.set_title(f"{det}: {label}", fontsize=9)
                fig.colorbar(im, ax=ax, fraction=0.046, label=label)
        fig.suptitle(
            f"{ctrl}: at {cfg['target_far_per_hour']:g} false alarms per healthy hour "
            '("miss": more than half the runs undetected)',
            fontsize=10,
        )
        names.append(save_png(fig, Path(out) / f"heatmap_{ctrl}.png", dpi=100))
    return names


def tradeoff_figure(result: "SweepResult", out: str | Path) -> str:
    """Median delay against measured false-alarm rate, one curve per (controller, detector).

    Parameters
    ----------
    result : SweepResult
        A finished sweep.
    out : str or Path
        Folder.

    Returns
    -------
    str
        File name written.
    """
    fig, ax = subplots(figsize=(7, 4.5))
    ref = None
    for ctrl in result.config["controllers"]:
        for det in result.config["detectors"]:
            rows = [t for t in result.tradeoff if t["controller"] == ctrl and t["detector"] == det]
            ref = rows[0]
            far = [max(t["far_per_hour"], 1e-4) for t in rows]
            delay = [t["median_delay_s"] if t["median_delay_s"] is not None else np.nan for t in rows]
            ax.plot(far, delay, "o-", label=f"{ctrl} / {det}")
    ax.set_xscale("log")
    ax.set_xlabel("measured false alarms per healthy hour (0 plotted at 1e-4)")
    ax.set_ylabel("median detection delay [s] (missing: more than half missed)")
    if ref:
        ax.set_title(
            f"Trade-off at α = {ref['alpha']:g}, C_t0 = {ref['ct0']:.2g}: thresholds calibrated "
            "for 10 ... 0.001 alarms/h",
            fontsize=9,
        )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_png(fig, Path(out) / "tradeoff.png", dpi=100)


def _tradeoff_section(result: "SweepResult") -> list[str]:
    """The report's trade-off table at the reference cell: target, measured rate, delay, misses."""
    from fdtde.report.markdown import fmt, md_table

    ref = result.tradeoff[0] if result.tradeoff else None
    if not ref:
        return []
    return [
        f"## Trade-off at α = {ref['alpha']:g}, C_t0 = {ref['ct0']:.3g}",
        "",
        "Each row: the threshold calibrated for the target rate, the rate measured on the "
        "held-out healthy hours, and the median delay (— : more than half the runs missed).",
        "",
        md_table(
            [
                "controller",
                "detector",
                "target per hour",
                "measured per hour",
                "false alarms",
                "median delay [s]",
                "miss rate",
            ],
            [
                [
                    t["controller"],
                    t["detector"],
                    fmt(t["target_far_per_hour"]),
                    fmt(t["far_per_hour"]),
                    t["false_alarms"],
                    fmt(t["median_delay_s"]),
                    fmt(t["miss_rate"]),
                ]
                for t in result.tradeoff
            ],
        ),
        "",
    ]


def markdown_report(result: "SweepResult", command: str) -> str:
    """README.md of a sweep's figures folder: what was run and what it found.

    Parameters
    ----------
    result : SweepResult
        A finished sweep.
    command : str
        The command line that ran it.

    Returns
    -------
    str
    """
    from fdtde.report.markdown import fmt, md_table

    cfg = result.config
    lines = [
        "# Detection sweep",
        "",
        f"Generated by `{command}`.",
        "",
        f"Preset `{cfg['preset']}`, controllers {', '.join(cfg['controllers'])}, "
        f"{cfg['n_seeds']} faulty runs per cell (fault at {cfg['onset_s']:g} s of {cfg['duration_s']:g} s), "
        f"nuisance {'on' if cfg['nuisance'] else 'off'}"
        f"{' (controllers keep the nominal model)' if cfg.get('mismatch') else ''}; thresholds "
        f"calibrated by a generalized Pareto fit on {cfg['healthy_hours']:g} healthy hours per "
        f"controller for {cfg['target_far_per_hour']:g} false alarms per hour, false alarms "
        "counted on as many held-out healthy hours and in the pre-fault segments.",
        "",
        "## False alarms at the operating threshold",
        "",
        md_table(
            ["controller", "detector", "healthy hours", "false alarms", "per hour", "runs with an alarm", "threshold"],
            [
                [
                    h["controller"],
                    h["detector"],
                    fmt(h["hours"]),
                    h["false_alarms"],
                    fmt(h["far_per_hour"]),
                    fmt(h["runs_with_alarm"]),
                    fmt(h["threshold"])
                    + (" **not trusted: heavy tail** (calibrate's pot rule)" if h.get("threshold_refused") else ""),
                ]
                for h in result.healthy
            ],
        ),
        "",
    ]
    lines += _tradeoff_section(result)
    lines += [
        "## Smallest C_t0 detected in at least 95 % of runs within 5 s",
        "",
        md_table(
            ["controller", "detector", "α [1/s]", "smallest C_t0"],
            [
                [
                    s_["controller"],
                    s_["detector"],
                    fmt(s_["alpha"]),
                    fmt(s_["smallest_ct0"]) if s_["smallest_ct0"] else "none in the grid",
                ]
                for s_ in result.smallest_ct0
            ],
        ),
        "",
    ]
    lines += [
        "## Figures",
        "",
        "Median delay and miss rate over α × C_t0 at the operating threshold; a cell reads "
        "'miss' when more than half of its runs went undetected:",
        "",
    ]
    lines += [f"![heatmap {c}](heatmap_{c}.png)" for c in cfg["controllers"]]
    lines += [
        "",
        "Median delay against the measured false-alarm rate, thresholds calibrated for "
        "10, 1, 0.1, 0.01 and 0.001 alarms per hour:",
        "",
        "![trade-off](tradeoff.png)",
        "",
    ]
    if result.failures:
        lines += ["## Failed chunks", ""] + [f"* {f}" for f in result.failures] + [""]
    return "\n".join(lines)
