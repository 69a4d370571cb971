"""Replay a log through other controllers: how would PID and BCTDE have done on this bench?

Run: python examples/replay_controllers.py [OUTPUT_DIR]

Simulates a 30 s FTC log with the paper's abrupt leak (C_t0 = 2.5e-8 at 6 s), then replays
it twice: ``shadow`` (each controller fed the recorded measurements: its commands against
the logged one) and ``twin`` (each controller's loop closed on the model plus the part of
the disturbance the log reveals: Table-2 indices).
"""

import sys
from pathlib import Path

import fdtde  # noqa: E402
from fdtde.io.mcap.writer import write_run  # noqa: E402

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-output")
out.mkdir(parents=True, exist_ok=True)

log = fdtde.simulate(scenario="leak-abrupt", seed=7)
write_run(log, out / "leak.mcap")                         # opens in Foxglove and PlotJuggler

shadow = fdtde.replay(out / "leak.mcap", ["ftc", "bctde", "pid"], mode="shadow")
for name, d in shadow.controllers.items():
    print(f"shadow {name:6s}: RMS command {d['rms_effort_v']:.3f} V, "
          f"RMS difference to the logged command {d['rms_command_diff_v']:.3g} V")
assert shadow.controllers["ftc"]["rms_command_diff_v"] < 1e-9   # the logging controller, reproduced

twin = fdtde.replay(out / "leak.mcap", ["ftc", "bctde", "pid"], mode="twin")
for name, d in twin.controllers.items():
    print(f"twin   {name:6s}: RMS tracking error {d['rms_error_mm']:.4f} mm, RMS command {d['rms_effort_v']:.3f} V")
twin.to_dataframe().to_parquet(out / "twin_traces.parquet")
print(f"wrote {out / 'twin_traces.parquet'}")
