"""Turn the JSON results of ``detect``, ``compare``, ``sweep`` and ``replay`` into report sections."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any
from collections.abc import Sequence

from fdtde._util.figure import save_png, subplots
import numpy as np  # noqa: E402

from fdtde._util.errors import InputError  # noqa: E402
from fdtde.report.html import Figure, Section  # noqa: E402


def kind_of(doc: Any) -> str:
    """``detect``, ``compare``, ``sweep`` or ``replay``, from the keys of a result document."""
    if isinstance(doc, dict):
        if "alarm" in doc and "first_alarm_s" in doc:
            return "detect"
        if "cells" in doc and "healthy" in doc:
            return "sweep"
        if "mode" in doc and "controllers" in doc:
            return "replay"
        if "scenario" in doc and "controllers" in doc:
            return "compare"
    raise ValueError("not a result of detect, compare, sweep or replay")


def load_results(paths: list[str]) -> dict[str, list[tuple[str, dict]]]:
    """Parse result files, grouped by kind; a bad file is a one-line :class:`InputError`."""
    out: dict[str, list[tuple[str, dict]]] = {}
    for p in paths:
        try:
            doc = json.loads(Path(p).read_text(encoding="utf-8"))
            kind = kind_of(doc)
        except FileNotFoundError:
            raise InputError("no such file", path=p) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"not a JSON file ({exc})", path=p) from None
        except ValueError as exc:
            raise InputError(str(exc), path=p) from None
        out.setdefault(kind, []).append((p, doc))
    return out


def detect_section(items: list[tuple[str, dict]], figdir: Path) -> Section:
    """Alarms per log, with the peak statistic against μ.

    Parameters
    ----------
    items : list of (str, dict)
        Result files and their parsed JSON.
    figdir : Path
        Folder for the section's figures.

    Returns
    -------
    Section
    """
    rows = [
        [
            Path(d["input"]).name,
            d.get("detector", "threshold"),
            "yes" if d["alarm"] else "no",
            d["first_alarm_s"],
            d["detection_delay_s"],
            d["peak_over_mu"],
            d.get("ct_hat"),
        ]
        for _, d in items
    ]
    fig, ax = subplots(figsize=(8, 0.4 * len(rows) + 1.8))
    names = [r[0] for r in rows]
    vals = [r[5] for r in rows]
    ax.barh(names, vals, color=["tab:red" if r[2] == "yes" else "tab:blue" for r in rows], label="peak / μ")
    ax.axvline(1.0, color="k", ls="--", lw=1, label="threshold μ")
    ax.set_xlabel("peak detector statistic after onset (or settling) / μ  [1]")
    ax.legend(fontsize=8)
    save_png(fig, figdir / "detect_peaks.png")
    return Section(
        "Detection",
        "One row per log: red bars raised an alarm.",
        ["log", "detector", "alarm", "first alarm [s]", "delay [s]", "peak / μ", "Ĉ_t [m³/(s·Pa½)]"],
        rows,
        [
            Figure(
                "detect_peaks.png",
                "Peak statistic over μ per log: a bar past the dashed "
                "line is an alarm; look for healthy logs close to it.",
            )
        ],
        csv="detect.csv",
    )


def compare_section(items: list[tuple[str, dict]], figdir: Path) -> Section:
    """Performance indices per controller and scenario, the paper's beside.

    Parameters
    ----------
    items : list of (str, dict)
        Result files and their parsed JSON.
    figdir : Path
        Folder for the section's figures.

    Returns
    -------
    Section
    """
    rows = []
    for _, d in items:
        for c, v in d["controllers"].items():
            rows.append(
                [
                    d["scenario"],
                    c,
                    v["rms_error_mm"],
                    v.get("paper_rms_error_mm"),
                    v["rms_effort_v"],
                    v.get("paper_rms_effort_v"),
                ]
            )
    fig, ax = subplots(figsize=(8, 3.5))
    labels = [f"sc.{r[0]} {r[1]}" for r in rows]
    ax.bar(np.arange(len(rows)) - 0.2, [r[2] for r in rows], 0.4, label="fdtde")
    ax.bar(np.arange(len(rows)) + 0.2, [r[3] or np.nan for r in rows], 0.4, label="paper (Table 2)")
    ax.set_xticks(range(len(rows)), labels, rotation=45, ha="right", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("RMS tracking error (index 1) [mm]")
    ax.legend(fontsize=8)
    save_png(fig, figdir / "compare_index1.png")
    return Section(
        "Controller comparison",
        "Indices of eq. (39); the paper's Table 2 where it has a value.",
        ["scenario", "controller", "index 1 [mm]", "paper [mm]", "index 2 [V]", "paper [V]"],
        rows,
        [
            Figure(
                "compare_index1.png",
                "Index 1 per controller (log scale): lower is better; compare each pair of bars with the paper's.",
            )
        ],
        csv="compare.csv",
    )


def sweep_section(items: list[tuple[str, dict]], figdir: Path) -> Section:
    """False alarms and delays of a sweep.

    Parameters
    ----------
    items : list of (str, dict)
        Result files and their parsed JSON.
    figdir : Path
        Folder for the section's figures.

    Returns
    -------
    Section
    """
    _, d = items[0]
    rows = [[h["controller"], h["detector"], h["hours"], h["false_alarms"], h["far_per_hour"]] for h in d["healthy"]]
    fig, ax = subplots(figsize=(8, 3.5))
    alphas = sorted({c["alpha"] for c in d["cells"]})
    a_ref = min(alphas, key=lambda a: abs(np.log(a / 8.0)))
    for det in sorted({c["detector"] for c in d["cells"]}):
        cells = sorted((c for c in d["cells"] if c["detector"] == det and c["alpha"] == a_ref), key=lambda c: c["ct0"])
        ax.plot(
            [c["ct0"] for c in cells],
            [c["median_delay_s"] if c["median_delay_s"] is not None else np.nan for c in cells],
            "o-",
            label=det,
        )
    ax.set_xscale("log")
    ax.set_xlabel("leak size C_t0 [m³/(s·Pa½)]")
    ax.set_ylabel("median detection delay [s]")
    ax.set_title(f"α = {a_ref:g} 1/s (missing points: more than half missed)", fontsize=9)
    ax.legend(fontsize=8)
    save_png(fig, figdir / "sweep_delay.png")
    return Section(
        "Detection sweep",
        "False alarms on held-out healthy hours at the operating threshold.",
        ["controller", "detector", "healthy hours", "false alarms", "per hour"],
        rows,
        [
            Figure(
                "sweep_delay.png",
                "Median delay against leak size: the lower and further left a "
                "detector's curve, the earlier and smaller the leaks it catches.",
            )
        ],
        csv="sweep.csv",
    )


def replay_section(items: list[tuple[str, dict]], figdir: Path) -> Section:
    """Replay indices per controller.

    Parameters
    ----------
    items : list of (str, dict)
        Result files and their parsed JSON.
    figdir : Path
        Folder for the section's figures.

    Returns
    -------
    Section
    """
    rows = []
    units = set()
    for p, d in items:
        unit = d.get("command_unit", "V")  # replay files written before the key say volts
        units.add(unit)
        k = unit.lower()
        for c, v in d["controllers"].items():
            rows.append(
                [
                    Path(p).name,
                    d["mode"],
                    c,
                    v.get("rms_error_mm"),
                    v.get(f"rms_command_diff_{k}"),
                    v.get(f"rms_effort_{k}"),
                    unit,
                ]
            )
    fig, ax = subplots(figsize=(8, 3.2))
    ax.bar([f"{r[2]} ({r[1]})" for r in rows], [r[5] for r in rows], label="RMS command")
    label = {"V": "valve command [V]", "rpm": "motor speed command [rpm]"}
    ax.set_ylabel("RMS " + (label.get(next(iter(units)), "command") if len(units) == 1 else "command (see the table)"))
    ax.legend(fontsize=8)
    save_png(fig, figdir / "replay_effort.png")
    return Section(
        "Replay",
        "How other controllers would have done on these logs.",
        ["result", "mode", "controller", "index 1 [mm]", "command diff", "index 2 (RMS command)", "command unit"],
        rows,
        [
            Figure(
                "replay_effort.png",
                "Control effort per replayed controller: a controller that "
                "tracks as well with less command is the better choice.",
            )
        ],
        csv="replay.csv",
    )


BUILDERS = {"detect": detect_section, "compare": compare_section, "sweep": sweep_section, "replay": replay_section}


def write_results_report(results: Sequence[str | Path], output: str | Path, title: str) -> tuple[Path, list[str]]:
    """One report folder from result JSON files of detect, compare, sweep and replay.

    Parameters
    ----------
    results : sequence of path
        ``--json`` outputs saved to files.
    output : path
        The report folder (swapped in atomically).
    title : str
        The report's title.

    Returns
    -------
    tuple
        The folder written and the section titles.
    """
    import tempfile

    from fdtde.report.html import write_report

    groups = load_results([str(p) for p in results])
    with tempfile.TemporaryDirectory() as figdir:
        sections = [BUILDERS[k](items, Path(figdir)) for k, items in groups.items()]
        out = write_report(
            output,
            title,
            sections,
            figures_dir=figdir,
            intro=f"{len(results)} result file(s): " + ", ".join(Path(p).name for p in results),
        )
    return Path(out), [s.title for s in sections]
