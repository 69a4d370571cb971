"""Which logs may train the fold that holds out a group (the held-out checks of calibrations and sensors)."""

from __future__ import annotations


def unseen(label: str, group: str) -> bool:
    """Whether a log labelled ``label`` may train the fold that holds out ``group``: another group, and for
    compound groups (``day+profile``: ``"d3|sine"``) another value of every part (the fold's day *and*
    profile unseen).

    Parameters
    ----------
    label, group : str

    Returns
    -------
    bool
    """
    if "|" not in group:
        return label != group
    return all(a != b for a, b in zip(label.split("|"), group.split("|")))
