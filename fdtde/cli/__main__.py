"""``python -m fdtde.cli``: the ``fdtde`` command."""

import sys

from fdtde.cli import main

sys.exit(main())
