"""Parse the value lists and ranges of a sweep: ``a,b,c``, ``lin:start:stop:num``, ``log:start:stop:num``."""

from __future__ import annotations

import math

import numpy as np

from fdtde._util.errors import UsageError


def parse_values(text: str, name: str, *, allow_zero: bool = False) -> list[float]:
    """Values of ``--name``; refuses empty or inverted ranges and negative (or zero) values.

    Parameters
    ----------
    text : str
        A list (``1,2,4``), ``lin:start:stop:num`` or ``log:start:stop:num``.
    name : str
        The option, for messages.
    allow_zero : bool
        Accept 0.

    Returns
    -------
    list of float

    Examples
    --------
    >>> parse_values("1,2,4", "alpha")
    [1.0, 2.0, 4.0]
    >>> parse_values("log:1e-9:1e-7:3", "ct0")
    [1e-09, 1e-08, 1e-07]
    """
    text = text.strip()
    if not text:
        raise UsageError(f"--{name} is empty")
    try:
        if text.startswith(("lin:", "log:")):
            kind, a, b, n = text.split(":")
            lo, hi, num = float(a), float(b), int(n)
            if num < 1:
                raise UsageError(f"--{name} {text!r}: the number of points must be >= 1")
            if hi < lo:
                raise UsageError(f"--{name} {text!r}: the range is inverted (stop < start)")
            if kind == "log":
                if lo <= 0:
                    raise UsageError(f"--{name} {text!r}: a log range needs a positive start")
                vals = np.geomspace(lo, hi, num)
            else:
                vals = np.linspace(lo, hi, num)
            values = [float(v) for v in vals]
        else:
            values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(
            f"--{name} {text!r}: not a list (a,b,c) or range (lin:start:stop:num, log:start:stop:num)"
        ) from None
    if not values:
        raise UsageError(f"--{name} is empty")
    for v in values:
        if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
            raise UsageError(f"--{name}: {v:g} is not allowed (values must be {'>= 0' if allow_zero else 'positive'})")
    if len(set(values)) != len(values):
        raise UsageError(f"--{name} {text!r}: repeated values")
    return values
