"""``python -m rta``: the same as the ``rta`` command."""

import sys

from rta.cli import main

sys.exit(main())
