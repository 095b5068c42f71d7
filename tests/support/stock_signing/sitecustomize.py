"""Put pymavlink 2.4.50's own ``check_signature`` back into mavio (an experiment, not a fix).

A process started with this folder on ``PYTHONPATH`` imports this module at start-up
(Python's ``sitecustomize`` hook), so ``sim-autopilot`` and ``rta daemon`` verify
signatures the stock way: the frame's timestamp is stored for its stream before the
signature is checked. ``tests/test_reliability_signing.py`` uses it to show that the
same attack that the project's check shrugs off locks the genuine daemon out.
"""

from pymavlink.dialects.v20 import common as _mavlink2

import mavio.signing as _signing


def _stock_check_signature(self, msgbuf, srcSystem, srcComponent):  # noqa: N803 - pymavlink's
    accepted = _mavlink2.MAVLink.check_signature(self, msgbuf, srcSystem, srcComponent)
    self.signature_reject = None if accepted else "bad_signature"
    return accepted


_signing.SecureMAVLink.check_signature = _stock_check_signature
