"""The project's exception tree, shared by the daemon and the mock autopilot.

Every error the project raises on purpose derives from :class:`FixedWingError`; each
also derives from the built-in it refines, so callers that only know the built-ins
still catch it.
"""

__all__ = ["FixedWingError", "ConfigError"]


class FixedWingError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(FixedWingError, ValueError):
    """A mission file is unreadable, malformed or describes an impossible mission.

    The message names the file, the key path and what was expected.
    """
