"""``python -m stick_mj``: the ``stick-mj`` command line."""

from stick_mj.cli import entry

entry()
