"""Regenerate the sample logs shipped in ``datasets/samples`` (and inside the wheel).

    python datasets/make_samples.py

Three 30 s closed-loop runs of the ``paper`` preset under the FTC: two healthy
seeds to calibrate on, and an abrupt leak of twice the paper's size (C_t0 = 5e-8,
α = 8, onset 6 s). Ground truth (true states, C_t, true δ) rides on /fdtde/extra.
"""

from __future__ import annotations

from pathlib import Path

from fdtde.io.mcap.writer import write_run
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

SAMPLES = (("healthy-1", "healthy", None, 101), ("healthy-2", "healthy", None, 102),
           ("leak-5e-8", "leak-abrupt", 5e-8, 103))
TRUTH = ("x1", "x2", "x3", "c_t", "delta", "delta_hat")


def main() -> None:
    out = Path(__file__).resolve().parent / "samples"
    batch = simulate(load_preset("paper"), [make_scenario(s, ct0=c) for _, s, c, _ in SAMPLES],
                     seeds=[seed for *_, seed in SAMPLES])
    for i, (name, *_rest) in enumerate(SAMPLES):
        write_run(batch.run(i), out / f"{name}.mcap", extra=TRUTH)
        print(f"wrote {out / name}.mcap")


if __name__ == "__main__":
    import fdtde

    fdtde.configure_jit_cache()  # a cache keyed by the source: never stale compiled kernels (numba issue 6845)
    main()
