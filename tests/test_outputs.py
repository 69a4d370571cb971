"""Time-series outputs: the format follows the extension, reads back exactly, fails naming the user's file."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from fdtde._util.atomic import atomic_output, write_text_atomic
from fdtde._util.errors import UsageError
from fdtde.io.reader import load_log
from fdtde.io.series import output_format


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def residual_ref(log_dir):
    import fdtde

    return fdtde.residual(log_dir / "leak5.mcap")


@pytest.mark.parametrize("ext", [".csv", ".parquet"])
def test_residual_reads_back_bit_for_bit(ext, log_dir, tmp_path, residual_ref):
    out = tmp_path / f"r{ext}"
    proc = _cli("residual", log_dir / "leak5.mcap", "-o", out, "--json")
    assert proc.returncode == 0, proc.stderr
    assert f'"format": "{ext[1:]}"' in proc.stdout
    df = pd.read_csv(out) if ext == ".csv" else pq.read_table(out).to_pandas()
    ref = residual_ref.to_dataframe()
    assert list(df.columns) == list(ref.columns)
    for c in ref.columns:
        np.testing.assert_array_equal(df[c].to_numpy(), ref[c].to_numpy())
    if ext == ".parquet":
        assert out.read_bytes()[:4] == b"PAR1"  # not CSV text under a .parquet name


def test_residual_to_mcap_carries_the_log_and_the_residual(log_dir, tmp_path, residual_ref):
    out = tmp_path / "r.mcap"
    assert _cli("residual", log_dir / "leak5.mcap", "-o", out).returncode == 0
    run = load_log(out)
    np.testing.assert_array_equal(run["delta_hat"], residual_ref.delta_hat)
    np.testing.assert_array_equal(run["psi2"], residual_ref.psi[:, 1])
    np.testing.assert_array_equal(run["y"], load_log(log_dir / "leak5.mcap")["y"])


@pytest.mark.parametrize("name", ["x.json", "x.xlsx", "x"])
def test_an_extension_that_cannot_be_written_is_refused_with_the_list(name, log_dir, tmp_path):
    proc = _cli("residual", log_dir / "h1.mcap", "-o", tmp_path / name)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and ".csv, .parquet, .mcap" in proc.stderr
    assert not (tmp_path / name).exists()


def test_output_format_is_case_insensitive_and_checked():
    assert output_format("A.PARQUET") == ".parquet"
    with pytest.raises(UsageError, match="use one of .mcap"):
        output_format("a.csv", (".mcap",))


def test_a_failed_write_names_the_users_file_not_the_temporary_one(log_dir):
    proc = _cli("residual", log_dir / "h1.mcap", "-o", "/proc/x.csv")
    assert proc.returncode == 1
    assert "/proc/x.csv" in proc.stderr and ".tmp" not in proc.stderr and "Traceback" not in proc.stderr


def test_atomic_output_leaves_nothing_behind_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    write_text_atomic(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_output(target, "w") as fh:
            fh.write("half")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    with pytest.raises(OSError) as info:
        write_text_atomic("/proc/fdtde-test.txt", "y")
    assert info.value.filename == "/proc/fdtde-test.txt"


def test_detect_writes_the_statistic_and_alarm_signal(log_dir, tmp_path):
    cal = tmp_path / "cal.json"
    assert _cli("calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "-o", cal).returncode == 0
    out = tmp_path / "d.parquet"
    proc = _cli("detect", log_dir / "leak5.mcap", "--calibration", cal, "-o", out)
    assert proc.returncode == 0, proc.stderr
    df = pq.read_table(out).to_pandas()
    assert list(df.columns) == ["t", "statistic", "alarm"] and df["alarm"].any()
