"""One MAVLink 2 endpoint: a transport, our signing codec and the counters.

Both the RTA daemon and the mock autopilot talk through a :class:`MavEndpoint`::

    ep = MavEndpoint("udpin:127.0.0.1:14550", source_system=1, source_component=191,
                     signing_key=load_signing_key("rta.key"))
    ep.send(ep.mav.heartbeat_encode(...))
    for msg in ep.poll(timeout_s=0.02):
        ...

:meth:`MavEndpoint.poll` never raises for anything that arrives on the wire and
:meth:`MavEndpoint.send` never raises for network trouble; both count instead.
Counters (a :class:`collections.Counter`, missing keys read as 0):

``rx_datagrams``, ``rx_bytes``
    UDP datagrams and bytes received (before any check).
``rx_messages``
    Messages accepted and returned by :meth:`poll`.
``rx_bad_data``, ``rx_bad_crc``, ``rx_unknown_msgid``, ``rx_truncated``
    Garbage or malformed headers, CRC failures, message ids outside the common
    dialect, frames cut short by the end of a datagram.
``rx_unsigned``, ``rx_bad_signature``, ``rx_replay``
    With a key: unsigned frames, wrong signatures, timestamps not newer than the
    stream's last one (or a new stream more than 60 s behind our clock).
``rx_signed_unverified``
    Without a key: signed frames accepted without checking.
``rx_error``
    Receive or select failures of the socket or device.
``tx_messages``, ``tx_error``, ``tx_no_peer``
    Messages sent to at least one peer, failed writes (one per peer), messages
    with nobody to send to (``udpin`` before any peer was heard).
``peers_evicted``, ``disconnects``, ``reconnects``, ``reconnect_failed``, ``tcp_rejected``
    Peer-table and connection events.

Not thread-safe: use one endpoint from one thread.
"""

import collections
import logging
import math
import select
import time

from pymavlink.dialects.v20 import common as mavlink2

from mavio.codec import Decoder
from mavio.ratelimit import RateLimitedLog
from mavio.signing import SecureMAVLink
from mavio.stream import SerialPort, TcpClient, TcpServer
from mavio.transport import Transport
from mavio.udp import UdpSocket
from mavio.url import EndpointUrl, parse_url

__all__ = ["MavEndpoint", "open_transport"]

logger = logging.getLogger("mavio")


def open_transport(
    url: EndpointUrl,
    counters: collections.Counter,
    log: RateLimitedLog,
    peer_timeout_s: float,
) -> Transport:
    """Open the transport a parsed URL names.

    Raises
    ------
    EndpointError
        If the socket or device cannot be opened; the message names the URL.
    """
    if url.kind in ("udpin", "udpout"):
        return UdpSocket(url, counters, log, peer_timeout_s=peer_timeout_s)
    if url.kind == "tcp":
        return TcpClient(url, counters, log)
    if url.kind == "tcpin":
        return TcpServer(url, counters, log)
    return SerialPort(url, counters, log)


class _Sink:
    """The ``file`` of our MAVLink object: packed frames go to the endpoint's transport."""

    def __init__(self, endpoint: "MavEndpoint") -> None:
        self._endpoint = endpoint

    def write(self, buf: bytes) -> None:
        self._endpoint._write(buf)


class MavEndpoint:
    """Send and receive MAVLink 2 (common dialect) over UDP, TCP or a serial port.

    Parameters
    ----------
    url : str
        pymavlink-style connection string (see :data:`mavio.url.URL_FORMS`):
        ``udpin:HOST:PORT`` (also ``udp:``), ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
        ``tcpin:HOST:PORT`` or ``/dev/DEVICE[,BAUD]``.
    source_system, source_component : int
        Our system and component ids (0..255).
    signing_key : bytes, optional
        32-byte secret key (see :func:`mavio.signing.load_signing_key`). With a key
        every outgoing frame is signed and only validly signed, fresh frames are
        accepted; without one, everything well-formed is accepted.
    link_id : int
        Link id in our signatures (0..255).
    peer_timeout_s : float
        ``udpin``: stop sending to a peer not heard from for this long (s).

    Raises
    ------
    UrlError
        If ``url`` is malformed (a ``ValueError``).
    EndpointError
        If the socket or device cannot be opened (an ``OSError``).
    SigningError
        If ``signing_key`` is not 32 bytes (a ``ValueError``).

    Attributes
    ----------
    mav : SecureMAVLink
        Our ``mavlink2.MAVLink`` object, for the ``*_encode`` helpers; its
        ``*_send`` helpers also go through this endpoint.
    counters : collections.Counter
        Every event by name (see the module docstring).
    url : EndpointUrl
        The parsed URL.
    wait_ended_s : float
        ``time.perf_counter()`` when the last :meth:`poll` stopped waiting (input
        arrived or the time-out passed), before it read and decoded anything: the
        start of the daemon's answer time (:mod:`rta.daemon.timing`).
    """

    def __init__(
        self,
        url: str,
        source_system: int,
        source_component: int,
        signing_key: bytes | None = None,
        link_id: int = 0,
        peer_timeout_s: float = 10.0,
    ) -> None:
        self.url: EndpointUrl = parse_url(url)
        self.counters: collections.Counter = collections.Counter()
        self._log = RateLimitedLog(logger)
        self.mav = SecureMAVLink(
            _Sink(self), source_system, source_component, signing_key=signing_key, link_id=link_id
        )
        self._decoder = Decoder(self.mav, self.counters, self._log)
        self._transport: Transport | None = open_transport(
            self.url, self.counters, self._log, peer_timeout_s
        )
        self._fd = self._transport.fileno()
        self.wait_ended_s = time.perf_counter()

    def __enter__(self) -> "MavEndpoint":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._transport is None else f"{len(self.peers)} peers"
        return f"MavEndpoint({self.url.text!r}, {state})"

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._transport is None

    @property
    def peers(self) -> list:
        """Current peers: UDP ``(host, port)`` addresses, TCP addresses or the device."""
        return [] if self._transport is None else self._transport.peers

    @property
    def local_address(self) -> tuple[str, int] | None:
        """Bound ``(host, port)`` of a UDP socket or TCP server (the port chosen for 0)."""
        return None if self._transport is None else self._transport.local_address

    @property
    def buffered_bytes(self) -> int:
        """Bytes of incomplete frames held for stream transports (0 for UDP)."""
        return self._decoder.buffered_bytes

    def fileno(self) -> int:
        """A descriptor for select(): readable when :meth:`poll` has input to read."""
        return self._fd

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        """Pack ``msg`` (signed if a key is set) and write it to every current peer.

        Never raises for network trouble: failed writes count ``tx_error``, a message
        with no peer to go to counts ``tx_no_peer``.

        Raises
        ------
        ValueError
            If the endpoint is closed.
        """
        if self._transport is None:
            raise ValueError(f"send on closed MAVLink endpoint {self.url.text!r}")
        self.mav.send(msg)

    def forward(self, msg: mavlink2.MAVLink_message) -> None:
        """Write a received message's frame as it arrived to every current peer.

        For routing between two links: nothing is re-packed or re-signed, so the
        receiver sees the original sender's ids, sequence number and signature.
        Counted like :meth:`send`.

        Raises
        ------
        ValueError
            If the endpoint is closed.
        """
        self._write(bytes(msg.get_msgbuf()))

    def _write(self, buf: bytes) -> None:
        if self._transport is None:
            raise ValueError(f"send on closed MAVLink endpoint {self.url.text!r}")
        if not self._transport.peers:
            self.counters["tx_no_peer"] += 1
            return
        if self._transport.write(buf) > 0:
            self.counters["tx_messages"] += 1

    def poll(self, timeout_s: float = 0.0) -> list[mavlink2.MAVLink_message]:
        """Wait up to ``timeout_s`` for input, then read all of it without blocking further.

        Parameters
        ----------
        timeout_s : float
            Longest wait for the first input (s); 0 only reads what is waiting.

        Returns
        -------
        list of MAVLink_message
            The accepted messages, in arrival order. Everything refused is counted
            by reason; nothing that arrives raises.

        Raises
        ------
        ValueError
            If the endpoint is closed.
        """
        transport = self._transport
        if transport is None:
            raise ValueError(f"poll on closed MAVLink endpoint {self.url.text!r}")
        timeout = float(timeout_s) if math.isfinite(timeout_s) and timeout_s > 0 else 0.0
        try:
            select.select([self._fd], [], [], timeout)
        except (OSError, ValueError) as exc:
            self.counters["rx_error"] += 1
            self._log.warning("rx_error", "%s: select failed: %s", self.url.text, exc)
        self.wait_ended_s = time.perf_counter()
        accepted: list[mavlink2.MAVLink_message] = []
        for chunk in transport.read():
            self.counters["rx_bytes"] += len(chunk.data)
            if transport.datagram:
                self.counters["rx_datagrams"] += 1
                messages = self._decoder.datagram(chunk.data, chunk.origin)
                if messages:
                    transport.heard(chunk.source)
            else:
                messages = self._decoder.stream(chunk.source, chunk.data, chunk.origin)
            accepted.extend(messages)
        for source in transport.take_closed():
            self._decoder.forget(source)
        return accepted

    def close(self) -> None:
        """Close the transport; idempotent."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None
