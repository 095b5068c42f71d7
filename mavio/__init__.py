"""MAVLink I/O: MAVLink 2 (common dialect) endpoints that survive hostile input.

The RTA daemon and the mock autopilot both talk through :class:`MavEndpoint`:
pymavlink-style URLs (UDP with many peers, TCP, serial), MAVLink 2 signing with a
timestamp check that a forged frame cannot poison (:class:`SecureMAVLink`), framing
that never lets one datagram complete another's frame, and counters for every
rejection. :class:`TlogWriter` records traffic in pymavlink's ``.tlog`` format.

Modules, one job each: :mod:`~mavio.url` (connection strings), :mod:`~mavio.signing`
(keys, timestamps, the signature check), :mod:`~mavio.framing` (finding valid frames),
:mod:`~mavio.codec` (signing policy and decoding), :mod:`~mavio.udp` and
:mod:`~mavio.stream` (transports), :mod:`~mavio.endpoint`, :mod:`~mavio.tlog` and
:mod:`~mavio.flush` (when buffered logs reach the disk), :mod:`~mavio.busypoll`
(polling without blocking for a moment after input, for lockstep simulation).
"""

from mavio.codec import REJECT_COUNTERS
from mavio.endpoint import MavEndpoint
from mavio.errors import EndpointError, MavioError, UrlError
from mavio.signing import SecureMAVLink, SigningError, load_signing_key, signing_timestamp
from mavio.tlog import TlogWriter
from mavio.url import URL_FORMS, parse_url

__all__ = [
    "EndpointError",
    "MavEndpoint",
    "MavioError",
    "REJECT_COUNTERS",
    "SecureMAVLink",
    "SigningError",
    "TlogWriter",
    "URL_FORMS",
    "UrlError",
    "load_signing_key",
    "parse_url",
    "signing_timestamp",
]
