"""``python -m stick_mj``: the ``stick-mj`` command line."""

import signal

# held until exit_at_once's handlers are in: a signal in the import of the interrupt module itself
# got Python's default, a KeyboardInterrupt traceback through stick_mj's first line
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})

from stick_mj.infra import interrupt  # noqa: E402

interrupt.exit_at_once("stick-mj")  # first: a signal during the imports below is exit 130 / 143, no traceback
signal.pthread_sigmask(signal.SIG_UNBLOCK, interrupt.SIGNALS)

from stick_mj.commands.cli import entry  # noqa: E402

entry()
