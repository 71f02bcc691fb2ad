"""The training scripts (``python -m train.cem_neck``, ``python -m train.ppo``), CleanRL style.

"report 3.9, Table 1" and the like cite the report of :mod:`stick_mj` (Patkuri, *Stick Solo*, 2022).
"""

import os
import signal


def exit_on_signals() -> None:
    """Until a script's ``main`` installs :func:`stick_mj.infra.interrupt.handled`: SIGINT and SIGTERM
    end the process at once with ``128 + signal`` (nothing is written before ``main`` runs), so a
    signal while torch or MuJoCo import is no traceback."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda received, frame: os._exit(128 + received))
