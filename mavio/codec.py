"""From untrusted bytes to accepted messages, with every rejection counted by reason.

The framer (:mod:`mavio.framing`) finds CRC-valid frames; this module applies the
signing policy and decodes the payload with our :class:`~mavio.signing.SecureMAVLink`:

- with a key, only frames with a valid signature and a fresh timestamp pass
  (``rx_unsigned``, ``rx_bad_signature``, ``rx_replay`` otherwise);
- without a key, unsigned and signed frames alike pass; signed ones are counted as
  ``rx_signed_unverified`` because their signature cannot be checked.

Every rejection adds one to ``counters["rx_<reason>"]`` and is logged on the
``mavio`` logger at most once per reason per few seconds.
"""

import collections
import logging
from collections.abc import Hashable

from pymavlink.dialects.v20 import common as mavlink2

from mavio.framing import Frame, Reject, StreamFramer, scan_datagram
from mavio.ratelimit import RateLimitedLog
from mavio.signing import SecureMAVLink

__all__ = ["REJECT_COUNTERS", "Decoder"]

logger = logging.getLogger("mavio")

#: Counter names of every reason a frame or some bytes can be refused.
REJECT_COUNTERS = (
    "rx_bad_data",
    "rx_bad_crc",
    "rx_unknown_msgid",
    "rx_truncated",
    "rx_unsigned",
    "rx_bad_signature",
    "rx_replay",
)


def _where(frame: Frame, origin: str) -> str:
    """The frame's message id, source ids and sender, for a rejection's log line."""
    offset = 5 if frame.version == 2 else 3
    sysid, compid = frame.data[offset], frame.data[offset + 1]
    return f"message id {frame.msgid} from {sysid}/{compid} at {origin}"


class Decoder:
    """Accept or reject received bytes; keeps one stream buffer per live connection.

    Parameters
    ----------
    mav : SecureMAVLink
        Decodes payloads and checks signatures (its key sets the policy).
    counters : collections.Counter
        Incremented for each accepted message and each rejection.
    log : RateLimitedLog, optional
        Where rejections are reported; a 5 s limit on the ``mavio`` logger if omitted.
    """

    def __init__(
        self,
        mav: SecureMAVLink,
        counters: collections.Counter,
        log: RateLimitedLog | None = None,
    ) -> None:
        self.mav = mav
        self.counters = counters
        self.log = log if log is not None else RateLimitedLog(logger)
        self._framers: dict[Hashable, StreamFramer] = {}

    def datagram(self, data: bytes, origin: str = "") -> list[mavlink2.MAVLink_message]:
        """Accepted messages of one datagram, in order (nothing carries over)."""
        frames, rejects = scan_datagram(data)
        return self._finish(frames, rejects, origin)

    def stream(
        self, source: Hashable, data: bytes, origin: str = ""
    ) -> list[mavlink2.MAVLink_message]:
        """Accepted messages completed by ``data`` on the byte stream ``source``."""
        framer = self._framers.get(source)
        if framer is None:
            framer = self._framers[source] = StreamFramer()
        frames, rejects = framer.feed(data)
        return self._finish(frames, rejects, origin)

    def forget(self, source: Hashable) -> None:
        """Drop the buffer of a stream that closed."""
        self._framers.pop(source, None)

    @property
    def buffered_bytes(self) -> int:
        """Bytes held in all stream buffers, waiting for the rest of a frame."""
        return sum(f.buffered for f in self._framers.values())

    def _finish(
        self, frames: list[Frame], rejects: list[Reject], origin: str
    ) -> list[mavlink2.MAVLink_message]:
        for r in rejects:
            self._reject(r.reason, "%s from %s", r.detail, origin)
        accepted = []
        for frame in frames:
            msg = self.accept(frame, origin)
            if msg is not None:
                accepted.append(msg)
        return accepted

    def accept(self, frame: Frame, origin: str = "") -> mavlink2.MAVLink_message | None:
        """Apply the signing policy to one frame and decode it; None if refused."""
        keyed = self.mav.signing_key_set
        if keyed and not frame.signed:
            self._reject("unsigned", "%s: not signed", _where(frame, origin))
            return None
        self.mav.signature_reject = None
        try:
            msg = self.mav.decode(bytearray(frame.data))
        except mavlink2.MAVError as exc:
            reason = self.mav.signature_reject or "bad_data"
            detail = exc.message if reason == "bad_data" else reason.replace("_", " ")
            self._reject(reason, "%s: %s", _where(frame, origin), detail)
            return None
        except Exception as exc:  # hostile input must never escape: count and go on
            where = _where(frame, origin)
            self._reject("bad_data", "%s: %s: %s", where, type(exc).__name__, exc)
            return None
        if isinstance(msg, mavlink2.MAVLink_bad_data | mavlink2.MAVLink_unknown):
            self._reject("bad_data", "%s: undecodable", _where(frame, origin))
            return None
        if frame.signed and not keyed:
            self.counters["rx_signed_unverified"] += 1
        self.counters["rx_messages"] += 1
        return msg

    def _reject(self, reason: str, message: str, *args: object) -> None:
        self.counters[f"rx_{reason}"] += 1
        self.log.warning(reason, "rejected (%s): " + message, reason, *args)
