"""The C allocator's settings for a command that processes long logs: peak memory that does not drift.

glibc raises its mmap threshold each time a large block is freed (up to 32 MB), so the arrays of a
long log's later chunks come from the heap, which fragments and keeps what it freed; each reading
thread also gets an arena of its own. The same `fdtde calibrate` of a 6 h log peaked at 1.24 GiB in
one run and 1.47 GiB in the next (2026-12-20). A fixed threshold of :data:`MMAP_THRESHOLD` (a
larger array is mapped, and returned to the system when freed) and at most :data:`ARENAS` arenas:
1.01 GiB, run after run, and no slower (21 s either way; a 1 MB threshold gave 0.97 GiB but 31 s:
every array's pages faulted in afresh). The command line sets them; importing fdtde does not.
``FDTDE_MALLOC=default`` leaves the allocator as it is, as do environments that set
``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_ARENA_MAX`` themselves, and C libraries other than glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

#: arrays of at least this many bytes are mapped (and returned to the system when freed)
MMAP_THRESHOLD = 4 << 20
#: allocator arenas at most (the main thread, and the reading threads sharing one)
ARENAS = 2
_M_MMAP_THRESHOLD = -3  # glibc's mallopt parameters
_M_ARENA_MAX = -8


def tune_malloc() -> bool:
    """Set glibc's mmap threshold and arena count for this process (see the module docstring).

    Returns
    -------
    bool
        Whether they were set.
    """
    if not sys.platform.startswith("linux") or os.environ.get("FDTDE_MALLOC") == "default":
        return False
    if "MALLOC_MMAP_THRESHOLD_" in os.environ or "MALLOC_ARENA_MAX" in os.environ:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False  # not glibc (musl has no mallopt)
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_ARENA_MAX, ARENAS))
