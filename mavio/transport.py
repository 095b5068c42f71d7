"""What the endpoint needs from a transport.

A transport moves raw bytes: :meth:`Transport.read` returns every chunk that is
available without blocking (datagrams for UDP, pieces of a byte stream for TCP and
serial), :meth:`Transport.write` sends one packed frame to every current peer. It
never parses; it never raises for network trouble after it is open, but counts it
in the shared counters (``rx_error``, ``tx_error``, ...).
"""

import abc
import collections
from collections.abc import Hashable
from typing import NamedTuple

from mavio.ratelimit import RateLimitedLog
from mavio.url import EndpointUrl

__all__ = ["Chunk", "Transport"]


class Chunk(NamedTuple):
    """Bytes received in one read (a named tuple: one is made per datagram).

    Attributes
    ----------
    source : hashable
        The sender (UDP address) or the connection (an id unique per connection).
    data : bytes
        One datagram, or the next piece of a byte stream.
    origin : str
        The sender or connection for log lines.
    """

    source: Hashable
    data: bytes
    origin: str


class Transport(abc.ABC):
    """Raw byte transport behind a :class:`~mavio.endpoint.MavEndpoint`.

    Parameters
    ----------
    url : EndpointUrl
        What to open.
    counters : collections.Counter
        Shared with the endpoint; the transport adds its own events.
    log : RateLimitedLog
        For network trouble.
    """

    #: Whether each chunk is a datagram to be parsed on its own.
    datagram: bool = False

    def __init__(self, url: EndpointUrl, counters: collections.Counter, log: RateLimitedLog):
        self.url = url
        self.counters = counters
        self.log = log

    @abc.abstractmethod
    def fileno(self) -> int:
        """A descriptor that select() reports readable when input is waiting; stable."""

    @abc.abstractmethod
    def read(self) -> list[Chunk]:
        """Every chunk available now, without blocking, in arrival order."""

    @abc.abstractmethod
    def write(self, buf: bytes) -> int:
        """Send one frame to every current peer; return how many peers it went to."""

    @property
    @abc.abstractmethod
    def peers(self) -> list:
        """Current peers: UDP addresses, TCP addresses or the serial device."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the sockets or device; idempotent."""

    def heard(self, source: Hashable) -> None:  # noqa: B027 - optional hook, no-op by default
        """Note that ``source`` sent an accepted message (UDP uses this to learn peers)."""

    def take_closed(self) -> list[Hashable]:
        """Sources (connections) closed since the last call, so their buffers can go."""
        return []

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound address of a socket transport, else None."""
        return None
