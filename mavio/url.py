"""Connection URLs in pymavlink's syntax, parsed into one record.

The accepted forms are listed in :data:`URL_FORMS`; ``udp:`` means ``udpin:`` as
it does in pymavlink. A listening URL (``udpin``, ``tcpin``) may name port 0 to
let the operating system choose a free port.
"""

from dataclasses import dataclass
from typing import Literal

from mavio.errors import UrlError

__all__ = ["URL_FORMS", "DEFAULT_BAUD", "EndpointUrl", "parse_url"]

URL_FORMS = (
    "udpin:HOST:PORT (listen for UDP; answer every peer heard recently)",
    "udp:HOST:PORT (the same as udpin, as in pymavlink)",
    "udpout:HOST:PORT (send UDP to HOST:PORT; replies arrive on the same socket)",
    "tcp:HOST:PORT (TCP client)",
    "tcpin:HOST:PORT (TCP server)",
    "/dev/DEVICE[,BAUD] (serial port)",
)

DEFAULT_BAUD = 115200

Kind = Literal["udpin", "udpout", "tcp", "tcpin", "serial"]

_SCHEMES: dict[str, Kind] = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "tcp": "tcp",
    "tcpin": "tcpin",
}
_LISTENING = ("udpin", "tcpin")


@dataclass(frozen=True)
class EndpointUrl:
    """A parsed connection URL.

    Attributes
    ----------
    text : str
        The URL as given.
    kind : {"udpin", "udpout", "tcp", "tcpin", "serial"}
        Transport and direction.
    host : str
        Host name or IPv4 address (network kinds), else ``""``.
    port : int
        UDP or TCP port (network kinds), else 0.
    device : str
        Device path (serial), else ``""``.
    baud : int
        Line rate (bit/s, serial), else 0.
    """

    text: str
    kind: Kind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


def _fail(url: str, problem: str) -> UrlError:
    forms = "; ".join(URL_FORMS)
    return UrlError(f"invalid MAVLink URL {url!r}: {problem}; accepted forms: {forms}")


def _parse_serial(url: str) -> EndpointUrl:
    device, sep, baud_text = url.partition(",")
    baud = DEFAULT_BAUD
    if sep:
        if not baud_text.isdigit() or int(baud_text) <= 0:
            raise _fail(url, f"baud rate {baud_text!r} is not a positive integer")
        baud = int(baud_text)
    if device == "/" or any(c.isspace() for c in device):
        raise _fail(url, f"device path {device!r} is not valid")
    return EndpointUrl(text=url, kind="serial", device=device, baud=baud)


def parse_url(url: str) -> EndpointUrl:
    """Parse a pymavlink-style connection URL.

    Parameters
    ----------
    url : str
        One of the forms in :data:`URL_FORMS`.

    Returns
    -------
    EndpointUrl

    Raises
    ------
    UrlError
        If the URL matches none of the forms; the message names the URL, what is
        wrong and lists the accepted forms.
    """
    if not isinstance(url, str) or not url:
        raise _fail(str(url), "empty or not a string")
    if url.startswith("/"):
        return _parse_serial(url)
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in _SCHEMES:
        raise _fail(url, f"unknown scheme {scheme!r}")
    kind = _SCHEMES[scheme]
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise _fail(url, "expected HOST:PORT after the scheme")
    if any(c.isspace() or c in "/[]" for c in host):
        raise _fail(url, f"host {host!r} is not a host name or IPv4 address")
    if not port_text.isdigit():
        raise _fail(url, f"port {port_text!r} is not an integer")
    port = int(port_text)
    lowest = 0 if kind in _LISTENING else 1
    if not lowest <= port <= 65535:
        raise _fail(url, f"port {port} is outside {lowest}..65535")
    return EndpointUrl(text=url, kind=kind, host=host, port=port)
