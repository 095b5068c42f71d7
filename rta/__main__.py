"""``python -m rta``: the same as the ``rta`` command."""

import sys

from rta.launch import main

sys.exit(main())
