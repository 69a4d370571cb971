"""Which detector a calibration uses when none is asked for: ``auto`` where the logs allow its check.

``auto`` (:func:`fdtde.calibration.validation.select_detector`) picks a detector by calibrating each
on all groups of healthy logs but one and counting its alarms on the group left out. That check
needs at least two groups and enough healthy time to mean something: on two 30 s logs (0.016 h) it
picked ``threshold-normalized``, whose threshold, learned on a minute, alarmed on an unseen healthy
run of the same bench. Calibrated on a quarter of an hour over six days and two profiles, its pick
raised no false alarm in half an hour of unseen days and all four profiles
(``python -m pipelines.robustness.auto_unseen``, own simulation). So the default is ``auto`` from
:data:`AUTO_MIN_HOURS` of healthy logs in :data:`AUTO_MIN_GROUPS` groups or more, and the paper's
``threshold`` below that, with a sentence saying which and why.
"""

from __future__ import annotations

#: healthy hours the default needs before it lets ``auto`` choose (what pipelines/robustness/auto_unseen.py measured)
AUTO_MIN_HOURS = 0.25
#: held-out groups ``auto``'s check needs
AUTO_MIN_GROUPS = 2
#: the detector below those
FALLBACK = "threshold"


def default_detector(groups: int, hours: float, *, what: str = "log") -> tuple[str, str]:
    """The detector a calibration with none asked for uses, and why.

    Parameters
    ----------
    groups : int
        Held-out groups the logs form (``group_by``).
    hours : float
        Healthy hours of all the logs.
    what : str
        What a group is (``log``, ``day``...), for the sentence.

    Returns
    -------
    (detector, why)
        ``"auto"`` or :data:`FALLBACK`, and one sentence for the terminal and the file.
    """
    if groups >= AUTO_MIN_GROUPS and hours >= AUTO_MIN_HOURS:
        return "auto", (
            f"the default, auto: {groups} held-out {what} groups and {hours:.3g} h of healthy logs let it check "
            f"its pick (it needs {AUTO_MIN_GROUPS} groups and {AUTO_MIN_HOURS:g} h); --detector threshold "
            "(detector='threshold') gives the paper's |delta_hat| threshold"
        )
    short = []
    if groups < AUTO_MIN_GROUPS:
        short.append(f"{groups} {what} group{'s' if groups != 1 else ''} (it needs {AUTO_MIN_GROUPS} to hold one out)")
    if hours < AUTO_MIN_HOURS:
        short.append(f"{hours:.3g} h of healthy logs (it needs {AUTO_MIN_HOURS:g} h)")
    return FALLBACK, (
        f"the paper's threshold on |delta_hat|: the default would be auto, but these logs give "
        f"{' and '.join(short)} to check its pick; give more healthy logs, or --detector auto "
        "(detector='auto') to let it choose anyway"
    )


__all__ = ["AUTO_MIN_GROUPS", "AUTO_MIN_HOURS", "FALLBACK", "default_detector"]
