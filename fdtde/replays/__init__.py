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

from fdtde.replays.core import MAX_SAMPLES, MODES, bounded_run, replay, replay_run
from fdtde.replays.result import Replay, replay_figure
from fdtde.replays.shadow import reference_of, shadow_run

__all__ = [
    "MAX_SAMPLES",
    "MODES",
    "Replay",
    "bounded_run",
    "reference_of",
    "replay",
    "replay_figure",
    "replay_run",
    "shadow_run",
]
