"""MAVLink 2 message signing: key files, timestamps and a signature check that holds.

A signed frame ends in a 13-byte block: link id (1 byte), timestamp (6 bytes,
little-endian, units of 10 us since 2015-01-01 00:00:00 UTC) and the first 6 bytes
of ``sha256(key + frame[:-6])``. The receiver keeps the last timestamp of each
stream ``(link_id, sysid, compid)`` and rejects any that does not increase.

pymavlink 2.4.50's ``MAVLink.check_signature`` stores a frame's timestamp for its
stream *before* it verifies the signature. The frame CRC does not cover the
signature block, so one forged frame, or one genuine frame whose timestamp bytes
were corrupted, that carries a far-future timestamp makes every later genuine
frame of that stream look like a replay: the real sender is locked out until its
clock passes the forged value. It also lets anyone grow the stream table without
the key. :class:`SecureMAVLink` verifies the signature first and only then compares
and advances the stream's timestamp.
"""

import hashlib
import hmac
import os
import stat
import time
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from mavio.errors import MavioError

__all__ = [
    "KEY_LENGTH",
    "MAVLINK_EPOCH_UNIX_S",
    "NEW_STREAM_TOLERANCE",
    "SigningError",
    "SecureMAVLink",
    "load_signing_key",
    "signing_timestamp",
]

KEY_LENGTH = 32
MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00:00 UTC
NEW_STREAM_TOLERANCE = 6000 * 1000  # 60 s in signing units, as pymavlink and the C library
_UNITS_PER_S = 100_000  # signing timestamps count 10 us
_SIGNATURE_LEN = 6


class SigningError(MavioError, ValueError):
    """A signing key is unusable; the message names the key file and what is wrong."""


def load_signing_key(path: str | os.PathLike) -> bytes:
    """Read a 32-byte MAVLink 2 secret key from a file only its owner can access.

    Create one with ``head -c 32 /dev/urandom > KEY && chmod 600 KEY``.

    Parameters
    ----------
    path : str or os.PathLike
        The key file: exactly 32 raw bytes, mode ``0o600`` or stricter.

    Returns
    -------
    bytes
        The 32-byte key.

    Raises
    ------
    SigningError
        If the file is missing, unreadable, not a regular file, readable or writable
        by group or others (``mode & 0o077 != 0``), or not exactly 32 bytes long.
    """
    name = os.fspath(path)
    try:
        fd = os.open(name, os.O_RDONLY)
    except FileNotFoundError as exc:
        raise SigningError(f"signing key file {name!r} does not exist") from exc
    except OSError as exc:
        raise SigningError(f"signing key file {name!r} cannot be opened: {exc.strerror}") from exc
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise SigningError(f"signing key file {name!r} is not a regular file")
        mode = stat.S_IMODE(info.st_mode)
        if mode & 0o077:
            raise SigningError(
                f"signing key file {name!r} is accessible by group or others "
                f"(mode {mode:#o}); expected 0o600 or stricter (chmod 600 {name})"
            )
        key = b""
        while len(key) <= KEY_LENGTH:
            more = os.read(fd, KEY_LENGTH + 1 - len(key))
            if not more:
                break
            key += more
    except OSError as exc:
        raise SigningError(f"signing key file {name!r} cannot be read: {exc.strerror}") from exc
    finally:
        os.close(fd)
    if len(key) != KEY_LENGTH:
        more = " or more" if len(key) > KEY_LENGTH else ""
        raise SigningError(
            f"signing key file {name!r} holds {len(key)}{more} bytes; "
            f"expected exactly {KEY_LENGTH} raw bytes"
        )
    return key


def signing_timestamp(t_unix_s: float | None = None) -> int:
    """A signing timestamp: units of 10 us since 2015-01-01 00:00:00 UTC.

    Parameters
    ----------
    t_unix_s : float, optional
        Time (s since the Unix epoch); the wall clock if omitted.
    """
    if t_unix_s is None:
        t_unix_s = time.time()
    return max(0, int((t_unix_s - MAVLINK_EPOCH_UNIX_S) * _UNITS_PER_S))


def _check_id(name: str, value: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 255:
        raise ValueError(f"{name} must be an integer in 0..255, got {value!r}")
    return value


class SecureMAVLink(mavlink2.MAVLink):
    """pymavlink's MAVLink 2 codec with a signature check that verifies before it remembers.

    Parameters
    ----------
    file : object
        Where :meth:`send` writes packed frames (an object with ``write(bytes)``),
        or ``None`` if only :meth:`encode_frame` and ``decode`` are used.
    source_system, source_component : int
        Our system and component ids (0..255).
    signing_key : bytes, optional
        32-byte secret key. With a key, outgoing frames are signed and incoming
        frames must carry a valid signature.
    link_id : int
        Link id written into our signatures (0..255).

    Attributes
    ----------
    signature_reject : str or None
        Why the last :meth:`check_signature` refused a frame: ``"bad_signature"``
        or ``"replay"``; ``None`` after an accepted frame. The decoder resets it
        before each frame.
    """

    def __init__(
        self,
        file: Any,
        source_system: int,
        source_component: int,
        signing_key: bytes | None = None,
        link_id: int = 0,
    ) -> None:
        super().__init__(
            file,
            srcSystem=_check_id("source_system", source_system),
            srcComponent=_check_id("source_component", source_component),
        )
        self.robust_parsing = True
        self.signature_reject: str | None = None
        _check_id("link_id", link_id)
        if signing_key is not None:
            if not isinstance(signing_key, bytes | bytearray) or len(signing_key) != KEY_LENGTH:
                raise SigningError(
                    f"signing key must be {KEY_LENGTH} bytes, got {type(signing_key).__name__}"
                    f" of length {len(signing_key) if hasattr(signing_key, '__len__') else '?'}"
                )
            self.signing.secret_key = bytes(signing_key)
            self.signing.link_id = link_id
            self.signing.sign_outgoing = True
            self.signing.timestamp = signing_timestamp()

    @property
    def signing_key_set(self) -> bool:
        """Whether a secret key is set (outgoing frames signed, incoming verified)."""
        return self.signing.secret_key is not None

    def refresh_timestamp(self) -> None:
        """Advance our signing timestamp to the wall clock if it lags behind it.

        Keeps our timestamps close to real time however few frames we send, so a
        peer that restarts does not take our stream for one more than 60 s old.
        """
        self.signing.timestamp = max(self.signing.timestamp, signing_timestamp())

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        """Verify a signed frame, then its timestamp; only then advance the stream's timestamp.

        Parameters
        ----------
        msgbuf : bytearray
            The whole frame, signature block included.
        srcSystem, srcComponent : int
            The frame's source ids, which with the link id name its stream.

        Returns
        -------
        bool
            Whether to accept the frame. On refusal :attr:`signature_reject` says why.
        """
        key = self.signing.secret_key
        if key is None or len(msgbuf) < mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN:
            self.signature_reject = "bad_signature"
            return False
        expected = hashlib.sha256(key + bytes(msgbuf[:-_SIGNATURE_LEN])).digest()[:_SIGNATURE_LEN]
        if not hmac.compare_digest(expected, bytes(msgbuf[-_SIGNATURE_LEN:])):
            self.signature_reject = "bad_signature"
            return False
        link_id = msgbuf[-mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN]
        timestamp = int.from_bytes(msgbuf[-12:-_SIGNATURE_LEN], "little")
        stream = (link_id, srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        if last is not None:
            if timestamp <= last:
                self.signature_reject = "replay"
                return False
        else:
            self.refresh_timestamp()
            if timestamp + NEW_STREAM_TOLERANCE < self.signing.timestamp:
                self.signature_reject = "replay"
                return False
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        self.signature_reject = None
        return True

    def encode_frame(self, msg: mavlink2.MAVLink_message, force_mavlink1: bool = False) -> bytes:
        """Pack one message with our ids and sequence number, signed if a key is set.

        Each signed frame gets a timestamp strictly greater than the previous one and
        no earlier than the wall clock.
        """
        if self.signing.sign_outgoing:
            self.refresh_timestamp()
        buf = msg.pack(self, force_mavlink1=force_mavlink1)
        self.seq = (self.seq + 1) % 256
        self.total_packets_sent += 1
        self.total_bytes_sent += len(buf)
        return buf

    def send(self, mavmsg: mavlink2.MAVLink_message, force_mavlink1: bool = False) -> None:
        """Pack a message (see :meth:`encode_frame`) and write it to ``file``."""
        buf = self.encode_frame(mavmsg, force_mavlink1=force_mavlink1)
        self.file.write(buf)
        if self.send_callback is not None:
            self.send_callback(mavmsg, *self.send_callback_args, **self.send_callback_kwargs)
