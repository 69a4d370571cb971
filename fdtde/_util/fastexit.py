"""End the ``fdtde`` command without tearing the interpreter down object by object.

After a command's last output, Python's finalization (every module's objects freed, Numba's and
LLVM's with them, then the C library's exit handlers) took 0.13 s for the imports alone and
0.25-0.75 s after real work (a 30 s detection 0.25-0.4 s, a sweep's main process 0.73 s; measured
from the command's last statement to the process's end) — time every command spent
after its work was done. :func:`exit_now` does what that exit owes the user and then ends the
process: the standard streams flushed, the ``atexit`` handlers run (``logging``'s, temporary
folders', ``weakref.finalize``'s), then :func:`os._exit`. Where another non-daemon thread is still
alive (a pool being joined, a write that has not finished), it leaves the exit to Python instead,
whose ``threading`` shutdown waits for them. Files the commands write are closed where they are
written (``with`` blocks, :mod:`fdtde._util.atomic`), so nothing else is left to flush.

A sweep's worker processes end the same way (:func:`spawn_context`): a spawned worker that has
loaded Numba spent 0.33-0.35 s tearing itself down after its last chunk, and the sweep waits for
its workers before it ends.
"""

from __future__ import annotations

import atexit
import multiprocessing.context as mpc
import os
import sys
import threading
from typing import NoReturn


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):  # a closed pipe (`fdtde ... | head`) or a closed stream: nothing to deliver
            pass


def _alone() -> bool:  # no other non-daemon thread that Python's exit would wait for
    return not any(t is not threading.main_thread() and not t.daemon for t in threading.enumerate())


def exit_now(code: int) -> NoReturn:
    """Flush, run the ``atexit`` handlers and end the process with ``code``.

    Parameters
    ----------
    code : int
        The exit code.
    """
    if not _alone():
        sys.exit(code)  # Python's own exit joins those threads
    _flush()
    atexit._run_exitfuncs()  # what the interpreter would run first on its way out
    _flush()
    os._exit(code)


class _QuickSpawnProcess(mpc.SpawnProcess):
    """A spawned process that ends with :func:`os._exit` once its target has returned."""

    def run(self) -> None:
        super().run()
        # the target returned: a pool worker has answered its last call (its result queue is written
        # synchronously); what is left is the interpreter's teardown. An exception skips this.
        if _alone():
            _flush()
            os._exit(0)


class _QuickSpawnContext(mpc.SpawnContext):
    Process = _QuickSpawnProcess


def spawn_context() -> mpc.SpawnContext:
    """A ``spawn`` context for process pools whose workers end without the interpreter's teardown.

    Returns
    -------
    multiprocessing.context.SpawnContext
        Pass as ``mp_context`` to :class:`concurrent.futures.ProcessPoolExecutor`.
    """
    return _QuickSpawnContext()
