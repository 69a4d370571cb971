"""The sampled-data closed loop on the bench-grade plant (:mod:`fdtde.model.bench`).

The same estimator (:func:`~fdtde.estimation.lumped_tde.residual_step`) and controller
kernels as :mod:`fdtde.sim.loop`, on the five-state bench plant, with the bench's sensors:
each chamber pressure seen through a first-order lag, with a per-day bias and white noise;
the command reaching the valve ``delay`` periods after the one logged. Output layout is
:data:`fdtde.sim.loop.SIGNALS`; ``x3`` is ``P1 − P2`` and ``delta`` the lumped disturbance the
normalized model would need (``v_true − v_model`` is not defined for this plant: NaN).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from fdtde._util.twin import renamed
from fdtde.control.dispatch import controller_step
from fdtde.estimation.lumped_tde import N_ESTATE, residual_step
from fdtde.model.bench import B_A, B_FEXT, B_M, B_PS, apply_bench_faults, bench_rk4
from fdtde.model.faults import K_PBIAS, any_active, drift_offset, level
from fdtde.model.fault import leakage_coefficient
from fdtde.model.sensors import quantize
from fdtde.sim.loop import put, record_sample


#: the bench loop's carry per run: plant state (5), lagged pressures, the last two commands,
#: load step taken, estimator state
BC_PF1, BC_PF2, BC_U, BC_UPREV, BC_STEP, BC_ES = 5, 6, 7, 8, 9, 10
N_BCARRY = BC_ES + N_ESTATE


def bench_initial_carry(x0: np.ndarray) -> np.ndarray:
    """The carry of :func:`bench_closed_loop` at the runs' start from initial plant states ``x0 (n, 5)``."""
    c = np.zeros((x0.shape[0], N_BCARRY))
    c[:, :5] = x0
    c[:, BC_PF1] = x0[:, 2]
    c[:, BC_PF2] = x0[:, 3]
    return c


@nb.njit(cache=True, parallel=True)
def bench_closed_loop(
    kernel_id,
    bench_p,
    model_p,
    fault,
    load_step,
    carry,
    ref,
    noise,
    bias,
    quantum,
    tau,
    substeps,
    lag_s,
    delay,
    est_settings,
    gains,
    cs0,
    out,
    cs_out,
    faults,
    k0,
):
    """Run ``n`` closed loops on the bench plant for ``T = ref.shape[0]`` samples.

    Parameters
    ----------
    kernel_id : int
        Controller kernel.
    bench_p : ndarray, shape (n, N_BENCH)
        Packed bench parameters per run (its day's temperature included).
    model_p : ndarray, shape (n, P)
        Packed normalized parameters the controller and estimator assume.
    fault : ndarray, shape (n, 3)
        ``[onset, α, C_t0]``.
    load_step : ndarray, shape (n, 2)
        ``[t_step, ΔF_ext]`` per unit mass (``inf``: none).
    carry : ndarray, shape (n, N_BCARRY)
        Per run: plant state ``[y, ẏ, P1, P2, x_v]``, lagged pressures, last two commands, load step
        taken, estimator state (:func:`bench_initial_carry` at a run's start); updated in place, so
        that a run simulated chunk after chunk is the run simulated at once, bit for bit.
    ref : ndarray, shape (T, 4)
        Reference and its derivatives.
    noise : ndarray, shape (n, T, 2)
        Pressure sensor noise [Pa].
    bias : ndarray, shape (n, 2)
        Pressure sensor biases [Pa].
    quantum : float
        Position resolution [m].
    tau : float
        Sample period [s].
    substeps : int
        RK4 steps per period.
    lag_s : float
        Pressure sensor time constant [s] (0: none).
    delay : int
        Periods between the logged command and the valve.
    est_settings : ndarray
        Estimator settings.
    gains : ndarray
        Controller gains.
    cs0 : ndarray, shape (n, C)
        Controller states before the first sample; updated in place.
    out : ndarray, shape (n, len(SIGNALS), T)
        Filled in place.
    cs_out : ndarray, shape (n, C, T)
        Filled in place.
    faults : ndarray, shape (n, K, 3)
        The other faults of :mod:`fdtde.model.faults` per run (zeros: none).
    k0 : int
        Index of the chunk's first sample in the run (time ``k0·τ``).
    """
    n = carry.shape[0]
    T = ref.shape[0]
    h = tau / substeps
    keep = math.exp(-h / lag_s) if lag_s > 0.0 else 0.0
    for i in nb.prange(n):
        b = bench_p[i].copy()
        b0 = bench_p[i]
        fi = faults[i]
        faulty = any_active(fi)
        m = model_p[i]
        c = carry[i]
        x = c[:5].copy()
        scratch = np.empty((5, 5))
        es = c[BC_ES:].copy()
        cs = cs0[i].copy()
        pf1 = c[BC_PF1]
        pf2 = c[BC_PF2]
        t_step = load_step[i, 0]
        stepped = c[BC_STEP] != 0.0
        if stepped:
            b[B_FEXT] += load_step[i, 1] * b[B_M]
        onset, alpha, ct0 = fault[i, 0], fault[i, 1], fault[i, 2]
        u = c[BC_U]
        u_prev = c[BC_UPREV]
        for k in range(T):
            t = (k0 + k) * tau
            if not stepped and t >= t_step:
                b[B_FEXT] += load_step[i, 1] * b[B_M]
                stepped = True
            if faulty:
                apply_bench_faults(b, b0, fi, t)
                y = quantize(x[0] + drift_offset(t, fi), quantum)
                p1 = pf1 + bias[i, 0] + noise[i, k, 0] + level(t, fi, K_PBIAS)
            else:
                y = quantize(x[0], quantum)
                p1 = pf1 + bias[i, 0] + noise[i, k, 0]
            p2 = pf2 + bias[i, 1] + noise[i, k, 1]
            pl = p1 - p2
            psi1, psi2, psi3, dhat = residual_step(es, est_settings, m, y, pl, u, tau)
            u_prev = u
            u = controller_step(
                kernel_id, cs, gains, m, psi1, psi2, psi3, dhat, pl, ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], tau
            )
            ct = leakage_coefficient(t, onset, alpha, ct0)
            record_sample(
                out[i], cs_out[i], k, y, p1, p2, u, dhat, psi1, psi2, psi3, x[0], x[1], x[2] - x[3], ct, np.nan, cs
            )
            u_valve = u_prev if delay > 0 else u
            for j in range(substeps):
                ct = leakage_coefficient(t + j * h, onset, alpha, ct0)
                if faulty:
                    apply_bench_faults(b, b0, fi, t + j * h)
                bench_rk4(x, u_valve, ct, t + j * h, h, b, scratch)
                pf1 = keep * pf1 + (1.0 - keep) * x[2]
                pf2 = keep * pf2 + (1.0 - keep) * x[3]
        put(c, 0, x)
        c[BC_PF1] = pf1
        c[BC_PF2] = pf2
        c[BC_U] = u
        c[BC_UPREV] = u_prev
        c[BC_STEP] = 1.0 if stepped else 0.0
        put(c, BC_ES, es)
        put(cs0[i], 0, cs)


#: the same loop without Numba's threads, for worker processes that parallelize over chunks
bench_closed_loop_serial = nb.njit(cache=True)(renamed(bench_closed_loop.py_func, "bench_closed_loop_serial"))


def bench_initial_state(bench_p: np.ndarray, y0: float) -> np.ndarray:
    """At rest at ``y0``, chamber pressures balancing the load around ``P_s/2``.

    Parameters
    ----------
    bench_p : ndarray, shape (N_BENCH,)
        Packed bench parameters.
    y0 : float
        Initial position [m].

    Returns
    -------
    ndarray, shape (5,)
    """
    pl = bench_p[B_FEXT] / bench_p[B_A]
    ps = bench_p[B_PS]
    return np.array([y0, 0.0, 0.5 * (ps + pl), 0.5 * (ps - pl), 0.0])
