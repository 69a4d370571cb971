"""A compiled function's serial twin, cached apart from it.

Numba names a function's on-disk cache after its qualified name and line, and keys the entries
inside by signature only: ``nb.njit(parallel=True)(f)`` and ``nb.njit()(f)`` of the same ``f``
share one cache file, and whichever compiled first is loaded for both (measured here: the
"serial" closed loop ran on two threads, or the parallel one on one). A twin compiled from a copy
of the function under another name gets its own cache.
"""

from __future__ import annotations

import types
from collections.abc import Callable


def renamed(func: Callable, name: str) -> Callable:
    """A copy of the plain Python function ``func`` named ``name`` (code, globals and defaults shared).

    Parameters
    ----------
    func : function
        The function (a dispatcher's ``py_func``).
    name : str
        The copy's name and qualified name.

    Returns
    -------
    function
    """
    g = types.FunctionType(func.__code__, func.__globals__, name, func.__defaults__, func.__closure__)
    g.__qualname__ = name
    g.__doc__ = func.__doc__
    g.__module__ = func.__module__
    return g
