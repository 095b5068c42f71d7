"""Test helpers for the reliability tests: real processes, a faulty UDP relay, an injector.

- :mod:`tests.support.procs`: start ``sim-autopilot`` and ``rta daemon`` as real
  processes on 127.0.0.1, find their UDP ports, read their RSS, the daemon's final
  counters and its ``.tlog``; every process is stopped by its own pid.
- :mod:`tests.support.relay`: a loopback UDP relay with seeded loss, delay,
  reordering and switches that cut whole directions or single message types.
- :mod:`tests.support.inject`: frames built by hand (signed with any key, any
  timestamp, any ids), corrupted, truncated or replayed, sent from their own socket.
- :mod:`tests.support.fuzz`: the seeded, time-bounded fuzzer of both ports.
- :mod:`tests.support.missions`: generated missions (many encounters, many tracks).
- :mod:`tests.support.soak`: the soak flight, shared by its test and ``scripts/soak.py``.
- :mod:`tests.support.report`: the numbers of each case, written for the docs on request.
- ``tests/support/stock_signing``: a ``sitecustomize`` that puts pymavlink's own
  signature check back (the control experiment of the signing tests).
"""

__all__: list[str] = []
