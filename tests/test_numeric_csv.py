"""The pandas-free reader of plain numeric CSVs gives pandas' columns, and declines what is not plain."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fdtde.io.foreign.numeric_csv import numeric_columns
from pipelines.real_bench import study as rb

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("FDTDE_REAL_EHA") or ROOT.parent / "shared" / "data" / "real-eha")


def _pandas(text: bytes, sep: str) -> dict[str, np.ndarray]:
    """What fdtde read before: pandas' C parser and to_numeric(errors="coerce") per column."""
    import io

    df = pd.read_csv(io.BytesIO(text), sep=sep, engine="c", comment="#")
    return {str(c).strip(): pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float) for c in df.columns}


def _same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)  # NaN equal to NaN, otherwise bit for bit


@pytest.mark.parametrize("sep", [";", ",", "\t", "|"])
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_random_numbers_read_as_pandas_reads_them(sep, newline):
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.normal(0, 1e5, 300), rng.integers(-5000, 5000, 300), rng.uniform(-1, 1, 300) * 1e-12])
    cols = {"time": np.arange(300) * 0.001, "a": x[:300], "b": x[300:600], "c": x[600:]}
    # written with repr (shortest round trip), %.17g and a fixed format: all decimal spellings a DAQ writes
    fmts = {"time": "{:.3f}", "a": "{!r}", "b": "{:d}", "c": "{:.17g}"}
    lines = [sep.join(cols)]
    for i in range(300):
        cells = (fmts[k].format(int(cols[k][i]) if k == "b" else float(cols[k][i])) for k in cols)
        lines.append(sep.join(cells))
    text = (newline.join(lines) + newline).encode()
    got = numeric_columns(text, sep)
    assert got is not None
    _same(got, _pandas(text, sep))
    np.testing.assert_array_equal(got["a"], cols["a"])  # repr round-trips exactly


def test_cells_that_are_not_plain_numbers_are_coerced_as_pandas_coerces_them():
    text = b"t;x;y\n0;1.5;nan\n1;;2\n2;NA;inf\n3; 4 ;-inf\n4;1e-3;abc\n5;-0;1E+2\n6;1_000;.5\n7;1e;+5\n8;.;1.\n"
    got = numeric_columns(text, ";")
    assert got is not None
    _same(got, _pandas(text, ";"))


def test_a_file_without_rows_and_one_without_a_final_newline():
    _same(numeric_columns(b"a,b\n", ","), {"a": np.empty(0), "b": np.empty(0)})
    text = b"a,b\n1,2\n3,4"
    _same(numeric_columns(text, ","), _pandas(text, ","))


@pytest.mark.parametrize(
    "text",
    [
        b"# a comment\na;b\n1;2\n",  # comments
        b'"a";"b"\n1;2\n',  # quotes
        b"a;b\n1;2\n\n3;4\n",  # a blank line inside
        b"a;b\n1;2\n3;4;5\n",  # a row too long
        b"a;b\n1;2\n3\n",  # a row too short
        b"a;a\n1;2\n",  # a name twice
        b"a;\n1;2\n",  # a name missing
        b"a;b\n1;\xff\n",  # not UTF-8
        b"a;b",  # no line end at all
    ],
)
def test_what_is_not_plain_goes_to_pandas(text):
    assert numeric_columns(text, ";") is None


@pytest.mark.skipif(not rb.rig_files(DATA), reason=rb.missing_data_message(DATA))
def test_the_real_rigs_files_read_as_pandas_read_them():
    for f in rb.rig_files(DATA)[:4]:
        data = f.read_bytes()
        _same(numeric_columns(data, ";"), _pandas(data, ";"))
