"""A small detection sweep: delay of the leakage and threshold detectors against leak size.

Run: python examples/small_sweep.py [OUTPUT_DIR]

Thresholds are calibrated for 0.1 false alarms per healthy hour on half an hour of healthy
simulated runs (with nuisance: ±10 % plant parameters, a load step), then measured on as
many held-out hours. About half a minute on two cores.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import fdtde  # noqa: E402

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

result = fdtde.sweep(alpha=[8.0], ct0=[1e-8, 2.5e-8, 5e-8], n_seeds=5, detectors="threshold,leakage",
                     healthy_hours=0.5, target_far_per_hour=0.1, workers=1)
cells = result.to_dataframe()
print(cells[["detector", "ct0", "runs", "detected", "miss_rate", "median_delay_s"]].to_string(index=False))
for h in result.healthy:
    print(f"{h['detector']}: {h['false_alarms']} false alarm(s) in {h['hours']:.2f} held-out healthy hours")

fig, ax = plt.subplots(figsize=(6, 3.5))
for name, g in cells.groupby("detector"):
    ax.plot(g["ct0"], g["median_delay_s"], "o-", label=name)
ax.set_xscale("log")
ax.set_xlabel("leak size C_t0 [m³/(s·Pa½)]")
ax.set_ylabel("median detection delay [s]")
ax.set_title("α = 8, 5 runs per point (misses not plotted)")
ax.legend()
fig.tight_layout()
fig.savefig(out / "sweep_delay.png", dpi=90)
print(f"wrote {out / 'sweep_delay.png'}")
