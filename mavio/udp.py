"""UDP with plain non-blocking sockets: ``udpin`` answers many peers, ``udpout`` one.

``udpin`` binds ``HOST:PORT`` and sends each frame to every peer that sent an
*accepted* message within ``peer_timeout_s`` (pymavlink answers only the last
sender). Learning peers only from accepted traffic means that, with signing on,
nobody without the key can add themselves or push a genuine peer out of the
bounded table. ``udpout`` sends to ``HOST:PORT`` from the start, before it has
heard anything, and receives replies on the same socket, bound to the address of
the interface that leads to ``HOST`` (127.0.0.1 for a loopback destination), so
that a link to a local autopilot is not open to other hosts; pymavlink binds every
interface. Both accept datagrams from any sender that can reach them, as pymavlink
does: signing, not the source address, is what authenticates a message.
"""

import collections
import errno
import math
import socket
import time
from collections.abc import Callable, Hashable

from mavio.errors import EndpointError
from mavio.ratelimit import RateLimitedLog
from mavio.transport import Chunk, Transport
from mavio.url import EndpointUrl

__all__ = [
    "MAX_PEERS",
    "MAX_DATAGRAMS_PER_READ",
    "RECEIVE_BUFFER_BYTES",
    "PeerTable",
    "UdpSocket",
]

MAX_PEERS = 32
#: A flood cannot keep one read going for ever; what is left waits for the next poll.
MAX_DATAGRAMS_PER_READ = 4096
#: Receive buffer asked of the kernel (it caps the request at ``net.core.rmem_max``).
#: The usual default (208 KiB) holds only about 300 small datagrams: one burst of
#: ADS-B reports from a few hundred aircraft overflowed it and the step's setpoint
#: was lost with them.
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
_MAX_DATAGRAM = 65535

Address = tuple[str, int]


class PeerTable:
    """Peers heard recently, at most ``max_peers``; the one heard longest ago goes first.

    Parameters
    ----------
    timeout_s : float
        A peer not heard for this long is forgotten (s).
    max_peers : int
        Table size; adding one more evicts the peer heard longest ago.
    clock : callable, optional
        Monotonic clock (s); for tests.
    """

    def __init__(
        self,
        timeout_s: float,
        max_peers: int = MAX_PEERS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(
                f"peer_timeout_s must be a positive number of seconds, got {timeout_s}"
            )
        if max_peers < 1:
            raise ValueError(f"max_peers must be at least 1, got {max_peers}")
        self.timeout_s = timeout_s
        self.max_peers = max_peers
        self._clock = clock
        self._heard_s: collections.OrderedDict[Hashable, float] = collections.OrderedDict()

    def heard(self, peer: Hashable) -> Hashable | None:
        """Record that ``peer`` was heard now; return the peer evicted to make room, if any."""
        self._heard_s[peer] = self._clock()
        self._heard_s.move_to_end(peer)
        if len(self._heard_s) > self.max_peers:
            evicted, _ = self._heard_s.popitem(last=False)
            return evicted
        return None

    def current(self) -> list:
        """Peers heard within ``timeout_s``, longest ago first; older ones are dropped."""
        limit = self._clock() - self.timeout_s
        while self._heard_s:
            peer, t = next(iter(self._heard_s.items()))
            if t >= limit:
                break
            del self._heard_s[peer]
        return list(self._heard_s)

    def __len__(self) -> int:
        return len(self._heard_s)


def _interface_towards(destination: Address) -> str:
    """The local address the kernel sends from to reach ``destination`` (any if unknown).

    A connected UDP socket sends nothing: connecting only asks for the route.
    """
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(destination)
        return probe.getsockname()[0]
    except OSError:  # no route yet, or a broadcast address: every interface, as before
        return "0.0.0.0"
    finally:
        probe.close()


def _resolve(url: EndpointUrl) -> Address:
    try:
        info = socket.getaddrinfo(url.host, url.port, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        raise EndpointError(f"{url.text}: cannot resolve host {url.host!r}: {exc}") from exc
    return info[0][4][:2]


class UdpSocket(Transport):
    """A non-blocking UDP socket for ``udpin`` (multi-peer) or ``udpout`` (one destination).

    Parameters
    ----------
    url : EndpointUrl
        ``udpin`` or ``udpout`` URL.
    counters, log
        As for :class:`~mavio.transport.Transport`.
    peer_timeout_s : float
        ``udpin``: forget a peer not heard for this long (s).
    max_peers : int
        ``udpin``: size of the peer table.
    """

    datagram = True

    def __init__(
        self,
        url: EndpointUrl,
        counters: collections.Counter,
        log: RateLimitedLog,
        peer_timeout_s: float = 10.0,
        max_peers: int = MAX_PEERS,
    ) -> None:
        super().__init__(url, counters, log)
        self._table = PeerTable(peer_timeout_s, max_peers)
        self._destination: Address | None = None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bind_to: Address = (url.host, url.port)
        try:
            self._sock.setblocking(False)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            if url.kind == "udpin":
                bind_to = _resolve(url)
            else:
                self._destination = _resolve(url)
                bind_to = (_interface_towards(self._destination), 0)
            self._sock.bind(bind_to)
        except EndpointError:
            self._sock.close()
            raise
        except OSError as exc:
            self._sock.close()
            raise EndpointError(
                f"{url.text}: cannot bind UDP {bind_to[0]}:{bind_to[1]}: {exc.strerror or exc}"
            ) from exc

    def fileno(self) -> int:
        """The socket's descriptor."""
        return self._sock.fileno()

    @property
    def local_address(self) -> Address:
        """The address the socket is bound to (the chosen port if the URL said 0)."""
        return self._sock.getsockname()[:2]

    @property
    def peers(self) -> list[Address]:
        """``udpout``: the destination; ``udpin``: peers heard within ``peer_timeout_s``."""
        if self._destination is not None:
            return [self._destination]
        return self._table.current()

    def heard(self, source: Hashable) -> None:
        """Learn (``udpin``) a peer that sent an accepted message."""
        if self._destination is not None:
            return
        evicted = self._table.heard(source)
        if evicted is not None:
            self.counters["peers_evicted"] += 1
            self.log.warning("peer_evicted", "peer table full: forgot %s", evicted)

    def read(self) -> list[Chunk]:
        """Every datagram waiting (at most :data:`MAX_DATAGRAMS_PER_READ`)."""
        chunks = []
        for _ in range(MAX_DATAGRAMS_PER_READ):
            try:
                data, address = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self.counters["rx_error"] += 1
                self.log.warning("rx_error", "%s: receive failed: %s", self.url.text, exc)
                break
            peer = address[:2]
            chunks.append(Chunk(peer, data, f"{peer[0]}:{peer[1]}"))
        return chunks

    def write(self, buf: bytes) -> int:
        """Send ``buf`` to every peer; each failure counts one ``tx_error``."""
        sent = 0
        for peer in self.peers:
            try:
                self._sock.sendto(buf, peer)
                sent += 1
            except OSError as exc:
                self.counters["tx_error"] += 1
                why = (
                    "socket buffer full" if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK) else exc
                )
                self.log.warning("tx_error", "%s: send to %s failed: %s", self.url.text, peer, why)
        return sent

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
