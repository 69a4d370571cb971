"""Small Markdown and CSV table writers shared by the reports."""

from __future__ import annotations

import csv
import io
from typing import Any
from collections.abc import Sequence


def fmt(v: Any, digits: int = 4) -> str:
    """Numbers to compact text (``—`` for None).

    Parameters
    ----------
    v : object
        A cell.
    digits : int
        Significant digits.

    Returns
    -------
    str
    """
    if v is None:
        return "—"
    if isinstance(v, float):
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
            return f"{v:.3g}"
        return f"{v:.{digits}g}"
    return str(v)


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table (cells escaped for ``|``).

    Parameters
    ----------
    headers : sequence of str
        Column names.
    rows : sequence of sequence
        Cells.

    Returns
    -------
    str
    """

    def cell(v: Any) -> str:
        return fmt(v).replace("|", "\\|")

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def csv_text(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """The same table as CSV text.

    Parameters
    ----------
    headers : sequence of str
        Column names.
    rows : sequence of sequence
        Cells.

    Returns
    -------
    str
    """
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(headers)
    w.writerows(rows)
    return buf.getvalue()
