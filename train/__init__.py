"""The training scripts (``python -m train.cem_neck``, ``python -m train.ppo``), CleanRL style.

"report 3.9, Table 1" and the like cite the report of :mod:`stick_mj` (Patkuri, *Stick Solo*, 2022).
"""

from stick_mj.infra import interrupt


def exit_on_signals(prog: str) -> None:
    """Until a script's ``main`` installs :func:`stick_mj.infra.interrupt.handled`: SIGINT, SIGTERM and
    SIGHUP end the process at once with ``128 + signal`` and the line ``PROG: interrupted`` (nothing
    is written before ``main`` runs), as the ``stick-mj`` command does, so a signal while torch or
    MuJoCo import is no traceback."""
    interrupt.exit_at_once(prog)
