"""The C allocator's settings for a command that processes long logs: peak memory that does not drift.

glibc raises its mmap threshold each time a large block is freed (up to 32 MB), so the arrays of a
long log's later chunks come from the heap, which fragments and keeps what it freed; each reading
thread also gets an arena of its own. The same `fdtde calibrate` of a 6 h log peaked at 1.24 GiB in
one run and 1.47 GiB in the next. The command line fixes the threshold and the trim
threshold where glibc's own adjustment ends (:data:`MMAP_THRESHOLD` 32 MB, :data:`TRIM_THRESHOLD`
64 MB: the same from the first allocation, so the peak does not depend on the order blocks were
freed in) and allows at most :data:`ARENAS` arenas. A smaller threshold maps and faults in afresh
every chunk's larger arrays, and a fixed threshold alone leaves the trim threshold at 128 kB, so the
heap's top is handed back and faulted in again after every chunk: with 4 MB and no trim threshold,
`fdtde calibrate` of a 1 kHz day took 198 s with 16 M page faults (80 s of
system time) against 140 s, 1.3 M faults, 30 s with these settings, at 0.77 against 0.86 GiB peak; `fdtde
detect` of a simulated 200 Hz day 8.6-9.6 s, 1.5 M faults, against 7.7-8.3 s, 0.35 M (a 2-core
machine). A 1 MB threshold had given 31 s against 21 s for a 6 h calibration.
``FDTDE_MALLOC=default`` leaves the allocator as it is, as do environments that set
``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_`` or ``MALLOC_ARENA_MAX`` themselves, and C
libraries other than glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

#: arrays of at least this many bytes are mapped (and returned to the system when freed)
MMAP_THRESHOLD = 32 << 20
#: free memory at the heap's top kept for the next allocations rather than handed back
TRIM_THRESHOLD = 64 << 20
#: allocator arenas at most (the main thread, and the reading threads sharing one)
ARENAS = 2
_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters
_M_MMAP_THRESHOLD = -3
_M_ARENA_MAX = -8


def tune_malloc() -> bool:
    """Set glibc's mmap and trim thresholds and arena count for this process (see the module docstring).

    Returns
    -------
    bool
        Whether they were set.
    """
    if not sys.platform.startswith("linux") or os.environ.get("FDTDE_MALLOC") == "default":
        return False
    if any(k in os.environ for k in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_ARENA_MAX")):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False  # not glibc (musl has no mallopt)
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    settings = ((_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD), (_M_ARENA_MAX, ARENAS))
    return all([bool(mallopt(param, value)) for param, value in settings])
