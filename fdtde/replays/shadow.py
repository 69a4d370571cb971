"""The shadow replay's kernel: a controller fed the recorded measurements sample by sample, and the
reference (with its derivatives) a replay drives the controllers with."""

from __future__ import annotations

import numba as nb
import numpy as np

from fdtde.control.dispatch import controller_step
from fdtde.estimation.lumped_tde import N_ESTATE, residual_step
from fdtde.io.run import Run
from fdtde.sim.references import reference_from_dict


@nb.njit(cache=True)
def shadow_run(
    kernel_id: int,
    gains: np.ndarray,
    cs0: np.ndarray,
    model_p: np.ndarray,
    est: np.ndarray,
    y: np.ndarray,
    pl: np.ndarray,
    u_log: np.ndarray,
    ref: np.ndarray,
    tau: float,
) -> np.ndarray:
    """Commands a controller would have given on a recorded run (the logged ``u`` drove the plant).

    Parameters
    ----------
    kernel_id : int
        Controller kernel.
    gains : ndarray
        Its gains vector.
    cs0 : ndarray
        Its initial state.
    model_p : ndarray
        Packed model parameters.
    est : ndarray
        Estimator settings.
    y, pl, u_log : ndarray, shape (T,)
        Logged position, load pressure and command.
    ref : ndarray, shape (T, 4)
        Reference and its derivatives.
    tau : float
        Sample period [s].

    Returns
    -------
    ndarray, shape (T,)
        The commands [V].
    """
    T = y.shape[0]
    out = np.empty(T)
    es = np.zeros(N_ESTATE)
    cs = cs0.copy()
    u_prev = 0.0
    for k in range(T):
        psi1, psi2, psi3, dhat = residual_step(es, est, model_p, y[k], pl[k], u_prev, tau)
        out[k] = controller_step(
            kernel_id,
            cs,
            gains,
            model_p,
            psi1,
            psi2,
            psi3,
            dhat,
            pl[k],
            ref[k, 0],
            ref[k, 1],
            ref[k, 2],
            ref[k, 3],
            tau,
        )
        u_prev = u_log[k]
    return out


def reference_of(run: Run, tau: float) -> np.ndarray:
    """``[y_d, ẏ_d, ÿ_d, ⃛y_d]`` at the samples: exact from simulation metadata, else differentiated.

    Parameters
    ----------
    run : Run
        The log.
    tau : float
        Sample period [s].

    Returns
    -------
    ndarray, shape (T, 4)
    """
    ref_md = run.metadata.get("reference")
    ref = reference_from_dict(ref_md) if isinstance(ref_md, dict) else None
    if ref is not None:
        return np.ascontiguousarray(ref.derivatives(run.time))
    from fdtde._util.savgol import savgol_filter

    w = max(7, int(round(0.1 / tau)) | 1)
    yd = run["y_d"]
    return np.ascontiguousarray(
        np.stack([yd] + [savgol_filter(yd, w, 4, deriv=d, delta=tau) for d in (1, 2, 3)], axis=1)
    )
