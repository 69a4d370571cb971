"""``fdtde preset``: list the shipped presets, or show one with the linearization of its bench plant."""

from __future__ import annotations

import argparse

from fdtde.cli.common import emit

NAME = "preset"
HELP = "list presets, or show one (parameters, and a bench plant's physics and linearization)"
DESCRIPTION = (
    "`fdtde preset list` names the shipped presets; `fdtde preset show NAME` (or a .toml path) "
    "prints its normalized parameters (Table 1), its sensors and, for a bench-grade preset, the "
    "physical parameters built from them and the plant linearized at the stated operating point "
    "beside the preset's values."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``fdtde preset``."""
    p.add_argument("action", choices=["list", "show"], help="list or show")
    p.add_argument("name", nargs="?", help="preset name or .toml path (show)")
    p.add_argument("--json", action="store_true", help="print it as JSON")


def run(args: argparse.Namespace) -> int:
    """List or show presets."""
    from fdtde._util.errors import UsageError
    from fdtde.model.presets import available_presets, load_preset

    if args.action == "list":
        names = available_presets()
        emit(args, {"presets": names}, "\n".join(names))
        return 0
    if not args.name:
        raise UsageError("fdtde preset show needs a preset name or path")
    p = load_preset(args.name)
    doc = p.to_dict()
    lines = [f"{p.name}: {p.description}", "plant (normalized, what controllers and estimators assume):"]
    lines += [f"  {k:10s} = {v if isinstance(v, str) else format(v, '.6g')}" for k, v in p.plant.to_dict().items()]
    lines += ["sensors:"] + [
        f"  {k:18s} = {', '.join(v) if isinstance(v, list) else format(v, '.6g')}"
        for k, v in p.sensors.to_dict().items()
    ]
    if p.bench is not None:
        phys = p.bench.physical(p.plant)
        lin = p.bench.linearized(p.plant)
        doc["bench_physical"], doc["bench_linearized"] = phys, lin
        lines += ["bench plant (simulated physics):"] + [f"  {k:15s} = {v:.6g}" for k, v in p.bench.to_dict().items()]
        lines += ["  physical: " + ", ".join(f"{k} = {v:.4g}" for k, v in phys.items())]
        lines += [f"linearized at y = 0, P1 = P2 = P_s/2, {p.bench.op_speed * 1e3:g} mm/s (against the preset):"]
        lines += [f"  {k:4s} = {v:.6g}   (preset {getattr(p.plant, k):.6g})" for k, v in lin.items()]
    if p.identification is not None:
        ident = p.identification
        lines += [f"identified from {len(ident.get('runs', []))} runs ({ident.get('method', '')}):"]
        for k, ci in dict(ident.get("ci95", {})).items():
            lines += [f"  {k:10s} 95 % interval [{ci[0]:.4g}, {ci[1]:.4g}]"]
        for k, v in dict(ident.get("held_out_r2", {})).items():
            lines += [f"  held-out R² {k}: {v:.3f}"]
        lines += [f"  not identified: {n}" for n in ident.get("not_identified", [])]
    emit(args, doc, "\n".join(lines))
    return 0
