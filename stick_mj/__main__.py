"""``python -m stick_mj``: the ``stick-mj`` command line."""

import sys

from stick_mj.cli import main

sys.exit(main())
