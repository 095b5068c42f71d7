"""The mock autopilot: Dubins plant, nominal controller, ground truth and metrics.

It never imports ``rta``: like a real autopilot it meets the daemon only on the wire.
The package itself imports nothing, so that its command line can take SIGINT before
the heavy imports (:mod:`sim_autopilot.launch`).
"""

__all__: list[str] = []
