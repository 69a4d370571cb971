"""``python -m fdtde.cli``: the ``fdtde`` command."""

from fdtde.cli import command

command()
