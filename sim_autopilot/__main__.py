"""``python -m sim_autopilot``: the same as the ``sim-autopilot`` command."""

import sys

from sim_autopilot.launch import main

sys.exit(main())
