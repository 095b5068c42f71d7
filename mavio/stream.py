"""Byte-stream transports: TCP client (``tcp:``), TCP server (``tcpin:``), serial port.

Each keeps its descriptors in a selector (epoll on Linux) whose own descriptor is
what :meth:`fileno` returns, so the number select() waits on never changes while
connections come and go. Writes are never partial on the wire: a frame that does
not fit in the kernel buffer waits in a bounded per-connection queue
(:data:`MAX_PENDING_BYTES`); when the queue is full the frame is dropped whole and
counted as ``tx_error``.

- ``tcp:`` and a serial device are one link each, opened at start-up and opened
  again whenever it is missing, at most once per ``reconnect_interval_s``: an
  autopilot whose TCP server is not up yet, a USB adapter not yet enumerated or
  unplugged in flight and plugged back, an autopilot that reboots. Each failed
  attempt is counted (``reconnect_failed``) and logged (rate-limited), each success
  after the first counted (``reconnects``) and logged. Only what no retry can mend
  raises :class:`~mavio.errors.EndpointError` at start-up: a host that does not
  resolve, a device that is not a serial port, a baud rate termios lacks, a device
  the process may not open. (Before, a link that was not up at start ended the
  daemon, and a serial link that dropped stayed closed while the daemon ran on deaf.)
- ``tcpin:`` serves up to :data:`MAX_CLIENTS` clients at once and sends every frame
  to all of them; further clients are closed at once (``tcp_rejected``).
- A serial device is opened raw (8N1, no flow control) with termios.
"""

import abc
import collections
import errno
import itertools
import logging
import os
import selectors
import socket
import termios
import time
from collections.abc import Hashable
from typing import Any

from mavio.errors import EndpointError
from mavio.ratelimit import RateLimitedLog
from mavio.transport import Chunk, Transport
from mavio.url import EndpointUrl

__all__ = [
    "MAX_CLIENTS",
    "MAX_PENDING_BYTES",
    "MAX_READ_BYTES",
    "TcpClient",
    "TcpServer",
    "SerialPort",
]

MAX_CLIENTS = 8
MAX_PENDING_BYTES = 64 * 1024
#: Bytes read from one connection per read(); the rest waits for the next poll.
MAX_READ_BYTES = 1024 * 1024
_READ_SIZE = 65536


class _FdIO:
    """Socket-like ``recv``/``send`` on a plain descriptor (a serial device)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def fileno(self) -> int:
        return self.fd

    def recv(self, n: int) -> bytes:
        return os.read(self.fd, n)

    def send(self, buf: bytes | bytearray) -> int:
        return os.write(self.fd, buf)

    def close(self) -> None:
        os.close(self.fd)


class _Connection:
    """One open byte stream with its queue of bytes not yet accepted by the kernel."""

    def __init__(self, io: Any, name: str, source: Hashable) -> None:
        self.io = io
        self.name = name
        self.source = source
        self.pending = bytearray()


class _StreamTransport(Transport):
    """Selector, connections, bounded reads and queued writes shared by the stream kinds."""

    datagram = False

    def __init__(self, url: EndpointUrl, counters: collections.Counter, log: RateLimitedLog):
        super().__init__(url, counters, log)
        self._selector = selectors.DefaultSelector()
        if not hasattr(self._selector, "fileno"):
            self._selector.close()
            raise EndpointError(f"{url.text}: stream transports need epoll or kqueue")
        self._connections: dict[Hashable, _Connection] = {}
        self._closed: list[Hashable] = []
        self._ids = itertools.count()

    def fileno(self) -> int:
        """The selector's descriptor: readable while any connection has input."""
        return self._selector.fileno()

    @property
    def peers(self) -> list:
        """Names of the open connections."""
        return [c.name for c in self._connections.values()]

    def take_closed(self) -> list[Hashable]:
        """Connections closed since the last call."""
        closed, self._closed = self._closed, []
        return closed

    def _attach(self, io: Any, name: str) -> _Connection:
        conn = _Connection(io, name, next(self._ids))
        self._selector.register(io, selectors.EVENT_READ, conn)
        self._connections[conn.source] = conn
        return conn

    def _drop(self, conn: _Connection, why: str, quiet: bool = False) -> None:
        if self._connections.pop(conn.source, None) is None:
            return
        try:
            self._selector.unregister(conn.io)
        except (KeyError, ValueError, OSError):
            pass
        try:
            conn.io.close()
        except OSError:
            pass
        self._closed.append(conn.source)
        if quiet:
            return
        self.counters["disconnects"] += 1
        self.log.warning("disconnect", "%s: %s closed: %s", self.url.text, conn.name, why)

    def _read_connection(self, conn: _Connection, chunks: list[Chunk]) -> None:
        total = 0
        while total < MAX_READ_BYTES:
            try:
                data = conn.io.recv(_READ_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.counters["rx_error"] += 1
                self._drop(conn, f"receive failed: {exc}")
                return
            if not data:
                self._drop(conn, "end of stream")
                return
            total += len(data)
            chunks.append(Chunk(conn.source, data, conn.name))

    def _flush(self, conn: _Connection) -> None:
        while conn.pending:
            try:
                n = conn.io.send(conn.pending)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.counters["tx_error"] += 1
                self._drop(conn, f"send failed: {exc}")
                return
            del conn.pending[:n]

    def read(self) -> list[Chunk]:
        """Every piece of input waiting on every connection; queued output is flushed too."""
        chunks: list[Chunk] = []
        for conn in list(self._connections.values()):
            self._flush(conn)
            if conn.source in self._connections:
                self._read_connection(conn, chunks)
        return chunks

    def write(self, buf: bytes) -> int:
        """Queue ``buf`` whole on every connection and flush; a full queue drops it."""
        sent = 0
        for conn in list(self._connections.values()):
            if len(conn.pending) + len(buf) > MAX_PENDING_BYTES:
                self.counters["tx_error"] += 1
                self.log.warning(
                    "tx_error", "%s: output queue of %s full", self.url.text, conn.name
                )
                continue
            conn.pending += buf
            self._flush(conn)
            if conn.source in self._connections:
                sent += 1
        return sent

    def close(self) -> None:
        """Close every connection and the selector."""
        for conn in list(self._connections.values()):
            self._drop(conn, "closed locally", quiet=True)
        self._closed.clear()
        self._selector.close()


def _tcp_address(url: EndpointUrl) -> tuple[str, int]:
    try:
        info = socket.getaddrinfo(url.host, url.port, socket.AF_INET, socket.SOCK_STREAM)
    except (OSError, UnicodeError) as exc:
        raise EndpointError(f"{url.text}: cannot resolve host {url.host!r}: {exc}") from exc
    return info[0][4][:2]


def _prepare(sock: socket.socket) -> socket.socket:
    sock.setblocking(False)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


class _Reopening(_StreamTransport):
    """One link, opened again whenever it is missing (the module docstring).

    Parameters
    ----------
    reconnect_interval_s : float
        Shortest time between two attempts to open the link (s).
    reconnect_timeout_s : float
        Limit of one attempt after the first (s); the attempt blocks for up to this long.
    """

    def __init__(
        self,
        url: EndpointUrl,
        counters: collections.Counter,
        log: RateLimitedLog,
        first_timeout_s: float,
        reconnect_interval_s: float,
        reconnect_timeout_s: float,
    ) -> None:
        super().__init__(url, counters, log)
        self.reconnect_interval_s = reconnect_interval_s
        self.reconnect_timeout_s = reconnect_timeout_s
        self._opened_before = False
        self._next_attempt_s = 0.0
        try:
            self._attempt(first_timeout_s, starting=True)
        except EndpointError:
            self._selector.close()
            raise

    @abc.abstractmethod
    def _open(self, timeout_s: float) -> tuple[Any, str]:
        """Open the link: its socket-like object and its name; OSError if not now."""

    def _attempt(self, timeout_s: float, starting: bool = False) -> None:
        """Try to open the link once; when ``starting``, what no retry can mend raises."""
        self._next_attempt_s = time.monotonic() + self.reconnect_interval_s
        try:
            io, name = self._open(timeout_s)
        except OSError as exc:  # EndpointError included, raised at start-up only
            if isinstance(exc, EndpointError) and starting:
                raise
            self.counters["reconnect_failed"] += 1
            # an EndpointError's text already starts with the URL
            why = (
                str(exc)
                if isinstance(exc, EndpointError)
                else f"{self.url.text}: {self._failure(exc)}"
            )
            self.log.warning(
                "reconnect_failed", "%s; trying again every %.3g s", why, self.reconnect_interval_s
            )
            return
        self._attach(io, name)
        if self._opened_before:
            self.counters["reconnects"] += 1
            self.log.warning("reconnect", "%s: reconnected", self.url.text)
        elif not starting:  # the failures were logged: say that it came
            self.log.log(logging.INFO, "connect", "%s: connected", self.url.text)
        self._opened_before = True

    @abc.abstractmethod
    def _failure(self, exc: OSError) -> str:
        """What a failed attempt says in the log."""

    def _reconnect(self) -> None:
        if not self._connections and time.monotonic() >= self._next_attempt_s:
            self._attempt(self.reconnect_timeout_s)

    def read(self) -> list[Chunk]:
        """As :meth:`_StreamTransport.read`, opening the link first if it is missing."""
        self._reconnect()
        return super().read()

    def write(self, buf: bytes) -> int:
        """As :meth:`_StreamTransport.write`, opening the link first if it is missing."""
        self._reconnect()
        return super().write(buf)


class TcpClient(_Reopening):
    """``tcp:HOST:PORT``: one outgoing connection, (re-)established while it is missing.

    Parameters
    ----------
    connect_timeout_s : float
        Limit of the first connection attempt (s).
    reconnect_interval_s, reconnect_timeout_s : float
        As :class:`_Reopening`.
    """

    def __init__(
        self,
        url: EndpointUrl,
        counters: collections.Counter,
        log: RateLimitedLog,
        connect_timeout_s: float = 5.0,
        reconnect_interval_s: float = 1.0,
        reconnect_timeout_s: float = 0.2,
    ) -> None:
        self._address = _tcp_address(url)
        super().__init__(
            url, counters, log, connect_timeout_s, reconnect_interval_s, reconnect_timeout_s
        )

    def _open(self, timeout_s: float) -> tuple[Any, str]:
        sock = socket.create_connection(self._address, timeout=timeout_s)
        return _prepare(sock), f"{self._address[0]}:{self._address[1]}"

    def _failure(self, exc: OSError) -> str:
        return f"cannot connect to {self._address[0]}:{self._address[1]}: {exc.strerror or exc}"


class TcpServer(_StreamTransport):
    """``tcpin:HOST:PORT``: accept up to :data:`MAX_CLIENTS` clients and talk to all of them."""

    def __init__(
        self,
        url: EndpointUrl,
        counters: collections.Counter,
        log: RateLimitedLog,
        max_clients: int = MAX_CLIENTS,
    ) -> None:
        super().__init__(url, counters, log)
        self.max_clients = max_clients
        address = _tcp_address(url)
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind(address)
            self._listener.listen(max_clients)
            self._listener.setblocking(False)
        except OSError as exc:
            self._listener.close()
            self._selector.close()
            raise EndpointError(
                f"{url.text}: cannot listen on TCP {address[0]}:{address[1]}: {exc.strerror or exc}"
            ) from exc
        self._selector.register(self._listener, selectors.EVENT_READ, None)

    @property
    def local_address(self) -> tuple[str, int]:
        """The address listened on (the chosen port if the URL said 0)."""
        return self._listener.getsockname()[:2]

    def _accept(self) -> None:
        while True:
            try:
                sock, address = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.counters["rx_error"] += 1
                self.log.warning("accept", "%s: accept failed: %s", self.url.text, exc)
                return
            name = f"{address[0]}:{address[1]}"
            if len(self._connections) >= self.max_clients:
                sock.close()
                self.counters["tcp_rejected"] += 1
                self.log.warning(
                    "tcp_rejected", "%s: refused %s: too many clients", self.url.text, name
                )
                continue
            self._attach(_prepare(sock), name)

    def read(self) -> list[Chunk]:
        """Accept waiting clients, then read every client."""
        self._accept()
        return super().read()

    def close(self) -> None:
        """Close every client and the listening socket."""
        super().close()
        self._listener.close()


def _raw_mode(fd: int, baud: int, url: EndpointUrl) -> None:
    speed = getattr(termios, f"B{baud}", None)
    if speed is None:
        raise EndpointError(f"{url.text}: baud rate {baud} is not supported by termios")
    iflag, oflag, cflag, lflag, _, _, cc = termios.tcgetattr(fd)
    iflag &= ~(
        termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
        | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF | termios.IXANY
    )  # fmt: skip
    oflag &= ~termios.OPOST
    lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
    cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
    cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
    cc[termios.VMIN] = 1  # with O_NONBLOCK: EAGAIN when empty, so b"" means hang-up
    cc[termios.VTIME] = 0
    termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])


#: Errors of ``open`` on a serial device that a later attempt may not meet: the device
#: is not there (yet, or any more), or busy.
_TRANSIENT_OPEN_ERRORS = frozenset(
    {errno.ENOENT, errno.ENODEV, errno.ENXIO, errno.EIO, errno.EBUSY, errno.EAGAIN}
)


class SerialPort(_Reopening):
    """A serial device (``/dev/ttyUSB0[,BAUD]``) in raw 8N1 mode, non-blocking.

    A hang-up or a read error closes it; it is reopened while it is missing.
    """

    def __init__(
        self,
        url: EndpointUrl,
        counters: collections.Counter,
        log: RateLimitedLog,
        reconnect_interval_s: float = 1.0,
    ) -> None:
        super().__init__(url, counters, log, 0.0, reconnect_interval_s, 0.0)

    def _open(self, timeout_s: float) -> tuple[Any, str]:
        url = self.url
        try:
            fd = os.open(url.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            if exc.errno in _TRANSIENT_OPEN_ERRORS:
                raise
            raise EndpointError(f"{url.text}: cannot open {url.device}: {exc.strerror}") from exc
        try:
            _raw_mode(fd, url.baud, url)
        except (OSError, termios.error, EndpointError) as exc:
            os.close(fd)
            if isinstance(exc, EndpointError):
                raise
            raise EndpointError(
                f"{url.text}: {url.device} is not a usable serial port: {exc}"
            ) from exc
        return _FdIO(fd), url.device

    def _failure(self, exc: OSError) -> str:
        return f"cannot open {self.url.device}: {exc.strerror or exc}"
