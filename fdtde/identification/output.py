"""What an identification writes: a valve plant's preset file and fit figure (:func:`write_preset`,
:func:`fit_figure`), a pump circuit's preset (:func:`pump_preset`) and any preset as TOML
(:func:`preset_toml`), with the intervals and the chosen terms as comments."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from fdtde._util.atomic import write_text_atomic
from fdtde.identification.identify import Identification
from fdtde.identification.pump import FRICTION_V, PumpIdentification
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


def pump_preset(result: PumpIdentification, base: Preset, *, name: str, description: str, source: str) -> Preset:
    """The preset of an identified pump-controlled EHA: the identified terms over ``base``'s stated assumptions.

    From the identification: ``h_a, h_c, h_b``, ``Q_Li = q/h_d``, ``area_ratio``, the friction
    (``g_b = b_A·g_a``, ``f_c = c_A·g_a``, ``friction_v``) and the command delay (the
    ``[estimator]``'s ``command_delay``). From ``base``, as assumptions the runs cannot check:
    ``g_a`` (the moving mass), ``k_t`` (the pump's flow per unit of input, which with ``h_a`` sets
    ``h_d``), ``P_s`` (relief), ``u_max``, ``stroke``, ``charge_p`` and the sensors. The load of
    each level is not in ``[plant]`` (the TDE lumps it); ``[identification]`` lists it.

    Parameters
    ----------
    result : PumpIdentification
        A trusted identification.
    base : Preset
        A ``kind = "pump"`` preset holding the assumptions.
    name, description, source : str
        The new preset's name, description and provenance.

    Returns
    -------
    Preset
    """
    from dataclasses import replace

    e = result.estimates
    p = base.plant
    h_d = e["h_a"] / p.k_t
    plant = p.replace(
        kind="pump",
        h_a=e["h_a"],
        h_c=e["h_c"],
        h_b=max(e["h_b"], 0.0),
        Q_Li=e["q"] / h_d,
        area_ratio=e["area_ratio"],
        g_b=e["b_A"] * p.g_a,
        f_c=max(e["c_A"], 0.0) * p.g_a,
        friction_v=FRICTION_V,
        k_f=0.0,
        F_ext=0.0,
        load_k=0.0,
        load_y=e["load_y"],
    )
    tau = base.sensors.sample_period
    estimator = dict(base.estimator or {}) | {"command_delay": int(round(e["delay_s"] / tau))}
    ident = {
        "method": "fdtde.identification.pump: hydraulics in integral form, mechanics as a force balance, "
        "every choice on leave-one-run-out R²",
        "runs": list(result.runs),
        "input": result.input,
        "held_out_r2": dict(result.held_out_r2),
        "ci95": {k: list(v) for k, v in result.ci95.items()},
        "estimates": dict(result.estimates),
        "loads_per_level": {
            lvl: {"F_ext": v["F_A"] * p.g_a, "load_k": v["k_A"] * p.g_a, "runs": v["runs"]}
            for lvl, v in result.loads.items()
        },
        "not_identified": list(result.not_identified),
        "assumed": {
            "g_a": f"{p.g_a:.6g} (from base preset {base.name!r}: not identified from these runs)",
            "k_t": f"{p.k_t:.6g} (pump flow per unit of input, from {base.name!r}: sets h_d, the unit of C_t)",
        },
    }
    return replace(
        base,
        name=name,
        description=description,
        source=source,
        plant=plant,
        estimator=estimator,
        identification=ident,
    )


def preset_toml(preset: Preset, header: str = "") -> str:
    """A preset as TOML text (what :func:`fdtde.model.presets.load_preset` reads back).

    Parameters
    ----------
    preset : Preset
        The preset.
    header : str
        Comment lines to open the file with.

    Returns
    -------
    str
    """
    import json

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(float(v)) if isinstance(v, float) else str(v)
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        raise TypeError(f"cannot write {v!r} to TOML")

    def table(name: str, d: dict[str, Any], lines: list[str]) -> None:
        flat = {k: v for k, v in d.items() if not isinstance(v, dict)}
        lines += ["", f"[{name}]"] + [f"{k} = {val(v)}" for k, v in flat.items()]
        for k, v in d.items():
            if isinstance(v, dict):
                table(f'{name}."{k}"' if not k.isidentifier() else f"{name}.{k}", v, lines)

    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    lines += [f"name = {val(preset.name)}", f"description = {val(preset.description)}"]
    table("plant", preset.plant.to_dict(), lines)
    table("sensors", preset.sensors.to_dict(), lines)
    if preset.estimator:
        table("estimator", dict(preset.estimator), lines)
    if preset.controllers:
        for k, v in preset.controllers.items():
            table(f"controllers.{k}", dict(v), lines)
    if preset.identification:
        table("identification", dict(preset.identification), lines)
    return "\n".join(lines) + "\n"
