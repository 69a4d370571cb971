"""`fdtde sweep` against a plain C loop of the same runs (issue 12 §3).

``cloop/closed_loop.c`` is the paper's closed loop (FTC, implicit SOED, fused ψ3, eq. (6) by RK4,
the leak of eq. (3)-(4)) written as plain C, operation for operation as fdtde's compiled loop, so
that it can first be checked to give fdtde's samples (to 1e-9 of each signal's scale) — the
reference must be the same work, not a simpler loop. It is built with ``gcc -O2
-ffp-contract=off -fopenmp`` and timed over the sweep's runs (1000 faulty + 140 healthy runs of
30 s at 200 Hz) on one thread and on every core; the sweep is ``fdtde sweep`` of the 10 × 10 grid
× 10 seeds with 0.5 h + 0.5 h of healthy runs (``test_speed.py``'s), which also scores three
detectors and calibrates thresholds — work the C loop does not do.

Run: ``pytest tests/benchmarks/test_sweep_vs_c.py -m benchmark -s``. Figures are printed; the
check that the C loop computes the same samples is asserted.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from perf import record

from fdtde.control import make_controller
from fdtde.estimation.lumped_tde import ResidualEstimator
from fdtde.model.params import I_FC, I_FEXT, I_GA, I_GB, I_HA, I_HB, I_HC, I_HD, I_KF, I_OVL, I_PS, I_QLI, I_UMAX
from fdtde.model.presets import load_preset
from fdtde.sim.references import make_reference
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

pytestmark = pytest.mark.benchmark

HERE = Path(__file__).parent
ORDER = (I_GA, I_GB, I_HA, I_HB, I_HC, I_HD, I_KF, I_FC, I_FEXT, I_QLI, I_PS, I_UMAX, I_OVL)


@pytest.fixture(scope="module")
def cloop(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    lib = tmp_path_factory.mktemp("cloop") / "libcloop.so"
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-ffp-contract=off",
            "-fopenmp",
            "-shared",
            "-fPIC",
            str(HERE / "cloop" / "closed_loop.c"),
            "-o",
            str(lib),
            "-lm",
        ],
        check=True,
    )
    c = ctypes.CDLL(str(lib))
    d = ctypes.POINTER(ctypes.c_double)
    c.closed_loop.argtypes = [
        ctypes.c_int,
        ctypes.c_int,
        d,
        d,
        d,
        d,
        d,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_int,
        d,
        d,
        d,
        d,
    ]
    c.set_threads.argtypes = [ctypes.c_int]
    return c


def _inputs(seeds, ct0s, alpha=8.0, duration_s=30.0):
    paper = load_preset("paper")
    est = ResidualEstimator.from_preset_table(paper.estimator)
    assert est.psi3 == "fused" and est.command_delay == 0 and est.damping_tc == 0.0
    assert est.soed.to_dict().get("discretization", "implicit") == "implicit"
    ctl = make_controller("ftc", paper.gains())
    tau = paper.sensors.sample_period
    T = int(round(duration_s / tau)) + 1
    time_ = np.arange(T) * tau
    ref = np.ascontiguousarray(make_reference("sine", duration_s=duration_s).derivatives(time_))
    n = len(seeds)
    p = paper.plant.pack()
    plant = np.ascontiguousarray(np.tile(p[list(ORDER)], (n, 1)))
    fault = np.array([[6.0, alpha, c] for c in ct0s])
    std = paper.sensors.pressure_noise_std
    noise = np.ascontiguousarray(np.stack([np.random.default_rng(int(s)).standard_normal((T, 2)) * std for s in seeds]))
    st = est.settings()
    from fdtde.estimation.lumped_tde import S_TC
    from fdtde.estimation.soed import S_K1, S_K2, S_K3, S_L

    settings = np.array([st[S_L], st[S_K1], st[S_K2], st[S_K3], st[S_TC]])
    gv = ctl.gains_vector()
    return dict(
        paper=paper,
        est=est,
        ctl=ctl,
        tau=tau,
        T=T,
        ref=ref,
        plant=plant,
        fault=fault,
        noise=noise,
        settings=settings,
        gains=np.ascontiguousarray(gv),
        quantum=paper.sensors.position_quantum,
    )


def _run_c(c, inp, threads):
    n, T = inp["plant"].shape[0], inp["T"]
    out = np.empty((n, 13, T))
    cs = np.empty((n, 4, T))
    ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
    c.set_threads(threads)
    t0 = time.perf_counter()
    c.closed_loop(
        n,
        T,
        ptr(inp["plant"]),
        ptr(inp["plant"]),
        ptr(inp["fault"]),
        ptr(inp["ref"]),
        ptr(inp["noise"]),
        inp["quantum"],
        inp["tau"],
        10,
        ptr(inp["settings"]),
        ptr(inp["gains"]),
        ptr(out),
        ptr(cs),
    )
    return time.perf_counter() - t0, out, cs


def test_the_c_loop_computes_fdtdes_samples(cloop):
    seeds, ct0s = [3, 4, 5], [0.0, 2.5e-8, 5e-8]
    inp = _inputs(seeds, ct0s)
    _, out, cs = _run_c(cloop, inp, 1)
    scen = [
        make_scenario("leak-incipient", duration_s=30.0, ct0=c, alpha=8.0, onset_s=6.0)
        if c
        else make_scenario("healthy", duration_s=30.0)
        for c in ct0s
    ]
    b = simulate(inp["paper"], scen, seeds=seeds, controller=inp["ctl"], estimator=inp["est"])
    scale = np.max(np.abs(b.data), axis=(0, 2), keepdims=True) + 1e-300
    worst = float(np.nanmax(np.abs(out - b.data) / scale))
    print(f"\nC loop against fdtde's loop: largest difference {worst:.2e} of each signal's range")
    assert worst < 1e-9
    np.testing.assert_allclose(cs, b.controller_states, rtol=1e-9, atol=1e-9)


def test_sweep_against_the_c_loop(cloop):
    n_faulty, n_healthy = 1000, 140
    inp = _inputs(list(range(n_faulty + n_healthy)), [2.5e-8] * n_faulty + [0.0] * n_healthy)
    one, _, _ = _run_c(cloop, inp, 1)
    cores = os.cpu_count() or 1
    allc, _, _ = _run_c(cloop, inp, cores)

    def cmd(n_ct0, detectors):
        return [
            sys.executable,
            "-m",
            "fdtde.cli",
            "sweep",
            "--alpha",
            "log:0.5:16:10",
            "--ct0",
            f"log:5e-9:5e-8:{n_ct0}",
            "--seeds",
            "10",
            "--healthy-hours",
            "0.5",
            "--detectors",
            detectors,
            "-q",
            "--json",
        ]

    print(f"\n{n_faulty + n_healthy} runs of 30 s: plain C loop {one:.2f} s on 1 core, {allc:.2f} s on {cores} cores")
    # issue 22's target is the threshold detector's sweep (the C loop computes its statistic, |delta_hat|)
    for detectors, target in (("threshold", 1.5), ("threshold,cusum,leakage", None)):
        subprocess.run(cmd(2, detectors), check=True, capture_output=True)  # warm the workers' JIT cache
        t0 = time.perf_counter()
        subprocess.run(cmd(10, detectors), check=True, capture_output=True)
        sweep = time.perf_counter() - t0
        print(
            f"fdtde sweep --detectors {detectors} (whole command, thresholds calibrated): {sweep:.2f} s = "
            f"{sweep / allc:.2f}x the C loop on all cores" + (f" (target <= {target}x)" if target else "")
        )
        if target is not None:
            record("sweep-vs-c", f"{sweep / allc:.2f}×", sweep / allc <= 1.2)


@pytest.mark.skipif(os.environ.get("FDTDE_SWEEP_REPRO") != "1", reason="~11 min: FDTDE_SWEEP_REPRO=1")
def test_reproduction_sweep_against_the_c_loop(cloop):
    """The README's reproduction sweep (6 × 6 cells × 20 seeds, 100 + 100 healthy hours) against the C loop (issue 37).

    The C loop runs the sweep's 24 720 runs (720 faulty, 24 000 healthy: the 20 fit runs are left to fdtde) on
    every core in batches of 1236 (the arrays of every run at once would be 15 GB), before and after the sweep;
    the ratio uses their mean, since this machine's speed drifts by 20-30 % between minutes. fdtde's command
    is the threshold detector's (the statistic the C loop computes), whole command, JIT cache warm.
    """
    alphas, ct0s, seeds = [0.5, 1, 2, 4, 8, 16], [5e-9, 1e-8, 1.5e-8, 2.5e-8, 3.5e-8, 5e-8], 20
    healthy = 2 * int(100 * 3600 / 30)
    ct0_runs = [c for _ in alphas for c in ct0s for _ in range(seeds)] + [0.0] * healthy
    cores = os.cpu_count() or 1
    batch = 1236

    def c_loop() -> float:
        total = 0.0
        for first in range(0, len(ct0_runs), batch):
            part = ct0_runs[first : first + batch]
            inp = _inputs(list(range(first, first + len(part))), part)
            total += _run_c(cloop, inp, cores)[0]
        return total

    cmd = [sys.executable, "-m", "fdtde.cli", "sweep", "--alpha", ",".join(map(str, alphas))]
    cmd += ["--ct0", ",".join(map(str, ct0s)), "--seeds", str(seeds), "--healthy-hours", "100"]
    cmd += ["--target-far-per-hour", "0.01", "--detectors", "threshold", "-q", "--json"]
    warm = [sys.executable, "-m", "fdtde.cli", "sweep", "--alpha", "8", "--ct0", "5e-8", "--seeds", "1"]
    subprocess.run(warm + ["--healthy-hours", "0.5", "--detectors", "threshold", "-q"], check=True, capture_output=True)
    before = c_loop()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    sweep = time.perf_counter() - t0
    after = c_loop()
    c = (before + after) / 2
    print(
        f"\nreproduction sweep, {len(ct0_runs)} runs: C loop on {cores} cores {before:.1f} s before, "
        f"{after:.1f} s after; "
        f"fdtde sweep --detectors threshold {sweep:.1f} s = {sweep / c:.2f}x"
    )
    record("sweep-repro-vs-c", f"{sweep / c:.2f}× ({sweep:.0f} s against {c:.0f} s)", sweep / c <= 1.2)


def test_the_loop_against_the_c_loop_in_one_process(cloop):
    """fdtde's serial compiled loop against the C loop on one thread, alternating in one process.

    The machine's speed drifts 10-20 % within minutes, more than the gap being measured; alternating 20
    batches of 50 runs and taking the median of the 20 ratios puts both under the same drift. The
    simulation includes its noise draw and setup (~1 % of it), which the C loop is given ready.
    """
    import statistics

    import numba

    n = 50
    seeds = list(range(n))
    inp = _inputs(seeds, [0.0] * n)
    scen = make_scenario("healthy", duration_s=30.0)
    numba.set_num_threads(1)

    def fdtde_loop():
        return simulate(inp["paper"], scen, seeds=seeds, controller=inp["ctl"], estimator=inp["est"], threads=False)

    fdtde_loop()  # compiled or loaded from the cache
    ratios = []
    for _ in range(20):
        c, _, _ = _run_c(cloop, inp, 1)
        t0 = time.perf_counter()
        fdtde_loop()
        ratios.append((time.perf_counter() - t0) / c)
    med = statistics.median(ratios)
    print(
        f"\nfdtde's loop against the C loop, one thread, 20 x {n} runs alternating: median {med:.3f}x "
        f"(range {min(ratios):.3f}-{max(ratios):.3f})"
    )
    assert 0.5 < med < 3.0  # the same work: a ratio outside this is a broken measurement, not a slow loop
