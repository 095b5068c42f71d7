"""``python -m sim_autopilot``: the same as the ``sim-autopilot`` command."""

import sys

from sim_autopilot.cli import main

sys.exit(main())
