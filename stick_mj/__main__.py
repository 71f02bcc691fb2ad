"""``python -m stick_mj``: the ``stick-mj`` command line."""

from stick_mj.infra import interrupt

interrupt.exit_at_once("stick-mj")  # first: a signal during the imports below is exit 130 / 143, no traceback

from stick_mj.commands.cli import entry  # noqa: E402

entry()
