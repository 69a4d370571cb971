"""``fdtde replay``: how would other controllers have done on this log?

``shadow``
    Each controller is fed the recorded measurements and reference sample by sample,
    through the same estimator (:func:`~fdtde.estimation.lumped_tde.residual_step`, with
    the *logged* command as the held input) and the same kernel dispatch as the
    simulator; its commands are compared with the logged command. Replaying the
    controller that produced a simulated log reproduces its command exactly (tested).
``twin``
    Each controller closes the loop on a model (the log's own, ``--preset``, or an
    identified preset), driven by the log's reference, with the part of the lumped
    disturbance that the log reveals and the model lacks: ``δ̂ − δ_model`` (δ̂ of the log,
    smoothed at zero phase over 50 ms to drop the TDE's own noise; ``δ_model`` the model's
    own friction, load and matched terms along the logged trajectory), injected as the
    load-pressure rate ``(δ̂ − δ_model)/g_a``. A leak in the log thus reaches the twin; the
    model's friction stays (the paper's FTC limit-cycles on this plant without it:
    measured 1.75 mm, 7.5 V RMS). Indices as in Table 2.

The reference derivatives come from the log's metadata when it was simulated, else
from a Savitzky–Golay differentiation of the logged ``y_d`` (zero phase, 0.1 s).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numba as nb
import numpy as np

from fdtde.control import make_controller
from fdtde.control.dispatch import controller_step
from fdtde.errors import UsageError
from fdtde.estimation.lumped_tde import N_ESTATE, ResidualEstimator, residual_step
from fdtde.model.fault import LeakageFault
from fdtde.model.params import Preset
from fdtde.residual import compute_residual, estimator_from_dict, model_of, uniform_period
from fdtde.run import Run
from fdtde.sim.scenarios import Scenario, SineReference
from fdtde.sim.simulate import simulate

MODES = ("shadow", "twin")
SMOOTH_S = 0.05


@nb.njit(cache=True)
def shadow_run(kernel_id: int, gains: np.ndarray, cs0: np.ndarray, model_p: np.ndarray,
               est: np.ndarray, y: np.ndarray, pl: np.ndarray, u_log: np.ndarray, ref: np.ndarray,
               tau: float) -> np.ndarray:
    """Commands a controller would have given on a recorded run (the logged ``u`` drove the plant)."""
    T = y.shape[0]
    out = np.empty(T)
    es = np.zeros(N_ESTATE)
    cs = cs0.copy()
    u_prev = 0.0
    for k in range(T):
        psi1, psi2, psi3, dhat = residual_step(es, est, model_p, y[k], pl[k], u_prev, tau)
        out[k] = controller_step(kernel_id, cs, gains, model_p, psi1, psi2, psi3, dhat, pl[k],
                                 ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], tau)
        u_prev = u_log[k]
    return out


def reference_of(run: Run, tau: float) -> np.ndarray:
    """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at the samples: exact from simulation metadata, else differentiated."""
    ref_md = run.metadata.get("reference")
    if isinstance(ref_md, dict) and ref_md.get("type") == "sine":
        sine = SineReference(amplitude=ref_md["amplitude_m"], frequency=ref_md["frequency_hz"],
                             phase=ref_md["phase_rad"], offset=ref_md["offset_m"])
        return np.ascontiguousarray(sine.derivatives(run.time))
    from scipy.signal import savgol_filter
    w = max(7, int(round(0.1 / tau)) | 1)
    yd = run["y_d"]
    return np.ascontiguousarray(np.stack([yd] + [savgol_filter(yd, w, 4, deriv=d, delta=tau)
                                                  for d in (1, 2, 3)], axis=1))


def replay(run: Run, controllers: Sequence[str], mode: str, *, preset: str | Preset | None = None,
           gains: dict | None = None, path: str | None = None) -> dict[str, Any]:
    """Replay ``run`` through ``controllers`` in ``mode``; returns indices and traces."""
    if mode not in MODES:
        raise UsageError(f"unknown replay mode {mode!r} (known: shadow, twin)")
    model = model_of(run, preset)
    tau = uniform_period(run, path)
    est_md = run.metadata.get("estimator")
    est = estimator_from_dict(est_md) if isinstance(est_md, dict) else ResidualEstimator()
    ref = reference_of(run, tau)
    pl = run["p1"] - run["p2"]
    out: dict[str, Any] = {"mode": mode, "model": model.name, "controllers": {}, "traces": {}}
    if mode == "shadow":
        for name in controllers:
            c = make_controller(name, gains)
            u = shadow_run(c.kernel_id, c.gains_vector(), c.initial_state(), model.plant.pack(),
                           est.settings(), np.ascontiguousarray(run["y"]), np.ascontiguousarray(pl),
                           np.ascontiguousarray(run["u"]), ref, tau)
            out["controllers"][name] = {"rms_effort_v": float(np.sqrt(np.mean(u ** 2))),
                                        "rms_command_diff_v": float(np.sqrt(np.mean((u - run["u"]) ** 2)))}
            out["traces"][name] = {"u": u}
        out["logged"] = {"rms_effort_v": float(np.sqrt(np.mean(run["u"] ** 2)))}
        return out
    res = compute_residual(run, preset=model, estimator=est, path=path)
    p = model.plant
    twin = model
    from scipy.signal import savgol_filter
    from fdtde.model.plant import true_lumped_disturbance
    # the log's δ̂ carries the TDE's own noise (RMS ~2 m/s³ per sample); injected raw, the
    # twin's TDE would see it twice. Smoothed at zero phase over SMOOTH_S it keeps the leak's step.
    win = max(5, int(round(SMOOTH_S / tau)) | 1)
    delta = savgol_filter(np.nan_to_num(res.delta_hat), win, 2)
    # what the model already produces along the logged trajectory is not injected again
    own = true_lumped_disturbance(np.column_stack([res.psi[:, 0], res.psi[:, 1], pl]), 0.0, p)
    w = (delta - own) / p.g_a                          # an extra δ enters as g_a·(pressure rate)
    w = np.concatenate([w[1:], w[-1:]])               # δ̂_k describes the period before sample k
    scen = Scenario(name="twin", fault=LeakageFault(ct0=0.0), duration=float(run.time[-1]))
    for name in controllers:
        b = simulate(twin, scen, seeds=[0], controller=make_controller(name, gains), estimator=est,
                     reference=ref, pressure_rate=w[None, :])
        e = b.signal("x1")[0] - ref[:, 0]
        u = b.signal("u")[0]
        out["controllers"][name] = {"rms_error_mm": float(np.sqrt(np.mean(e ** 2)) * 1e3),
                                    "rms_effort_v": float(np.sqrt(np.mean(u ** 2)))}
        out["traces"][name] = {"y": b.signal("x1")[0], "u": u}
    out["logged"] = {"rms_error_mm": float(np.sqrt(np.mean((run["y"] - run["y_d"]) ** 2)) * 1e3),
                     "rms_effort_v": float(np.sqrt(np.mean(run["u"] ** 2)))}
    return out


def replay_figure(run: Run, result: dict[str, Any], path) -> None:
    """Logged against replayed commands (shadow) or positions and commands (twin)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fdtde.io.atomic import atomic_output
    twin = result["mode"] == "twin"
    fig, axes = plt.subplots(2 if twin else 1, 1, figsize=(9, 6 if twin else 3.5), sharex=True, squeeze=False)
    t = run.time
    if twin:
        axes[0, 0].plot(t, run["y_d"] * 1e3, "k--", lw=0.8, label="reference")
        axes[0, 0].plot(t, run["y"] * 1e3, lw=0.8, label="logged")
        for name, tr in result["traces"].items():
            axes[0, 0].plot(t, tr["y"] * 1e3, lw=0.7, label=name)
        axes[0, 0].set_ylabel("position [mm]")
    ax = axes[-1, 0]
    ax.plot(t, run["u"], "k", lw=0.8, label="logged command")
    for name, tr in result["traces"].items():
        ax.plot(t, tr["u"], lw=0.6, label=name)
    ax.set_ylabel("command u [V]")
    ax.set_xlabel("time [s]")
    for a in axes[:, 0]:
        a.legend(fontsize=7, ncol=3)
        a.grid(alpha=0.3)
    fig.suptitle(f"replay ({result['mode']}, model {result['model']})", fontsize=10)
    fig.tight_layout()
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=100)
    plt.close(fig)
