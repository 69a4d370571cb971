"""Figures without pyplot: the library draws on :class:`matplotlib.figure.Figure` objects.

A ``Figure`` made directly is not registered with pyplot, so drawing one neither needs nor
changes the backend: inline plots in a notebook keep working, a headless run needs no
``matplotlib.use("Agg")``, and there is no figure to close. ``savefig`` renders with Agg.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fdtde._util.atomic import atomic_output


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], **kw: Any) -> tuple[Any, Any]:
    """A new figure and its axes, like :func:`matplotlib.pyplot.subplots` without pyplot's state.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes.
    figsize : tuple of float
        Width and height [in].
    **kw
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``squeeze``, ...).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : Axes or ndarray of Axes
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kw)


def save_png(fig: Any, path: str | Path, *, dpi: int = 100, tight: bool = True) -> str:
    """Write ``fig`` as a PNG atomically (a temporary file, then renamed): the one way figures are saved.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        The ``.png`` file.
    dpi : int
        Resolution.
    tight : bool
        Lay the figure out tightly first.

    Returns
    -------
    str
        The file's name.
    """
    if tight:
        fig.tight_layout()
    with atomic_output(Path(path), "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path).name
