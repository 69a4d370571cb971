"""What a valve plant's identification writes: its preset (TOML, with the intervals and the chosen terms
as comments) and its fit figure."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from fdtde._util.atomic import write_text_atomic
from fdtde.identification.identify import Identification
from fdtde.model.params import Preset


def write_preset(result: Identification, base: Preset, path: str | Path, source: str) -> Preset:
    """Write the identified preset (TOML, atomically); other parameters from ``base``.

    Parameters
    ----------
    result : Identification
        What :func:`identify` found.
    base : Preset
        The preset it was identified against.
    path : str or Path
        The ``.toml`` file to write.
    source : str
        The log's name, recorded in the file.

    Returns
    -------
    Preset
    """
    est = result.estimates
    plant = base.plant.replace(**est, overlap_v=float(result.terms.get("overlap_v", 0.0)))
    estimator = dict(base.estimator or {})
    estimator["command_delay"] = int(result.terms.get("delay_samples", 0))
    lines = [
        f"# Identified by `fdtde identify` from {source}",
        f"# base preset: {base.name}",
        "# 95 % intervals (OLS with a block-bootstrap floor):",
    ]
    lines += [f"#   {k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in result.ci95.items()]
    lines += ["# damping b = g_b + k_f + f_c identified; g_b = b - k_f - f_c with k_f, f_c from the base"]
    lines += [
        "# model terms beyond eq. (6) (pressure_lag_s given, the others chosen on held-out windows): "
        + (", ".join(f"{k} = {v}" for k, v in result.terms.items()) or "none")
    ]
    lines += [
        "#   (overlap_v goes to [plant], the delay to [estimator] command_delay; a spool lag, Coulomb"
        " friction, a viscous drift or a pressure-sensor lag are reported, not modelled by eq. (6))"
    ]
    if result.free_run:
        fr = result.free_run
        lines += [
            f"# free run over {fr['segments']} segments of {fr['segment_s']:g} s: median RMS error "
            f"y {fr['y_rms_m'] * 1e3:.4g} mm ({fr['y_relative']:.1%}), P_L {fr['p_l_rms_pa'] / 1e6:.4g} MPa "
            f"({fr['p_l_relative']:.1%})"
        ]
    if result.held_out_r2:
        lines += [
            f"# held-out R^2: mechanics {result.held_out_r2['mechanics']:.4f}, "
            f"hydraulics {result.held_out_r2['hydraulics']:.4f}"
        ]
    if result.refused:
        lines += ["# WRITTEN WITH --force: the identification was refused because"]
        lines += [f"#   {r}" for r in result.refused]
    lines += [
        f"# fit R^2: mechanics {result.r2['mechanics']:.4f}, hydraulics {result.r2['hydraulics']:.4f}",
        'name = "identified"',
        f'description = "identified from {Path(source).name}'
        + (" (REFUSED, written with --force)" if result.refused else "")
        + '"',
        "",
        "[plant]",
    ]
    # the identified model is the normalized eq. (6) (a bench's physics are not identified)
    lines += [
        f"{k} = {('eq6' if v == 'bench' else v)!r}" if k == "kind" else f"{k} = {v!r}"
        for k, v in plant.to_dict().items()
    ]
    lines += ["", "[sensors]"] + [f"{k} = {v!r}" for k, v in base.sensors.to_dict().items()]
    lines += ["", "[estimator]"] + [f"{k} = {v!r}" for k, v in estimator.items()]
    if base.detection:
        lines += ["", "[detection]"] + [f"{k} = {v!r}" for k, v in base.detection.items()]
    for name, table in (base.controllers or {}).items():
        lines += ["", f"[controllers.{name}]"] + [f"{k} = {v!r}" for k, v in table.items()]
    write_text_atomic(path, "\n".join(lines) + "\n")
    return replace(base, name="identified", plant=plant, bench=None, estimator=estimator)


def fit_figure(result: Identification, path: str | Path) -> None:
    """Measured against fitted acceleration and load-pressure rate (fit quality).

    Parameters
    ----------
    result : Identification
        What :func:`identify` found.
    path : str or Path
        The PNG file to write.
    """
    from fdtde._util.figure import save_png, subplots

    f = result.fit
    fig, axes = subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(f["time"], f["acc"] * 1e3, ".", ms=1, label="measured y − y0")
    axes[0].plot(f["time"], f["acc_fit"] * 1e3, ".", ms=1, label=f"fit, R² = {result.r2['mechanics']:.4f}")
    axes[0].set_ylabel("y − y0 in each window [mm]")
    axes[1].plot(f["time"], f["dpl"] / 1e6, ".", ms=1, label="measured P_L − P_L0")
    axes[1].plot(f["time"], f["dpl_fit"] / 1e6, ".", ms=1, label=f"fit, R² = {result.r2['hydraulics']:.4f}")
    axes[1].set_ylabel("P_L − P_L0 in each window [MPa]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("Identification fit: mechanics (top) and hydraulics (bottom) of eq. (6)")
    save_png(fig, path, dpi=100)
