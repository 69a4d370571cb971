"""`fdtde excite`: identification references that respect the limits given, readable by fdtde and Foxglove."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fdtde._util.errors import UsageError
from fdtde.experiments.excite import excitation, write_excitation
from fdtde.sim.references import make_reference


@pytest.mark.parametrize("kind", ["multisine", "chirp"])
def test_the_reference_stays_within_its_limits_and_starts_at_rest(kind, paper):
    exc = excitation(paper, kind=kind, duration_s=40.0, travel=0.012, speed=0.008, pressure=9e6)
    d = exc.derivatives
    assert np.max(np.abs(d[:, 0])) <= 0.012 + 1e-9 and np.max(np.abs(d[:, 1])) <= 0.008 * 1.001
    acc_limit = paper.plant.g_a * 9e6 - (paper.plant.g_b + paper.plant.k_f) * 0.008
    assert exc.limits["acceleration_m_s2"] == pytest.approx(acc_limit)
    assert np.max(np.abs(d[:, 2])) <= acc_limit * 1.001
    assert abs(d[0, 1]) < 1e-6 and np.max(np.abs(d[:, 1])) > 0.5 * 0.008  # moves, from rest
    assert exc.time[1] - exc.time[0] == paper.sensors.sample_period


def test_the_files_read_back(paper, tmp_path):
    exc = excitation(paper, duration_s=20.0)
    files = write_excitation(exc, tmp_path / "e.csv", tmp_path / "e.mcap")
    assert files == [str(tmp_path / "e.csv"), str(tmp_path / "e.mcap")]
    ref = make_reference(f"csv:{tmp_path / 'e.csv'}")
    np.testing.assert_allclose(ref.derivatives(exc.time)[:, 0], exc.derivatives[:, 0], atol=1e-12)
    from mcap.reader import make_reader

    with open(tmp_path / "e.mcap", "rb") as fh:
        msgs = [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(topics=["/fdtde/reference"])]
    assert len(msgs) == exc.time.size and msgs[100]["y_d"] == pytest.approx(exc.derivatives[100, 0])


def test_limits_that_leave_no_room_are_refused(paper):
    with pytest.raises(UsageError, match="lower the speed"):
        excitation(paper, speed=0.02, pressure=1e6)
    with pytest.raises(UsageError):
        excitation(paper, f_min=2.0, f_max=1.0)


def test_the_command_writes_csv_and_mcap(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fdtde.cli",
            "excite",
            "--kind",
            "chirp",
            "--duration",
            "20",
            "-o",
            tmp_path / "x.csv",
            "--json",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["peaks"]["speed_m_s"] <= 0.010 * 1.001 and (tmp_path / "x.mcap").stat().st_size > 1000
