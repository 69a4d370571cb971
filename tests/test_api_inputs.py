"""One way a log reaches every API function: a path, a Run or an open log, with the same map, preset,
repair and salvage, on a log of the real pump rig's raw CSV shape (a small synthetic one written
here from the rig's preset; the real recordings stay in ../shared/data/real-eha/)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fdtde
from fdtde._util.errors import InputError, UsageError

ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "datasets" / "maps" / "real-eha.toml"
#: channel -> (signal, scale, offset) of datasets/maps/real-eha.toml: the rig logs integer counts
CHANNELS = {
    "ADC1_Channel_2": ("p1", 6250.0, -62500.0),
    "ADC1_Channel_3": ("p2", 7576.0, -1833300.0),
    "ADC1_Channel_9": ("u", 1.0, 0.0),
    "ADC1_Channel_10": ("u", 1.0, 0.0),  # aux_speed: the measured speed, here the command itself
    "ADC1_Channel_13": ("y_d", 2.5e-5, 0.0),
    "ADC1_Channel_14": ("y", 2.5e-5, 0.0),
}


def write_rig_csv(path: Path, run, *, dead_p1_from_s: float | None = None) -> Path:
    """``run`` (of the real-eha preset) as the rig's logger writes it: ms, ';', every channel in counts."""
    t_ms = np.round((run.time - run.time[0]) * 1e3).astype(np.int64)
    cols = {"time": t_ms}
    for ch, (sig, scale, offset) in CHANNELS.items():
        counts = np.round((np.asarray(run[sig], float) - offset) / scale).astype(np.int64)
        if ch == "ADC1_Channel_2" and dead_p1_from_s is not None:
            counts[t_ms >= dead_p1_from_s * 1e3] = round(-offset / scale)  # 0 bar
        cols[ch] = counts
    cols["ADC1_Channel_12"] = np.zeros_like(t_ms)  # aux_duty
    table = np.column_stack(list(cols.values()))
    body = "\n".join(";".join(map(str, row)) for row in table)
    path.write_text(";".join(cols) + "\n" + body + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    runs = {f"h{s}": fdtde.simulate(preset="real-eha", controller="pid", duration_s=12.0, seed=s) for s in (1, 2, 3)}
    paths = {k: write_rig_csv(d / f"{k}.csv", r) for k, r in runs.items()}
    paths["dead"] = write_rig_csv(d / "dead.csv", runs["h3"], dead_p1_from_s=8.0)
    cal = fdtde.calibrate([paths["h1"], paths["h2"]], read={"map": MAP}, detector="threshold-normalized")
    return paths, cal


def _forms(path):
    """The same log as a path, a Run and an open log (chunks)."""
    return {
        "path": path,
        "run": fdtde.load_log(path, map=MAP),
        "chunks": fdtde.open_log(path, map=MAP),
    }


def test_a_rig_csv_reads_with_the_maps_preset_without_being_told(rig):
    paths, _ = rig
    run = fdtde.load_log(paths["h1"], map=MAP)  # the map names preset real-eha: the rpm command is plausible
    assert np.max(np.abs(run["u"])) > 100 and "aux_speed" in run.signals


@pytest.mark.parametrize("form", ["path", "run", "chunks"])
def test_every_function_takes_a_path_a_run_and_chunks(rig, form):
    paths, cal = rig
    healthy, dead = _forms(paths["h3"])[form], _forms(paths["dead"])[form]
    assert cal.preset.plant.pump
    rig_read = fdtde.ReadOptions(map=MAP)
    for det in (fdtde.evaluate(healthy, cal, read=rig_read), cal.evaluate(_forms(paths["h3"])[form], read=rig_read)):
        assert not det.sensor_faults and det.coverage is not None
    d = fdtde.diagnose(dead, cal, read=rig_read)
    assert d.diagnosis == "pressure-sensor-dead" and d.signal == "P1"
    d2 = cal.diagnose(_forms(paths["dead"])[form], read={"map": MAP})
    assert d2.diagnosis == "pressure-sensor-dead" and abs(d2.isolated_at_s - 8.0) < 0.5
    res = fdtde.residual(_forms(paths["h3"])[form], read=rig_read)
    assert np.isfinite(res.delta_hat[len(res.delta_hat) // 2 :]).all()


def test_identify_takes_several_pump_logs_and_speaks_of_a_pump(rig):
    paths, _ = rig
    r = fdtde.identify([paths["h1"], fdtde.load_log(paths["h2"], map=MAP), paths["h3"]], read={"map": MAP})
    assert type(r).__name__ == "PumpIdentification"
    assert {"h_a", "h_c", "h_b"} <= set(r.estimates)
    assert not any("valve" in why for why in r.refused)
    with pytest.raises(UsageError, match="groups="):
        fdtde.identify([paths["h1"], paths["h2"]], read={"map": MAP}, groups=["1"])


def test_replay_names_a_pumps_command_a_speed(rig):
    paths, _ = rig
    rep = fdtde.replay(paths["h1"], read={"map": MAP}, controllers=("pid",))
    d = rep.to_dict()
    assert d["command_unit"] == "rpm" and "rms_effort_rpm" in d["controllers"]["pid"]
    assert "rms_command_diff_rpm" in d["controllers"]["pid"] and "rms_effort_v" not in d["controllers"]["pid"]


def test_read_options_are_one_object_and_refuse_what_they_do_not_know(rig):
    paths, cal = rig
    # a dict names some options; the function's preset reads a foreign log unless read= names one
    assert fdtde.ReadOptions.of({"map": MAP}, preset="real-eha") == fdtde.ReadOptions(map=MAP, preset="real-eha")
    assert fdtde.ReadOptions.of(fdtde.ReadOptions(preset="paper"), preset="real-eha").preset == "paper"
    with pytest.raises(UsageError, match="read= has no option 'mapp'"):
        fdtde.evaluate(paths["h3"], cal, read={"mapp": MAP})
    with pytest.raises(UsageError, match="read= is a ReadOptions or a dict"):
        fdtde.residual(paths["h3"], read=str(MAP))
    # without the map the rig's CSV is refused with the way to read it, from every function alike
    with pytest.raises(InputError, match="pass --map FILE"):
        fdtde.evaluate(paths["h3"], cal)


def test_errors_lead_to_the_right_map(rig, tmp_path):
    paths, _ = rig
    with pytest.raises(InputError, match=r"pass --map FILE \(map= in Python\).*real-eha\.toml"):
        fdtde.load_log(paths["h1"])
    with pytest.raises(InputError, match="is for MCAP logs and ROS 2 bags"):
        fdtde.load_log(paths["h1"], map=ROOT / "datasets" / "maps" / "ros2-bench.toml")
    raw = tmp_path / "raw.toml"  # the rig's map without the pressures' scales: counts where Pa belong
    text = MAP.read_text().replace("scale = 6250.0\noffset = -62500.0\n", "").replace('preset = "real-eha"', "")
    raw.write_text(text.replace("scale = 7576.0\noffset = -1833300.0\n", ""))
    with pytest.raises(InputError) as exc:
        fdtde.load_log(paths["h1"], map=raw, preset="real-eha")
    assert "raw counts" in str(exc.value) and "psi" not in str(exc.value)


def test_a_path_that_is_not_a_log_is_a_usage_error():
    with pytest.raises(UsageError, match="a log is a path, a Run or an open log"):
        fdtde.evaluate(42, fdtde.calibrate([fdtde.sample_logs()["healthy-1"]], validate=False))
