"""The mock autopilot: Dubins plant, nominal controller, ground truth and metrics.

It never imports ``rta``: like a real autopilot it meets the daemon only on the wire.
"""

from sim_autopilot.flight import Flight

__all__ = ["Flight"]
