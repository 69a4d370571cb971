"""JSON messages of one layout parsed at once: one compiled pass finds the numbers outside strings, the
compiled Eisel–Lemire parser (:mod:`fdtde.io.foreign.floatparse`) converts them exactly, and each mapped
field's column is learned from the first message and checked against ``json.loads`` of 64."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np

from fdtde.io.foreign.fieldpath import get_path
from fdtde.io.foreign.floatparse import T_HI, T_LO, parse_numbers
from fdtde.io.foreign.signalmap import SignalMap, parse_field_path
from fdtde.io.mcap.format import Fallback

#: messages each learned field (a JSON column, a CDR offset) is checked on against the reference decoder
CHECKS = 64


def _numeric_leaves(obj, prefix=()):
    """Paths of the numeric leaves of a decoded JSON value, in document order."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numeric_leaves(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numeric_leaves(v, prefix + (i,))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield prefix


@nb.njit(cache=True)
def _number_spans(buf: np.ndarray, starts: np.ndarray, ends: np.ndarray):
    """One pass over the payloads ``buf[starts[m]:ends[m]]``: the byte spans of the numbers
    outside strings, and their count per message.

    Returns ``(begin, end, counts, ok)``; ``ok`` is False for escapes or literals
    (true/false/null), which the vectorized parse does not handle.
    """
    n = starts.shape[0]
    cap = 16
    for m in range(n):
        cap += (ends[m] - starts[m]) // 2 + 1
    sb = np.empty(cap, np.int64)
    se = np.empty(cap, np.int64)
    counts = np.zeros(n, np.int64)
    k = 0
    for msg in range(n):
        in_str = False
        in_num = False
        for i in range(starts[msg], ends[msg]):
            c = buf[i]
            if in_str:
                if c == 34:
                    in_str = False
                elif c == 92:
                    return sb[:k], se[:k], counts, False
                continue
            if c == 34:
                in_str = True
                if in_num:
                    se[k - 1] = i
                in_num = False
                continue
            isnum = (48 <= c <= 57) or c == 45 or c == 43 or c == 46 or (in_num and (c == 101 or c == 69))
            if isnum:
                if not in_num:
                    counts[msg] += 1
                    sb[k] = i
                    k += 1
                    in_num = True
                continue
            if in_num:
                se[k - 1] = i
            in_num = False
            if 97 <= c <= 122:
                return sb[:k], se[:k], counts, False
        if in_num:
            se[k - 1] = ends[msg]
    return sb[:k], se[:k], counts, True


def regular_json(
    buf: np.ndarray, sel: np.ndarray, lens: np.ndarray, smap: SignalMap, times_of: Callable[[], Any]
) -> Callable[[str], tuple[Any, np.ndarray]] | None:
    """Vectorized parse of JSON messages that all have the same layout, or None.

    One compiled pass finds the numbers outside string literals and
    :mod:`fdtde.io.foreign.floatparse` converts them exactly; a message layout with the same
    count of numbers everywhere gives a table whose columns are the numeric leaves, in
    document order. The column of each mapped field is taken from the first message and
    checked against ``json.loads`` of 64 messages.

    Parameters
    ----------
    buf : ndarray of uint8
        The decompressed records.
    sel : ndarray of int
        Each message record's offset in ``buf``.
    lens : ndarray of int
        Each record's length.
    smap : SignalMap
        The map (its time source must be the log or publish time).
    times_of : callable
        The messages' times [s], asked once the layout is found regular.

    Returns
    -------
    callable or None
        ``read(field) -> (times, values)``, raising :class:`~fdtde.io.mcap.format.Fallback` for a
        field that is not a numeric leaf or whose checks fail; None when the layout is irregular.
    """
    import json

    if smap.time.source not in ("log_time", "publish_time"):
        return None
    starts = sel + 31
    ends = sel + 9 + lens
    n = sel.size
    sb, se, counts, ok = _number_spans(buf, starts, ends)
    if not ok or np.any(counts != counts[0]):
        return None
    k = int(counts[0])
    total = k * n
    values, good = parse_numbers(buf, sb, se, T_HI, T_LO)
    for i in np.flatnonzero(~good):  # the rare numbers Eisel-Lemire leaves undecided
        values[i] = float(buf[sb[i] : se[i]].tobytes())
    if values.size != total:
        return None
    table = values.reshape(n, k)

    def payload(i):
        return buf[starts[i] : ends[i]].tobytes()

    first = json.loads(payload(0))
    leaves = list(_numeric_leaves(first))
    if len(leaves) != k:
        return None
    checks = np.unique(np.linspace(0, n - 1, min(CHECKS, n)).astype(int))
    decoded = {i: json.loads(payload(i)) for i in checks}
    times = times_of()

    def read(field):
        parts = tuple(parse_field_path(field)) if field else ()
        if parts not in leaves:
            raise Fallback("field is not a numeric leaf")
        col = table[:, leaves.index(parts)]
        for i in checks:
            if col[i] != float(get_path(decoded[i], list(parts), field)):
                raise Fallback("irregular layout")
        return times, col.copy()

    return read
