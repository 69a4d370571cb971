"""A warning once per cause: a logging filter that lets a message template through once per process.

A sweep or a study runs the same simulation thousands of times; the same warning (a reference
whose jerk exceeds the SOED's constant) said once per run buries everything else. A logger that
takes :data:`ONCE` says each of its messages once per process (a command), by template: the first
occurrence with its numbers, then nothing more of that kind.
"""

from __future__ import annotations

import logging


class OncePerCause(logging.Filter):
    """Pass the first record of each (logger, message template); drop the repeats."""

    def __init__(self) -> None:
        super().__init__()
        self._seen: set[tuple[str, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        """True for a cause not seen before (``record.msg``, the template, is the cause)."""
        key = (record.name, str(record.msg))
        if key in self._seen:
            return False
        self._seen.add(key)
        return True

    def reset(self) -> None:
        """Forget what was said (a new command in the same process)."""
        self._seen.clear()


#: the process's filter: ``logger.addFilter(ONCE)``
ONCE = OncePerCause()
