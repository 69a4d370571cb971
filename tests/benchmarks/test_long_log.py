"""Long logs in bounded memory (issue 12 §1): `fdtde detect`, `calibrate`, `nightly` and `simulate`, whole commands.

Run: ``pytest tests/benchmarks/test_long_log.py -m benchmark -s``. ``FDTDE_LONG_HOURS`` sets the
detect, calibrate and nightly logs' length (default 1 h at 1 kHz = 3.6 M samples; the issue's target is 24 h at
>= 3 M samples/s end to end, peak RSS <= 1.5 GiB), ``FDTDE_SIM_HOURS`` the simulated run's
(default 0.25 h at 1 kHz). Each prints wall time, rate and peak RSS; the memory check is that the
peak does not grow with the length: the same command on a log a quarter as long is measured
beside it, and the longer one may use at most 15 % more.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fdtde.diagnosis.settings import DiagnosisSettings
from perf import record
from synthetic import ROS2_MAP, synthetic_log, synthetic_ros2_log

pytestmark = pytest.mark.benchmark

CLI = [sys.executable, "-m", "fdtde.cli"]
ROOT = Path(__file__).resolve().parents[2]


def _measured(args: list[str]) -> tuple[float, float, subprocess.CompletedProcess]:
    """Wall time [s] and peak RSS [GiB] of one command (GNU time's maximum resident set size)."""
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-f", "%M", *args], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    peak_kib = int(p.stderr.strip().splitlines()[-1])
    return wall, peak_kib / 2**20, p


def test_detect_on_a_long_1khz_log(tmp_path):
    hours = float(os.environ.get("FDTDE_LONG_HOURS", "1"))
    cal_log = tmp_path / "healthy.mcap"
    synthetic_log(cal_log, 600_000, period=0.001, keep=False)
    cal = tmp_path / "c.json"
    subprocess.run(
        [*CLI, "calibrate", str(cal_log), "--preset", "paper", "--min-model-fit", "off", "-o", str(cal)],
        check=True,
        capture_output=True,
    )
    rows = []
    for h in (hours / 4, hours):
        n = int(h * 3600 * 1000)
        log = tmp_path / "long.mcap"
        t0 = time.perf_counter()
        synthetic_log(log, n, period=0.001, keep=False)
        write_s = time.perf_counter() - t0
        wall, peak, p = _measured([*CLI, "detect", str(log), "--calibration", str(cal), "--json"])
        assert p.returncode == 0, p.stderr
        rows.append((h, n, wall, peak))
        print(
            f"\n{h:g} h at 1 kHz ({n / 1e6:.1f} M samples, {log.stat().st_size / 2**30:.2f} GiB, written in "
            f"{write_s:.1f} s): fdtde detect {wall:.1f} s = {n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB"
        )
        if h == hours and hours >= 24:  # the row is a day's
            rate = n / wall / 1e6
            record("detect-day-1khz", f"{rate:.2f} M samples/s, {peak:.2f} GiB", rate >= 3.0 and peak <= 1.5)
        log.unlink()
    assert rows[1][3] <= 1.15 * rows[0][3] + 0.05, "peak memory grows with the log's length"


def test_calibrate_on_a_long_1khz_log(tmp_path):
    hours = float(os.environ.get("FDTDE_LONG_HOURS", "1"))
    rows = []
    # both logs longer than the diagnosis bank's stretch (2^20 samples), which bounds the memory
    for h in (max(hours / 4, 0.5), hours):
        n = int(h * 3600 * 1000)
        log = tmp_path / "healthy-long.mcap"
        synthetic_log(log, n, period=0.001, keep=False)
        out = tmp_path / "c.json"
        wall, peak, p = _measured(
            [*CLI, "calibrate", str(log), "--preset", "paper", "--min-model-fit", "off", "-o", str(out), "--json"]
        )
        assert p.returncode == 0, p.stderr
        rows.append(peak)
        print(
            f"\nfdtde calibrate of one {h:g} h healthy log at 1 kHz ({n / 1e6:.1f} M samples): {wall:.1f} s = "
            f"{n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB"
        )
        if h == hours and hours >= 24:  # the row is a day's
            rate = n / wall / 1e6
            record("calibrate-day-1khz", f"{rate:.2f} M samples/s, {peak:.2f} GiB", rate >= 1.5 and peak <= 1.0)
        log.unlink()
    assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the log's length"


def test_calibrate_on_a_long_simulated_200hz_log(tmp_path):
    """`fdtde calibrate` (default detector and the diagnosis bank) of what `fdtde simulate` writes, whole command.

    ``FDTDE_SIM_CALIBRATE_HOURS`` (default 1; issue 22: >= 1.5 M samples/s, <= 1 GiB). Prints the rate and peak RSS
    of the log and of one a quarter as long.
    """
    hours = float(os.environ.get("FDTDE_SIM_CALIBRATE_HOURS", "1"))
    rows = []
    for h in (hours / 4, hours):
        log, out = tmp_path / "sim.mcap", tmp_path / "c.json"
        subprocess.run([*CLI, "simulate", "--duration", str(h * 3600), "-o", str(log)], check=True, capture_output=True)
        n = int(h * 3600 * 200) + 1
        wall, peak, p = _measured([*CLI, "calibrate", str(log), "-o", str(out), "--json"])
        assert p.returncode == 0, p.stderr
        rows.append(peak)
        print(
            f"\n{h:g} h simulated at 200 Hz ({n / 1e6:.1f} M samples): fdtde calibrate {wall:.1f} s = "
            f"{n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB"
        )
        if h == hours and hours >= 6:  # the row is a 6 h log's
            rate = n / wall / 1e6
            record("calibrate-6h-sim", f"{rate:.2f} M samples/s, {peak:.2f} GiB", rate >= 1.5 and peak <= 1.0)
            # auto's held-out check against one detector, on the same log (one log: auto picks without folds)
            t_one, _, p1 = _measured([*CLI, "calibrate", str(log), "--detector", "threshold", "-o", str(out)])
            t_auto, _, p2 = _measured([*CLI, "calibrate", str(log), "--detector", "auto", "-o", str(out)])
            assert p1.returncode == 0 and p2.returncode == 0, p1.stderr + p2.stderr
            ratio = t_auto / t_one
            print(f"--detector auto {t_auto:.1f} s, --detector threshold {t_one:.1f} s: {ratio:.2f}x")
            record("calibrate-6h-auto", f"{ratio:.2f}× ({t_auto:.1f} s against {t_one:.1f} s)", ratio <= 2.0)
        log.unlink()
    assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the log's length"


def test_detect_on_a_long_mapped_ros2_log(tmp_path):
    # a ROS 2 recording through a signal map: read group by group of its chunks and resampled
    hours = float(os.environ.get("FDTDE_LONG_HOURS", "1"))
    m = tmp_path / "map.toml"
    m.write_text(ROS2_MAP.format(period=0.001))
    cal_log = tmp_path / "healthy.mcap"
    synthetic_ros2_log(cal_log, 600_000)
    cal = tmp_path / "c.json"
    subprocess.run(
        [
            *CLI,
            "calibrate",
            str(cal_log),
            "--map",
            str(m),
            "--preset",
            "paper",
            "--min-model-fit",
            "off",
            "-o",
            str(cal),
        ],
        check=True,
        capture_output=True,
    )
    rows = []
    for h in (hours / 4, hours):
        n = int(h * 3600 * 1000)
        log = tmp_path / "long-ros2.mcap"
        synthetic_ros2_log(log, n)
        wall, peak, p = _measured([*CLI, "detect", str(log), "--map", str(m), "--calibration", str(cal), "--json"])
        assert p.returncode == 0, p.stderr
        rows.append(peak)
        print(
            f"\n{h:g} h ROS 2 log at 1 kHz through a map ({n / 1e6:.1f} M messages, "
            f"{log.stat().st_size / 2**30:.2f} GiB): "
            f"fdtde detect {wall:.1f} s = {n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB"
        )
        if h == hours and hours >= 24:  # the row is a day's
            rate = n / wall / 1e6
            record("detect-ros2-day", f"{rate:.2f} M samples/s, {peak:.2f} GiB", rate >= 3.0 and peak <= 1.5)
        log.unlink()
    assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the log's length"


def _simulated(log: Path, seconds: float, *args: str) -> None:
    """`fdtde simulate` a log, then sync it to disk so its write-back does not run during a timed command."""
    sim = [*CLI, "simulate", "--duration", str(seconds), *args, "-o", str(log)]
    subprocess.run(sim, check=True, capture_output=True)
    os.sync()


def _simulated_calibration(tmp_path: Path) -> Path:
    """The calibration the simulated-log benchmarks detect with: default detector and bank, 10 min healthy."""
    cal_log, cal = tmp_path / "healthy.mcap", tmp_path / "c.json"
    _simulated(cal_log, 600, "--seed", "3")
    subprocess.run([*CLI, "calibrate", str(cal_log), "-o", str(cal)], check=True, capture_output=True)
    return cal


def test_detect_on_a_long_simulated_200hz_log(tmp_path):
    """`fdtde detect` of what `fdtde simulate` writes (200 Hz, the ground truth on /fdtde/extra), whole command.

    ``FDTDE_SIM_DETECT_HOURS`` (default 1; issue 22: a day, >= 3 M samples/s, <= 1 GiB). Prints the command's
    rate and, in process, the read and detection without start-up.
    """
    hours = float(os.environ.get("FDTDE_SIM_DETECT_HOURS", "1"))
    cal = _simulated_calibration(tmp_path)
    rows = []
    for h in (hours / 4, hours):
        log = tmp_path / "sim.mcap"
        _simulated(log, h * 3600)
        n = int(h * 3600 * 200) + 1
        wall, peak, p = _measured([*CLI, "detect", str(log), "--calibration", str(cal), "--json"])
        assert p.returncode == 0, p.stderr
        code = (
            "import time, fdtde; fdtde.configure_jit_cache(); from fdtde import api; "
            f"c = api.load_calibration({str(cal)!r}); api.evaluate({str(log)!r}, c); t = time.perf_counter(); "
            f"api.evaluate({str(log)!r}, c); print(time.perf_counter() - t)"
        )
        inproc = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
        rows.append(peak)
        print(
            f"\n{h:g} h simulated at 200 Hz ({n / 1e6:.1f} M samples, {log.stat().st_size / 2**30:.2f} GiB): "
            f"fdtde detect {wall:.1f} s = {n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB; "
            f"in process (second call) {inproc:.2f} s = {n / inproc / 1e6:.2f} M samples/s"
        )
        if h == hours and hours >= 24:  # the row is a day's
            rate = n / wall / 1e6
            record("detect-sim-day", f"{rate:.2f} M samples/s, {peak:.2f} GiB", rate >= 3.0 and peak <= 1.0)
        log.unlink()
    assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the log's length"


def test_diagnose_on_a_long_simulated_200hz_log(tmp_path):
    """`fdtde diagnose` of a simulated day whose leak begins 10 min before its end, whole command (issue 22).

    ``FDTDE_SIM_DETECT_HOURS`` (default 1; the target: a day, >= 3 M samples/s, <= 1 GiB). The command
    detects over the whole log, then fits the bank on the window after the first alarm; its best
    hypothesis must be the simulated fault (the internal leak of eq. 3-4, abrupt: alpha 8) with its size
    within 10 %. On the paper's sine it is not isolated ("unknown": the valve's gain loss explains the
    change almost as well; a separation experiment tells them apart, docs/diagnosis.md).
    """
    hours = float(os.environ.get("FDTDE_SIM_DETECT_HOURS", "1"))
    cal = _simulated_calibration(tmp_path)
    rows = []
    for h in (hours / 4, hours):
        log, dur = tmp_path / "leak.mcap", h * 3600
        _simulated(log, dur, "--scenario", "leak-abrupt", "--fault-time", str(dur - 600), "--seed", "5")
        n = int(dur * 200) + 1
        wall, peak, p = _measured([*CLI, "diagnose", str(log), "--calibration", str(cal), "--json"])
        assert p.returncode == 0, p.stderr
        d = json.loads(p.stdout)
        rows.append(peak)
        print(
            f"\n{h:g} h simulated at 200 Hz, leak at {dur - 600:g} s ({n / 1e6:.1f} M samples): fdtde diagnose "
            f"{wall:.1f} s = {n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB; diagnosis {d['diagnosis']}, "
            f"first alarm {d['first_alarm_s']}"
        )
        assert d["first_alarm_s"] is not None and d["first_alarm_s"] >= dur - 600
        top = d["candidates"][0]
        print(f"the best hypothesis {top['fault']}, size {top['size']:.3g} (simulated: internal-leakage, 2.5e-08)")
        assert top["fault"] == "internal-leakage", d["candidates"][:2]
        assert abs(top["size"] - 2.5e-8) <= 0.1 * 2.5e-8  # the simulate default C_t0, within 10 %
        if h == hours and hours >= 24:  # the row is a day's
            rate = n / wall / 1e6
            record("diagnose-sim-day", f"{rate:.2f} M samples/s, {peak:.2f} GiB", rate >= 3.0 and peak <= 1.0)
        log.unlink()
    # a log of up to whole_samples is diagnosed whole (by design); beyond, on the alarm's window: bounded
    if hours / 4 * 3600 * 200 > DiagnosisSettings().whole_samples:
        assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the log's length"


def test_identify_on_a_long_simulated_200hz_log(tmp_path):
    """`fdtde identify` of what `fdtde simulate` writes: one stretch of MAX_SAMPLES, so memory does not grow.

    ``FDTDE_IDENTIFY_HOURS`` (default 1; issue 22: a day in <= 1 GiB). Before, a 6 h log took 3.5 min and 2.4 GiB.
    """
    hours = float(os.environ.get("FDTDE_IDENTIFY_HOURS", "1"))
    rows = []
    for h in (hours / 4, hours):
        log, out = tmp_path / "sim.mcap", tmp_path / "id.toml"
        subprocess.run([*CLI, "simulate", "--duration", str(h * 3600), "-o", str(log)], check=True, capture_output=True)
        wall, peak, p = _measured([*CLI, "identify", str(log), "-o", str(out)])
        assert p.returncode == 0, p.stderr
        rows.append(peak)
        print(f"\n{h:g} h simulated at 200 Hz: fdtde identify {wall:.1f} s, peak RSS {peak:.2f} GiB")
        if h == hours and hours >= 24:  # the row is a day's
            record("identify-sim-day", f"{wall:.0f} s, {peak:.2f} GiB", peak <= 1.0)
        log.unlink()
    assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the log's length"


def test_replay_a_window_of_a_long_simulated_200hz_log(tmp_path):
    """`fdtde replay` of a long log: refused whole (read no further than its cap), a window of it read alone.

    ``FDTDE_REPLAY_HOURS`` (default 1; issue 22: a day in <= 1 GiB): the whole log is refused with exit 2, an
    hour's window (720 k samples, the twin of three controllers) is replayed; both commands' peak RSS printed.
    """
    hours = float(os.environ.get("FDTDE_REPLAY_HOURS", "1"))
    log = tmp_path / "sim.mcap"
    subprocess.run([*CLI, "simulate", "--duration", str(hours * 3600), "-o", str(log)], check=True, capture_output=True)
    wall, peak, p = _measured([*CLI, "replay", str(log), "--mode", "twin"])
    refused = "replay a window" in p.stderr
    assert (p.returncode == 2 and refused) if hours * 3600 * 200 > 1_000_000 else p.returncode == 0, p.stderr
    print(f"\n{hours:g} h at 200 Hz, whole: exit {p.returncode} in {wall:.1f} s, peak RSS {peak:.2f} GiB")
    whole = f"refused in {wall:.1f} s at {peak:.2f} GiB" if p.returncode == 2 else f"{wall:.1f} s, {peak:.2f} GiB"
    whole_peak = peak
    t1 = min(hours * 3600, 3600 + min(3600, hours * 1800))
    wall, peak, p = _measured([*CLI, "replay", str(log), "--mode", "twin", "--window", f"{t1 - 3600:g},{t1:g}"])
    assert p.returncode == 0, p.stderr
    print(f"a window of {min(3600, t1):g} s: {wall:.1f} s, peak RSS {peak:.2f} GiB")
    if hours >= 24:  # the row is a day's
        record("replay-twin-day", f"{whole} / {wall:.1f} s, {peak:.2f} GiB", max(whole_peak, peak) <= 1.0)


def test_simulate_a_long_1khz_run(tmp_path):
    hours = float(os.environ.get("FDTDE_SIM_HOURS", "0.25"))
    preset = tmp_path / "paper-1khz.toml"
    text = (ROOT / "datasets" / "presets" / "paper.toml").read_text()
    preset.write_text(text.replace("sample_period = 0.005", "sample_period = 0.001"))
    rows = []
    for h in (hours / 4, hours):
        out = tmp_path / "sim.mcap"
        wall, peak, p = _measured(
            [*CLI, "simulate", "--preset", str(preset), "--duration", str(h * 3600), "-o", str(out)]
        )
        assert p.returncode == 0, p.stderr
        n = int(h * 3600 * 1000) + 1
        rows.append(peak)
        print(
            f"\nfdtde simulate {h:g} h at 1 kHz ({n / 1e6:.1f} M samples, {out.stat().st_size / 2**30:.2f} GiB): "
            f"{wall:.1f} s = {n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB"
        )
        out.unlink()
        if h == hours and hours >= 24:  # the row is a day's
            record("simulate-day", f"{wall:.0f} s, {peak:.2f} GiB", peak <= 1.0)
    assert rows[1] <= 1.15 * rows[0] + 0.05, "peak memory grows with the run's length"


def test_nightly_on_a_long_1khz_log(tmp_path):
    hours = float(os.environ.get("FDTDE_LONG_HOURS", "1"))
    cal_log = tmp_path / "healthy.mcap"
    synthetic_log(cal_log, 600_000, period=0.001, keep=False)
    cal = tmp_path / "calibration.json"
    subprocess.run(
        [*CLI, "calibrate", str(cal_log), "--preset", "paper", "--min-model-fit", "off", "-o", str(cal)],
        check=True,
        capture_output=True,
    )
    (tmp_path / "inbox").mkdir()
    n = int(hours * 3600 * 1000)
    synthetic_log(tmp_path / "inbox" / "day.mcap", n, period=0.001, keep=False)
    cfg = tmp_path / "nightly.toml"
    cfg.write_text(
        'inbox = "inbox"\nreports = "reports"\nhistory = "history.sqlite"\n'
        'calibration = "calibration.json"\npreset = "paper"\nmap = ""\nmaintenance_limit_ct = 2e-8\n'
    )
    wall, peak, p = _measured([*CLI, "nightly", "--config", str(cfg), "--date", "2026-12-15"])
    assert p.returncode == 0, p.stderr
    print(
        f"\nfdtde nightly of one {hours:g} h log at 1 kHz ({n / 1e6:.1f} M samples): {wall:.1f} s = "
        f"{n / wall / 1e6:.2f} M samples/s, peak RSS {peak:.2f} GiB"
    )
    assert peak < 1.5
    if hours >= 24:  # the row is a day's
        record("nightly-day-log", f"{wall:.0f} s, {peak:.2f} GiB", peak < 1.5)
