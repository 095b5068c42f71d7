"""Find CRC-valid MAVLink frames in untrusted bytes, per datagram or in a byte stream.

Only framing is judged here: start marker, header, known message id, payload
length and CRC (with the message's CRC extra, so a frame of another dialect or a
corrupted one never passes). Signatures and payload decoding are the codec's job.

Two modes, because the transports differ:

- **Datagram** (UDP): each datagram is scanned on its own, so a truncated frame can
  never be completed by bytes of the next one. A frame that runs past the end of the
  datagram is reported as ``"truncated"`` and the rest of the datagram dropped; after
  a bad header or CRC the scan skips the frame the header claims, as pymavlink does.
- **Stream** (TCP, serial): bytes accumulate across reads; after a bad header or CRC
  the scan resumes one byte after the rejected start marker, so a false marker in
  line noise cannot swallow the genuine frames behind it. At most one frame's worth
  of bytes (:data:`MAX_FRAME_LEN` - 1) stays buffered between reads.

The ``MAV_IGNORE_CRC`` environment switch of pymavlink has no effect here.
"""

import re
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["MAX_FRAME_LEN", "Frame", "Reject", "scan_datagram", "StreamFramer"]

_V1 = mavlink2.PROTOCOL_MARKER_V1
_V2 = mavlink2.PROTOCOL_MARKER_V2
_HEADER_V1 = mavlink2.HEADER_LEN_V1
_HEADER_V2 = mavlink2.HEADER_LEN_V2
_SIGNATURE_BLOCK = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
_CRC_LEN = 2

MAX_FRAME_LEN = _HEADER_V2 + 255 + _CRC_LEN + _SIGNATURE_BLOCK  # 280 bytes

_MARKER = re.compile(rb"[\xfd\xfe]")

# message id -> (CRC extra, longest valid payload in bytes, extensions included)
_MESSAGES: dict[int, tuple[int, int]] = {
    msgid: (cls.crc_extra, cls.unpacker.size) for msgid, cls in mavlink2.mavlink_map.items()
}


class Frame(NamedTuple):
    """One complete frame whose header, message id, length and CRC are valid.

    A named tuple, not a dataclass: one is made per received message, and a frozen
    dataclass's constructor costs several times as much.

    Attributes
    ----------
    data : bytes
        The whole frame, from the start marker to the end of the signature block.
    msgid : int
        Message id.
    version : int
        1 or 2 (MAVLink wire version).
    signed : bool
        Whether the frame carries a signature block (MAVLink 2 only).
    """

    data: bytes
    msgid: int
    version: int
    signed: bool


@dataclass(frozen=True)
class Reject:
    """Bytes the framer refused.

    Attributes
    ----------
    reason : {"bad_data", "bad_crc", "unknown_msgid", "truncated"}
        Why.
    detail : str
        A short human-readable explanation for the log.
    """

    reason: str
    detail: str


class _Header(NamedTuple):
    frame_len: int
    msgid: int
    version: int
    signed: bool
    payload_end: int  # offset of the CRC from the frame start
    problem: Reject | None


def _header(buf: bytes | bytearray, i: int) -> _Header | None:
    """Header of the frame starting at ``buf[i]`` (a start marker), or None if incomplete."""
    available = len(buf) - i
    if buf[i] == _V2:
        if available < _HEADER_V2:
            return None
        plen, incompat = buf[i + 1], buf[i + 2]
        msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        signed = bool(incompat & _SIGNED)
        header_len, version = _HEADER_V2, 2
        frame_len = header_len + plen + _CRC_LEN + (_SIGNATURE_BLOCK if signed else 0)
        problem = None
        if incompat & ~_SIGNED:
            problem = Reject("bad_data", f"unsupported incompat_flags {incompat:#04x}")
    else:
        if available < _HEADER_V1:
            return None
        plen, msgid = buf[i + 1], buf[i + 5]
        signed, header_len, version = False, _HEADER_V1, 1
        frame_len = header_len + plen + _CRC_LEN
        problem = None
    known = _MESSAGES.get(msgid)
    if problem is None and known is None:
        problem = Reject("unknown_msgid", f"message id {msgid} is not in the common dialect")
    elif problem is None and plen > known[1]:
        problem = Reject(
            "bad_data", f"payload of {plen} bytes for message id {msgid} (at most {known[1]})"
        )
    return _Header(frame_len, msgid, version, signed, header_len + plen, problem)


def _crc_ok(frame: bytes, head: _Header) -> bool:
    crc_extra = _MESSAGES[head.msgid][0]
    crc = mavlink2.x25crc(frame[1 : head.payload_end])
    crc.accumulate(bytes((crc_extra,)))
    found = int.from_bytes(frame[head.payload_end : head.payload_end + _CRC_LEN], "little")
    return crc.crc == found


def _scan(buf: bytes | bytearray, datagram: bool) -> tuple[list[Frame], list[Reject], int]:
    """Frames and rejects in ``buf``, and how many leading bytes were consumed."""
    frames: list[Frame] = []
    rejects: list[Reject] = []
    n = len(buf)
    i = 0
    while i < n:
        marker = _MARKER.search(buf, i)
        if marker is None:
            rejects.append(Reject("bad_data", f"{n - i} bytes without a start marker"))
            return frames, rejects, n
        if marker.start() > i:
            rejects.append(Reject("bad_data", f"{marker.start() - i} bytes before a start marker"))
            i = marker.start()
        head = _header(buf, i)
        if head is None or (head.problem is None and i + head.frame_len > n):
            if datagram:
                rejects.append(Reject("truncated", f"frame cut short: {n - i} bytes left over"))
                return frames, rejects, n
            return frames, rejects, i
        if head.problem is not None:
            rejects.append(head.problem)
            i = min(n, i + head.frame_len) if datagram else i + 1
            continue
        end = i + head.frame_len
        frame = bytes(buf[i:end])
        if not _crc_ok(frame, head):
            rejects.append(Reject("bad_crc", f"bad CRC in message id {head.msgid}"))
            i = end if datagram else i + 1
            continue
        frames.append(Frame(frame, head.msgid, head.version, head.signed))
        i = end
    return frames, rejects, n


def scan_datagram(data: bytes | bytearray) -> tuple[list[Frame], list[Reject]]:
    """Split one datagram into frames; nothing carries over to the next datagram.

    Parameters
    ----------
    data : bytes
        One received datagram.

    Returns
    -------
    frames : list of Frame
        The valid frames, in order.
    rejects : list of Reject
        What was refused, leftover bytes of a cut-short frame as ``"truncated"``.
    """
    frames, rejects, _ = _scan(data, datagram=True)
    return frames, rejects


class StreamFramer:
    """Frames from a byte stream (one TCP connection or serial port), read in pieces."""

    def __init__(self) -> None:
        self._buf = bytearray()

    @property
    def buffered(self) -> int:
        """Bytes kept for the next :meth:`feed` (less than :data:`MAX_FRAME_LEN`)."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray) -> tuple[list[Frame], list[Reject]]:
        """Add received bytes and take every complete frame out.

        Returns
        -------
        frames : list of Frame
            Valid frames completed by these bytes, in order.
        rejects : list of Reject
            What was refused (garbage, bad headers, bad CRCs).
        """
        self._buf += data
        frames, rejects, consumed = _scan(self._buf, datagram=False)
        del self._buf[:consumed]
        return frames, rejects

    def reset(self) -> None:
        """Forget buffered bytes (after a reconnect)."""
        self._buf.clear()
