"""``fdtde demo``: simulate, log, calibrate, detect and report, on built-in defaults."""

from __future__ import annotations

import json
import time as _time
from pathlib import Path
from typing import Any
from collections.abc import Callable


from fdtde._util.version import __version__
from fdtde._util.atomic import write_text_atomic
from fdtde.calibration.from_logs import calibrate
from fdtde.io.reader import load_log  # the demo reads its own logs back
from fdtde.io.mcap.writer import write_run
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import PAPER_CT0, make_scenario
from fdtde.sim.simulate import simulate
from fdtde.report.figures import residual_figure, tracking_figure

CALIBRATION_SEEDS = (1, 2)
RUNS = (  # name, scenario, C_t0, seed
    ("healthy-1", "healthy", None, 1),
    ("healthy-2", "healthy", None, 2),
    ("healthy-3", "healthy", None, 3),
    ("leak-5e-8", "leak-abrupt", 2 * PAPER_CT0, 4),
    ("leak-2.5e-8", "leak-abrupt", PAPER_CT0, 4),
)


def run_demo(
    out: str | Path = "reports/demo", *, preset: str = "paper", progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run the whole chain and write ``out/`` (logs, calibration, figures, summary).

    Parameters
    ----------
    out : str or Path
        Output folder.
    preset : str
        Plant preset.
    progress : callable, optional
        Called with a line of progress text.

    Returns
    -------
    dict
        The summary written to ``results.json``.
    """
    say = progress or (lambda msg: None)
    out = Path(out)
    logs = out / "logs"
    t0 = _time.perf_counter()
    p = load_preset(preset)
    from fdtde._util.jitcache import cache_is_cold
    from fdtde.sim.loop import closed_loop_serial  # a batch this small runs in one thread

    cold = cache_is_cold(closed_loop_serial)
    say(
        f"simulating {len(RUNS)} closed-loop runs of 30 s (preset {p.name}, FTC)"
        + (": the first run after install compiles the simulator first (about 10 s)" if cold else "")
    )
    scen = [make_scenario(s, ct0=ct) for _, s, ct, _ in RUNS]
    batch = simulate(p, scen, seeds=[seed for *_, seed in RUNS])
    paths = {}
    for i, (name, *_rest) in enumerate(RUNS):
        paths[name] = logs / f"{name}.mcap"
        write_run(batch.run(i), paths[name])
    say("calibrating mu on healthy-1 and healthy-2 (max-margin)")
    healthy = [load_log(paths["healthy-1"]), load_log(paths["healthy-2"])]
    cal = calibrate(healthy, detector="threshold")  # the paper's, as its Fig. 3
    cal.save(out / "calibration.json")
    say("calibrating the leakage detector (Ĉ_t, max-margin) on the same runs")
    cal_leak = calibrate(healthy, detector="leakage")
    cal_leak.save(out / "calibration-leakage.json")
    results, leakage, panels = {}, {}, []
    for name, label in (
        ("healthy-3", "healthy (unseen seed 3)"),
        ("leak-5e-8", "abrupt leak C_t0 = 5e-8 (twice the paper's), onset 6 s"),
        ("leak-2.5e-8", "abrupt leak C_t0 = 2.5e-8 (the paper's), onset 6 s"),
    ):
        say(f"detecting on {name}")
        run = load_log(paths[name])
        det = cal.evaluate(run, path=str(paths[name]))
        res = cal.residual(run)
        results[name] = det.to_dict()
        leakage[name] = cal_leak.evaluate(run, path=str(paths[name])).to_dict()
        panels.append(
            {
                "time": res.time,
                "delta_hat": res.delta_hat,
                "delta": run["delta"],
                "label": label,
                "onset": det.onset_s,
                "first_alarm": det.first_alarm_s,
            }
        )
    residual_figure(panels, cal.mu, out / "fig3_residual.png")
    i_h, i_f = 2, 3
    tracking_figure(
        batch.time,
        [
            {
                "y": batch.signal("x1")[i_h],
                "y_d": batch.signal("y_d")[i_h],
                "u": batch.signal("u")[i_h],
                "label": "healthy",
            },
            {
                "y": batch.signal("x1")[i_f],
                "y_d": batch.signal("y_d")[i_f],
                "u": batch.signal("u")[i_f],
                "label": "leak 5e-8",
            },
        ],
        out / "fig_tracking.png",
    )
    elapsed = _time.perf_counter() - t0
    summary = {
        "software_version": __version__,
        "preset": p.name,
        "mu": cal.mu,
        "calibration": cal.to_dict()["healthy"],
        "results": results,
        "leakage": {"mu": cal_leak.mu, "results": leakage},
        "elapsed_s": round(elapsed, 2),
    }
    write_text_atomic(out / "results.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "summary.md", _markdown(summary, cal.mu))
    say(f"wrote {out}/ in {elapsed:.1f} s")
    return summary


def _fmt(v: Any, unit: str = "") -> str:
    return "—" if v is None else f"{v:.3f}{unit}"


def _markdown(summary: dict, mu: float) -> str:
    r = summary["results"]
    cal = summary["calibration"]
    lines = [
        "# fdtde demo",
        "",
        f"Preset `{summary['preset']}`, proposed FTC in the loop, 30 s per run, 5 ms sampling, "
        "0.005 mm position quantization, noisy chamber pressures.",
        "",
        f"**Threshold** μ = {mu:.2f} m/s³ (max-margin: 1.2 × the largest healthy |δ̂| over "
        f"{cal['n_runs']} healthy runs, {cal['duration_s']:.0f} s, peak {cal['max_abs']:.2f}).",
        "",
        "| run | alarm | first alarm [s] | detection delay [s] | peak \\|δ̂\\| / μ after onset |",
        "|---|---|---|---|---|",
    ]
    for name, d in r.items():
        lines.append(
            f"| {name} | {'yes' if d['alarm'] else 'no'} | {_fmt(d['first_alarm_s'])} | "
            f"{_fmt(d['detection_delay_s'])} | {d['peak_over_mu']:.2f} |"
        )
    lines += [
        "",
        "![δ̂ against μ](fig3_residual.png)",
        "",
        "The paper's own fault, C_t0 = 2.5e-8, sits at the edge of what the plain threshold sees: "
        f"its peak residual after onset is {r['leak-2.5e-8']['peak_over_mu']:.2f} μ. "
        "Twice that size is caught right after the onset.",
        "",
        "**The leakage detector** (an online estimate Ĉ_t of the leak coefficient, calibrated on the "
        f"same two healthy runs, threshold {summary['leakage']['mu']:.3g} m³/(s·Pa½)):",
        "",
        "| run | alarm | detection delay [s] | estimated C_t at the end | true C_t0 |",
        "|---|---|---|---|---|",
    ]
    for (name, d), true in zip(summary["leakage"]["results"].items(), ("0", "5e-8", "2.5e-8")):
        lines.append(
            f"| {name} | {'yes' if d['alarm'] else 'no'} | {_fmt(d['detection_delay_s'])} | "
            f"{d['ct_hat']:.3g} ± {d['ct_hat_std']:.2g} | {true} |"
        )
    lines += [
        "",
        "![tracking](fig_tracking.png)",
        "",
        f"Generated by `fdtde demo` (fdtde {summary['software_version']}) in {summary['elapsed_s']} s.",
        "",
    ]
    return "\n".join(lines)
