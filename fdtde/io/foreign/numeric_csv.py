"""The columns of a plain numeric CSV without pandas: a DAQ's export, one header line and numbers.

``pandas.read_csv`` takes 0.7-0.8 s to import and 50 ms to parse one of the real rig's 31 000-row
files; the 20 runs of its day cost a calibration 1.8 s before any fit. Most bench exports are as
plain as a CSV can be: one header line of names, then rows of numbers with the same count of fields.
Those are split here with numpy and their numbers converted by the compiled, correctly rounded
parser of :mod:`fdtde.io.foreign.floatparse` (the JSON reader's); a number it cannot decide, or a
cell that is not a plain number (``nan``, ``1.5e3 ``, ``NA``, empty), is converted as pandas'
``to_numeric(errors="coerce")`` would: Python's ``float`` of the text, NaN where that fails.

Anything less plain (comments, quotes, blank lines inside, a row with another count of fields, a
name given twice or not at all, bytes that are not UTF-8) returns None, and the caller reads the
file with pandas as before.
"""

from __future__ import annotations

import numpy as np

from fdtde.io.foreign.floatparse import T_HI, T_LO, parse_numbers

_NL, _CR = 10, 13


def numeric_columns(data: bytes, sep: str) -> dict[str, np.ndarray] | None:
    """The columns of CSV text ``data`` whose fields are separated by ``sep``, or None when not plain.

    Parameters
    ----------
    data : bytes
        The file's contents.
    sep : str
        The one-character delimiter.

    Returns
    -------
    dict of str to ndarray or None
        Column name (stripped) to float values, in the header's order; None: read it with pandas.
    """
    if len(sep) != 1 or b"#" in data or b'"' in data or b"\x00" in data:
        return None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    if data.startswith(b"\xef\xbb\xbf"):  # a BOM: pandas drops it from the first name
        data = data[3:]
    end = data.find(b"\n")
    if end < 0:
        return None
    names = [n.strip() for n in data[:end].decode("utf-8").rstrip("\r").split(sep)]
    if not all(names) or len(set(names)) != len(names):
        return None
    k = len(names)
    buf = np.frombuffer(data, np.uint8)
    body_start = end + 1
    stop = len(data)
    while stop > body_start and buf[stop - 1] in (_NL, _CR):  # trailing newlines end the file, no row
        stop -= 1
    if stop <= body_start:
        return {n: np.empty(0) for n in names}
    body = buf[body_start:stop]
    newlines = np.flatnonzero(body == _NL)
    n_rows = newlines.size + 1
    seps = np.flatnonzero(body == ord(sep))
    if seps.size != n_rows * (k - 1):
        return None
    row_starts = np.concatenate([[0], newlines + 1])
    line_ends = np.append(newlines, body.size)
    while True:  # a CRLF line's content ends before its CRs (some loggers end lines with CR CR LF)
        cr = (line_ends > row_starts) & (body[np.maximum(line_ends - 1, 0)] == _CR)
        if not cr.any():
            break
        line_ends[cr] -= 1
    starts = np.empty((n_rows, k), np.int64)  # each field's first byte and the byte after its last
    ends = np.empty((n_rows, k), np.int64)
    starts[:, 0] = row_starts
    ends[:, k - 1] = line_ends
    if k > 1:
        per_row = np.diff(np.searchsorted(seps, np.concatenate([[-1], line_ends])))  # separators in each line
        if np.any(per_row != k - 1):
            return None
        grid = seps.reshape(n_rows, k - 1)
        starts[:, 1:] = grid + 1
        ends[:, : k - 1] = grid
    elif np.any(line_ends <= row_starts):
        return None  # a blank line in a one-column file (pandas skips it)
    first, after = starts.ravel(), ends.ravel()
    values, good = parse_numbers(body, first, after, T_HI, T_LO)
    for i in np.flatnonzero(~good):  # not a plain number, or one Eisel-Lemire leaves undecided
        values[i] = _coerce(body[first[i] : after[i]].tobytes())
    columns = np.ascontiguousarray(values.reshape(n_rows, k).T)  # one copy: each column a contiguous row
    return {name: columns[j] for j, name in enumerate(names)}


def _coerce(text: bytes) -> float:
    """A cell as ``pandas.to_numeric(errors="coerce")`` reads it: its number, else NaN."""
    s = text.decode("utf-8").strip()
    if not s or "_" in s:  # Python's float reads digit grouping ("1_000"); pandas does not
        return float("nan")
    try:
        return float(s)
    except ValueError:
        return float("nan")
