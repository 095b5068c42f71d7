"""Hand-made MAVLink traffic from a socket of its own: forged, corrupted, replayed, hostile.

:class:`Injector` sends datagrams to the autopilot's and the daemon's ports from one
UDP socket on 127.0.0.1 and reads what comes back (once the autopilot has accepted
one of its messages it is a peer and gets the telemetry too), so it knows the
vehicle time and the aircraft's position. :func:`packer` builds frames with any
ids and any key; the helpers below break them in the ways a link or an attacker does.
"""

import random
import select
import socket
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from mavio import SecureMAVLink, signing_timestamp
from mavio.framing import scan_datagram

__all__ = [
    "TEN_YEARS",
    "far_future",
    "Injector",
    "flip_bytes",
    "frame_of",
    "packer",
    "TlogTail",
    "source_of",
    "truncate",
    "with_timestamp",
]

#: Ten years in signing units (10 us).
TEN_YEARS = 10 * 365 * 86400 * 100_000


def far_future() -> int:
    """A signing timestamp ten years from now."""
    return signing_timestamp() + TEN_YEARS


def packer(sysid: int, compid: int, key: bytes | None = None, link_id: int = 0) -> SecureMAVLink:
    """A MAVLink 2 packer with these ids, signing with ``key`` if given."""
    return SecureMAVLink(None, sysid, compid, signing_key=key, link_id=link_id)


def frame_of(mav: SecureMAVLink, msg: mavlink2.MAVLink_message, timestamp: int | None = None):
    """Pack ``msg``; with a key and ``timestamp``, sign it with that (or a later) timestamp."""
    if timestamp is not None:
        mav.signing.timestamp = max(mav.signing.timestamp, timestamp)
    return mav.encode_frame(msg)


def with_timestamp(frame: bytes, timestamp: int) -> bytes:
    """The signed frame with new timestamp bytes: the CRC still holds, the signature not."""
    return frame[:-12] + timestamp.to_bytes(6, "little") + frame[-6:]


def flip_bytes(frame: bytes, rng: random.Random, count: int = 1, start: int = 0) -> bytes:
    """``count`` random bytes from ``start`` on replaced by different ones."""
    data = bytearray(frame)
    for _ in range(count):
        i = rng.randrange(start, len(data))
        data[i] ^= rng.randrange(1, 256)
    return bytes(data)


def truncate(frame: bytes, rng: random.Random) -> bytes:
    """The frame cut short at a random length (at least one byte)."""
    return frame[: rng.randrange(1, len(frame))]


class TlogTail:
    """The frames of a ``.tlog`` that is still being written, read as they arrive.

    Each record is an 8-byte time and a frame; :meth:`read` returns the frames added
    since the last call (a record still being written waits for the next call).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0

    def read(self) -> list[bytes]:
        """Frames appended since the last call."""
        try:
            with self.path.open("rb") as f:
                f.seek(self._offset)
                data = f.read()
        except FileNotFoundError:
            return []
        frames = []
        i = 0
        while i + 8 < len(data):
            start = i + 8
            found, _ = scan_datagram(data[start : start + 280])
            if not found or not data[start:].startswith(found[0].data):
                break
            frames.append(found[0].data)
            i = start + len(found[0].data)
        self._offset += i
        return frames


def source_of(frame: bytes) -> tuple[int, int, int]:
    """``(system, component, message id)`` of a MAVLink 2 frame."""
    return frame[5], frame[6], frame[7] | (frame[8] << 8) | (frame[9] << 16)


class Injector:
    """One UDP socket that throws datagrams at the two processes and listens to replies.

    Parameters
    ----------
    autopilot_port, daemon_port : int
        Where the two processes' link sockets are on 127.0.0.1.
    """

    def __init__(self, autopilot_port: int, daemon_port: int | None = None) -> None:
        self.autopilot = ("127.0.0.1", autopilot_port)
        self.daemon = None if daemon_port is None else ("127.0.0.1", daemon_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.sent = 0
        self.send_errors = 0
        self.vehicle_time_ms = 0
        self.position_ned_m = (0.0, 0.0, 0.0)
        self.geodetic = (0, 0, 0)  # lat, lon degE7, altitude mm of the aircraft
        self._reader = mavlink2.MAVLink(None)
        self._reader.robust_parsing = True

    def __enter__(self) -> "Injector":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def send(self, data: bytes, to: tuple[str, int]) -> None:
        """One datagram; a full socket buffer is waited out briefly, then counted."""
        for _ in range(50):
            try:
                self.sock.sendto(data, to)
                self.sent += 1
                return
            except BlockingIOError:
                select.select([], [self.sock], [], 0.01)
            except OSError:
                break
        self.send_errors += 1

    def to_autopilot(self, data: bytes) -> None:
        """A datagram for the autopilot's port."""
        self.send(data, self.autopilot)

    def to_daemon(self, data: bytes) -> None:
        """A datagram for the daemon's port."""
        assert self.daemon is not None, "no daemon port given"
        self.send(data, self.daemon)

    def drain(self, timeout_s: float = 0.0) -> int:
        """Read what came back; learn the vehicle time and position. Returns datagrams read."""
        n = 0
        select.select([self.sock], [], [], timeout_s)
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return n
            except OSError:  # e.g. ICMP port unreachable reported on the socket
                continue
            n += 1
            if len(data) < 10 or data[0] != mavlink2.PROTOCOL_MARKER_V2:
                continue
            msgid = data[7] | (data[8] << 8) | (data[9] << 16)
            if msgid not in (
                mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            ):
                continue
            try:
                msg = self._reader.decode(bytearray(data))
            except Exception:
                continue
            self.vehicle_time_ms = max(self.vehicle_time_ms, msg.time_boot_ms)
            if msgid == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                self.position_ned_m = (msg.x, msg.y, msg.z)
            else:
                self.geodetic = (msg.lat, msg.lon, msg.alt)

    def wait_telemetry(self, deadline_s: float, poke: bytes | None = None) -> None:
        """Wait (bounded) until the autopilot's telemetry reaches us; ``poke`` makes us a peer."""
        end = time.monotonic() + deadline_s
        while self.vehicle_time_ms == 0:
            if poke is not None:
                self.to_autopilot(poke)
            self.drain(0.05)
            if time.monotonic() > end:
                raise AssertionError(f"no telemetry from the autopilot within {deadline_s:.0f} s")
