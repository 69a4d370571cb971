"""Exact decimal-to-double conversion in compiled code (the Eisel–Lemire algorithm).

Parsing the numbers of a million JSON messages with ``strtod``-class parsers costs about
250 ns a number here; this is the algorithm of Lemire, "Number parsing at a gigabyte per
second" (Software: Practice and Experience, 2021), as in the fast_float library: a
64-bit decimal significand ``w`` and a power of ten ``q`` are multiplied by a 128-bit
truncated (positive ``q``) or rounded-up (negative ``q``) power of five from a table, and the
result is correctly rounded except in rare, detected cases, which the caller parses with
Python's ``float`` instead. Written from the paper's description, not from its code; checked
against ``float`` on millions of random numbers (tests/test_floatparse.py).

Before it, Clinger's fast path: a significand below 2^53 times or over an exact power of ten up
to 10^22 is one correctly rounded operation (a DAQ's integers and short decimals all take it).
The result's bits are written into the output's memory directly: building a float from its bits
through a one-element array per number had made the parser 135 ns a number, against 20 ns now
(a real-rig CSV of 0.53 M numbers, 11 ms).
"""

from __future__ import annotations

import numba as nb
import numpy as np

Q_MIN, Q_MAX = -342, 308


def _table() -> tuple[np.ndarray, np.ndarray]:
    hi = np.empty(Q_MAX - Q_MIN + 1, np.uint64)
    lo = np.empty_like(hi)
    for i, q in enumerate(range(Q_MIN, Q_MAX + 1)):
        if q >= 0:
            v = 5**q
            bits = v.bit_length()
            v = v << (128 - bits) if bits < 128 else v >> (bits - 128)  # truncated
        else:
            d = 5 ** (-q)
            b = d.bit_length() + 127
            v = (1 << b) // d
            if v.bit_length() < 128:
                v = (1 << (b + 1)) // d
            v += 1  # rounded up
            if v.bit_length() > 128:
                v >>= 1
        hi[i] = v >> 64
        lo[i] = v & ((1 << 64) - 1)
    return hi, lo


T_HI, T_LO = _table()
MASK32 = np.uint64(0xFFFFFFFF)


@nb.njit(cache=True, inline="always")
def _mul128(a, b):
    # full 64 x 64 -> 128-bit product as (hi, lo)
    a_lo = a & MASK32
    a_hi = a >> np.uint64(32)
    b_lo = b & MASK32
    b_hi = b >> np.uint64(32)
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> np.uint64(32)) + (p1 & MASK32) + (p2 & MASK32)
    lo = (p0 & MASK32) | (mid << np.uint64(32))
    hi = p3 + (p1 >> np.uint64(32)) + (p2 >> np.uint64(32)) + (mid >> np.uint64(32))
    return hi, lo


@nb.njit(cache=True, inline="always")
def _clz(x):
    n = 0
    while n < 64 and not (x >> np.uint64(63 - n)) & np.uint64(1):
        n += 1
    return n


#: 10^0 … 10^22, each exact in a double (Clinger's fast path)
POW10 = np.array([10.0**i for i in range(23)])
TWO53 = np.uint64(1) << np.uint64(53)
SIGN = np.uint64(1) << np.uint64(63)


@nb.njit(cache=True, inline="always")
def to_bits(w, q, t_hi, t_lo):
    """The bits of ``w·10^q`` correctly rounded (the caller writes them into a float's memory).

    Parameters
    ----------
    w : int
        Decimal significand.
    q : int
        Decimal exponent.
    t_hi, t_lo : ndarray
        The power-of-five tables.

    Returns
    -------
    tuple
        ``(bits, ok)``: the double's IEEE 754 bits as uint64; ``ok`` False: use an exact parser.
    """
    if w == np.uint64(0):
        return np.uint64(0), True
    if q < Q_MIN or q > Q_MAX:
        return np.uint64(0), False
    lz = _clz(w)
    w = w << np.uint64(lz)
    idx = q - Q_MIN
    hi, lo = _mul128(w, t_hi[idx])
    if (hi & np.uint64(0x1FF)) == np.uint64(0x1FF):
        s_hi, s_lo = _mul128(w, t_lo[idx])
        lo2 = lo + s_hi
        if lo2 < lo:
            hi += np.uint64(1)
        lo = lo2
        if lo == np.uint64(0xFFFFFFFFFFFFFFFF) and (q < -27 or q > 55):
            return np.uint64(0), False
    upper = int(hi >> np.uint64(63))
    mantissa = hi >> np.uint64(upper + 9)
    power2 = ((((152170 + 65536) * q) >> 16) + 63) + upper - lz + 1023
    if power2 <= 0:
        return np.uint64(0), False  # subnormal: rare, leave it to the exact parser
    if lo <= np.uint64(1) and -4 <= q <= 23 and (mantissa & np.uint64(3)) == np.uint64(1):
        if (mantissa << np.uint64(upper + 9)) == hi:
            mantissa &= ~np.uint64(1)
    mantissa += mantissa & np.uint64(1)
    mantissa >>= np.uint64(1)
    if mantissa >= (np.uint64(2) << np.uint64(52)):
        mantissa = np.uint64(1) << np.uint64(52)
        power2 += 1
    mantissa &= ~(np.uint64(1) << np.uint64(52))
    if power2 >= 0x7FF:
        return np.uint64(0), False
    return mantissa | (np.uint64(power2) << np.uint64(52)), True


@nb.njit(cache=True)
def parse_numbers(buf, starts, ends, t_hi, t_lo):
    """Parse the JSON numbers ``buf[starts[i]:ends[i]]``.

    Parameters
    ----------
    buf : ndarray of uint8
        The text.
    starts, ends : ndarray of int64
        Byte range of each number.
    t_hi, t_lo : ndarray
        The Eisel-Lemire power-of-five tables.

    Returns
    -------
    tuple of ndarray
        Values and an ok mask (False: parse with the exact fallback).
    """
    n = starts.shape[0]
    vals = np.empty(n)
    raw = vals.view(np.uint64)  # Eisel-Lemire's results are written as bits (no array per number)
    ok = np.ones(n, np.bool_)
    for i in range(n):
        j = starts[i]
        e = ends[i]
        neg = False
        if buf[j] == 45:
            neg = True
            j += 1
        w = np.uint64(0)
        digits = 0
        q = 0
        seen = False
        # Integer and fraction digits are two loops on purpose: a shared helper measured 20-25 %
        # slower here. Beyond 19 significant digits w no longer fits and the number goes to the
        # exact parser (ok = False below), so neither loop scales w past that.
        while j < e and 48 <= buf[j] <= 57:
            d = buf[j] - 48
            if digits > 0 or d != 0:
                digits += 1
            if digits <= 19:
                w = w * np.uint64(10) + np.uint64(d)
            seen = True
            j += 1
        if j < e and buf[j] == 46:
            j += 1
            while j < e and 48 <= buf[j] <= 57:
                d = buf[j] - 48
                if digits > 0 or d != 0:
                    digits += 1
                if digits <= 19:
                    w = w * np.uint64(10) + np.uint64(d)
                    q -= 1
                seen = True
                j += 1
        if j < e and (buf[j] == 101 or buf[j] == 69):
            j += 1
            es = 1
            if j < e and (buf[j] == 45 or buf[j] == 43):
                if buf[j] == 45:
                    es = -1
                j += 1
            ex = 0
            k = j
            while j < e and 48 <= buf[j] <= 57:
                if ex < 100000:
                    ex = ex * 10 + (buf[j] - 48)
                j += 1
            if j == k:
                seen = False  # "1e", "1e+": no number (float() refuses them too)
            q += es * ex
        if not seen or j != e or digits > 19:
            ok[i] = False
            vals[i] = 0.0
            continue
        if w <= TWO53 and -22 <= q <= 22:  # Clinger: w and 10^|q| exact, one rounding
            v = float(w) * POW10[q] if q >= 0 else float(w) / POW10[-q]
            vals[i] = -v if neg else v
            continue
        bits, good = to_bits(w, q, t_hi, t_lo)
        ok[i] = good
        raw[i] = bits | (SIGN if neg else np.uint64(0))
    return vals, ok
