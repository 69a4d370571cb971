"""Calibrate the leakage detector on healthy bench logs, then evaluate a log and plot its alarm.

Run: python examples/calibrate_and_detect.py [OUTPUT_DIR]

Uses the sample logs shipped with fdtde (two healthy runs, one abrupt leak of C_t0 = 5e-8
at 6 s). With your own bench logs, pass paths and, for logs of other tools, ``read=fdtde.ReadOptions(map=...)``.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import fdtde  # noqa: E402

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)
logs = fdtde.sample_logs()

# 1. calibrate: fit the detector on healthy logs and set mu (max-margin, the paper's practice)
cal = fdtde.calibrate([logs["healthy-1"], logs["healthy-2"]], detector="leakage")
cal.save(out / "calibration.json")
print(f"mu = {cal.mu:.3g} from {cal.healthy.n_runs} healthy runs ({cal.healthy.duration_s:.0f} s)")

# 2. evaluate a log against it
run = fdtde.load_log(logs["leak-5e-8"])
det = cal.evaluate(run)
print(f"alarm: {det.alarm}, first at {det.first_alarm_s:.2f} s, delay {det.detection_delay_s:.2f} s "
      f"after the simulated onset; leak estimate {det.leak['reading']}")
assert det.alarm and abs(det.ct_hat - 5e-8) < 1e-8          # the sample's true leak is 5e-8

# 3. the same as a DataFrame, and a figure
df = det.to_dataframe()
fig, ax = plt.subplots(figsize=(8, 3))
ax.plot(df["t"], df["ct_hat"], label="Ĉ_t (leak estimate)")
ax.axhline(cal.mu, color="tab:red", ls="--", label="μ")
ax.axvline(det.first_alarm_s, color="tab:orange", label="first alarm")
ax.set_xlabel("time [s]")
ax.set_ylabel("Ĉ_t [m³/(s·Pa½)]")
ax.legend()
fig.tight_layout()
fig.savefig(out / "leak_estimate.png", dpi=90)
print(f"wrote {out / 'leak_estimate.png'}")

# 4. which fault: on the paper's sine an internal leak and a valve gain loss look alike, and the
#    diagnosis says so ("unknown", both named), while sizing the leak all the same
diag = cal.diagnose(run)
leak = diag.candidate("internal-leakage")
print(f"diagnosis: {diag.diagnosis} ({diag.reason}); internal-leakage sized {leak.size:.3g} {leak.unit}")
assert diag.diagnosis in ("internal-leakage", "unknown") and abs(leak.size - 5e-8) < 1e-8
print(diag.to_dataframe().head(3))                          # every hypothesis, best first
