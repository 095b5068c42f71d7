"""The exceptions of the MAVLink I/O package, rooted in the project's tree.

Each also derives from the built-in it refines: a bad URL or key file is a
:class:`ValueError`, a port that cannot be opened is an :class:`OSError`.
Nothing that arrives on the wire raises; those events are counted instead.
"""

from fixedwing.errors import FixedWingError

__all__ = ["MavioError", "UrlError", "EndpointError"]


class MavioError(FixedWingError):
    """Base class of the errors raised by :mod:`mavio`."""


class UrlError(MavioError, ValueError):
    """A connection URL is malformed; the message names it and lists the accepted forms."""


class EndpointError(MavioError, OSError):
    """A port could not be opened (bind, connect, device); the message names the URL."""
