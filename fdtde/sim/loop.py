"""Sampled-data closed loop, batched over scenarios (batch dimension first).

At each sample ``t_k = k·τ`` the sensors are read (quantized position, noisy
chamber pressures), :func:`fdtde.estimation.lumped_tde.residual_step` gives ψ and
δ̂, the controller kernel gives ``u_k``, and the plant is integrated over
``[t_k, t_{k+1}]`` by ``substeps`` fixed RK4 steps with ``u_k`` held (zero-order
hold) and ``C_t`` evaluated at each substep's start. Runs are independent and
spread over the cores by Numba's ``prange``; noise is drawn per run from its own
seed before the loop, so results do not depend on the number of threads.

The loop, the RK4 step and the controller kernels are compiled with NumPy's error model:
a zero divisor gives inf or NaN (as the C reference loop does) instead of raising, so that
the calls in the sample loop have no error paths and LLVM drops most of the reference
counts on the arrays they share (atomic operations that were 11 % of the loop's CPU time).
The divisors are validated parameters; the samples are the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from fdtde._util.twin import renamed
from fdtde.control.dispatch import controller_step
from fdtde.estimation.lumped_tde import N_ESTATE, residual_step
from fdtde.model.fault import leakage_coefficient
from fdtde.model.faults import K_PBIAS, any_active, apply_eq6, drift_offset, external_leak_rate, level
from fdtde.model.params import I_AR, I_FEXT
from fdtde.model.plant import lumped_disturbance, rk4_step
from fdtde.model.sensors import chambers, quantize

# Recorded signals, axis 1 of the output array.
SIGNALS = ("y", "p1", "p2", "u", "delta_hat", "psi1", "psi2", "psi3", "x1", "x2", "x3", "c_t", "delta")
(O_Y, O_P1, O_P2, O_U, O_DHAT, O_PSI1, O_PSI2, O_PSI3, O_X1, O_X2, O_X3, O_CT, O_DELTA) = range(len(SIGNALS))


#: the loop's carry per run: plant state, last command, load step taken, estimator state
C_U, C_STEP, C_ES = 3, 4, 5
N_CARRY = C_ES + N_ESTATE


def initial_carry(x0: np.ndarray) -> np.ndarray:
    """The carry of :func:`closed_loop` at the runs' start from initial plant states ``x0 (n, 3)``."""
    c = np.zeros((x0.shape[0], N_CARRY))
    c[:, :3] = x0
    return c


@nb.njit(cache=True, inline="always")
def put(dst, start, src):  # pragma: no cover - compiled
    """``dst[start:start + src.size] = src``, element by element.

    A slice or row assigned from an array makes Numba compile its shape-mismatch message (string
    formatting, ~5 s of a cold start); a loop does not, and copies the same values.

    Parameters
    ----------
    dst : ndarray, shape (n,)
        Written from ``start`` on.
    start : int
    src : ndarray, shape (m,)
    """
    for q in range(src.shape[0]):
        dst[start + q] = src[q]


@nb.njit(cache=True, inline="always")
def record_sample(o, cso, k, y, p1, p2, u, dhat, psi1, psi2, psi3, x1, x2, x3, ct, delta, cs):
    """Store sample ``k`` of one run: the signals of :data:`SIGNALS` and the controller state.

    Parameters
    ----------
    o : ndarray, shape (len(SIGNALS), T)
        The run's output.
    cso : ndarray, shape (C, T)
        The run's controller states.
    k : int
        Sample index.
    y, p1, p2, u, dhat, psi1, psi2, psi3, x1, x2, x3, ct, delta : float
        The values, in the order of :data:`SIGNALS`.
    cs : ndarray, shape (C,)
        The controller state after the sample.
    """
    o[O_Y, k] = y
    o[O_P1, k] = p1
    o[O_P2, k] = p2
    o[O_U, k] = u
    o[O_DHAT, k] = dhat
    o[O_PSI1, k] = psi1
    o[O_PSI2, k] = psi2
    o[O_PSI3, k] = psi3
    o[O_X1, k] = x1
    o[O_X2, k] = x2
    o[O_X3, k] = x3
    o[O_CT, k] = ct
    o[O_DELTA, k] = delta
    for j in range(cs.shape[0]):
        cso[j, k] = cs[j]


@nb.njit(cache=True, parallel=True, error_model="numpy")
def closed_loop(
    kernel_id,
    plant_p,
    model_p,
    fault,
    load_step,
    carry,
    ref,
    noise,
    quantum,
    tau,
    substeps,
    est_settings,
    gains,
    cs0,
    out,
    cs_out,
    w_ext,
    faults,
    k0,
):
    """Run ``n`` closed loops for the ``T = ref.shape[0]`` samples from sample ``k0`` under controller ``kernel_id``.

    The loop resumes from ``carry`` and ``cs0`` and leaves them as they are after the last
    sample, so that a run simulated chunk after chunk is the run simulated at once, bit for bit.

    Parameters
    ----------
    kernel_id : int
        Controller kernel.
    plant_p, model_p : ndarray, shape (n, P)
        True and assumed packed parameters per run.
    fault : ndarray, shape (n, 3)
        ``[onset, α, C_t0]``.
    load_step : ndarray, shape (n, 2)
        ``[t_step, ΔF_ext]``: a step of the external load per unit mass (``inf``: none).
    carry : ndarray, shape (n, N_CARRY)
        Per run: plant state ``x1, x2, x3``, the last command, whether the load step happened,
        and the estimator's state (:func:`initial_carry` at a run's start); updated in place.
    ref : ndarray, shape (T, 4)
        Reference and its derivatives.
    noise : ndarray, shape (n, T, 2)
        Chamber pressure noise [Pa].
    quantum : float
        Position resolution [m].
    tau : float
        Sample period [s].
    substeps : int
        RK4 steps per period.
    est_settings : ndarray
        Estimator settings.
    gains : ndarray
        Controller gains vector.
    cs0 : ndarray, shape (n, C)
        Controller states before the first sample; updated in place.
    out : ndarray, shape (n, len(SIGNALS), T)
        Filled in place.
    cs_out : ndarray, shape (n, C, T)
        Controller states, filled in place.
    w_ext : ndarray, shape (n, T)
        Extra load-pressure rate held over each period (zeros: none).
    faults : ndarray, shape (n, K, 3)
        The other faults of :mod:`fdtde.model.faults` per run (zeros: none). With any of them
        the recorded true δ is NaN (eq. 6's disturbance terms do not describe them).
    k0 : int
        Index of the chunk's first sample in the run (time ``k0·τ``).
    """
    n = carry.shape[0]
    T = ref.shape[0]
    h = tau / substeps
    for i in nb.prange(n):
        p = plant_p[i].copy()
        p0 = plant_p[i]
        fi = faults[i]
        faulty = any_active(fi)
        m = model_p[i]
        t_step = load_step[i, 0]
        c = carry[i]
        stepped = c[C_STEP] != 0.0
        if stepped:
            p[I_FEXT] += load_step[i, 1]
        es = c[C_ES:].copy()
        cs = cs0[i].copy()
        x1 = c[0]
        x2 = c[1]
        x3 = c[2]
        onset = fault[i, 0]
        alpha = fault[i, 1]
        ct0 = fault[i, 2]
        u = c[C_U]
        for k in range(T):
            t = (k0 + k) * tau
            if not stepped and t >= t_step:
                p[I_FEXT] += load_step[i, 1]
                stepped = True
            if faulty:
                apply_eq6(p, p0, fi, t)
                y = quantize(x1 + drift_offset(t, fi), quantum)
            else:
                y = quantize(x1, quantum)
            p1, p2 = chambers(x3, p)
            if faulty:
                p1 += level(t, fi, K_PBIAS)
            p1 += noise[i, k, 0]
            p2 += noise[i, k, 1]
            pl = p1 - m[I_AR] * p2
            psi1, psi2, psi3, dhat = residual_step(es, est_settings, m, y, pl, u, tau)
            u = controller_step(
                kernel_id, cs, gains, m, psi1, psi2, psi3, dhat, pl, ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], tau
            )
            ct = leakage_coefficient(t, onset, alpha, ct0)
            record_sample(
                out[i],
                cs_out[i],
                k,
                y,
                p1,
                p2,
                u,
                dhat,
                psi1,
                psi2,
                psi3,
                x1,
                x2,
                x3,
                ct,
                np.nan if faulty else lumped_disturbance(x1, x2, x3, ct, p),
                cs,
            )
            for j in range(substeps):
                ct = leakage_coefficient(t + j * h, onset, alpha, ct0)
                w = w_ext[i, k]
                if faulty:
                    ce = apply_eq6(p, p0, fi, t + j * h)
                    w += external_leak_rate(x3, ce, p)
                x1, x2, x3 = rk4_step(x1, x2, x3, u, ct, h, p, w)
        c[0] = x1
        c[1] = x2
        c[2] = x3
        c[C_U] = u
        c[C_STEP] = 1.0 if stepped else 0.0
        put(c, C_ES, es)
        put(cs0[i], 0, cs)


#: the same loop without Numba's threads, for worker processes that parallelize over chunks
closed_loop_serial = nb.njit(cache=True, error_model="numpy")(renamed(closed_loop.py_func, "closed_loop_serial"))
