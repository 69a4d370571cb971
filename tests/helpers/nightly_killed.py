"""Run ``fdtde nightly`` and kill the process (``os._exit(99)``) after N logs are in the history.

The kill a crash-safety test needs, kept out of the library: ``python nightly_killed.py N ARGS...``
patches :meth:`fdtde.ops.history.History.record` in this process only.
"""

import os
import sys

from fdtde.cli import main
from fdtde.ops.history import History

after = int(sys.argv[1])
_record = History.record
done = [0]


def record(self, row):
    _record(self, row)
    done[0] += 1
    if done[0] >= after:
        os._exit(99)


History.record = record
sys.exit(main(sys.argv[2:]))
