"""Regenerate the committed sample of the nightly pipeline in ``reports/nightly/``.

    python pipelines/make_nightly_sample.py

Four nights (2026-12-11 .. 2026-12-14), two 30 s logs a night of the paper preset under the
FTC, of a seal wearing from no leak to C_t0 = 1.5e-8 (the leak present from 6 s of each log,
α = 8), run through ``fdtde nightly --config pipelines/nightly.toml`` one night at a time.
"""

from __future__ import annotations

import datetime as dt
import shutil
from pathlib import Path

from fdtde.io.mcap.writer import write_run
from fdtde.model.presets import load_preset
from fdtde.ops.config import load_config
from fdtde.ops.nightly import run_nightly
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "nightly.toml"
FIRST_NIGHT = dt.date(2026, 12, 11)
CT0 = (0.0, 0.0, 0.3e-8, 0.5e-8, 0.8e-8, 1.0e-8, 1.3e-8, 1.5e-8)  # two logs a night


def main() -> None:
    cfg = load_config(CONFIG).benches[0]
    for old in (cfg.reports, cfg.inbox):
        if old.exists():
            shutil.rmtree(old)
    cfg.inbox.mkdir(parents=True)
    (cfg.inbox / ".keep").write_text("")
    scen = [make_scenario("healthy") if c == 0 else make_scenario("leak-abrupt", ct0=c) for c in CT0]
    batch = simulate(load_preset("paper"), scen, seeds=[300 + i for i in range(len(CT0))])
    for night in range(len(CT0) // 2):
        date = (FIRST_NIGHT + dt.timedelta(days=night)).isoformat()
        for k in (2 * night, 2 * night + 1):
            write_run(batch.run(k), cfg.inbox / f"bench-{date}-{k % 2 + 1}.mcap")
        code = run_nightly(CONFIG, night=date)
        print(f"{date}: exit {int(code)}")
    for p in cfg.inbox.glob("*.mcap"):
        p.unlink()
    print(f"wrote {cfg.reports}")


if __name__ == "__main__":
    import fdtde

    fdtde.configure_jit_cache()  # a cache keyed by the source: never stale compiled kernels (numba issue 6845)
    main()
