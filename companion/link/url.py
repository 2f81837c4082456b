"""Connection URLs as operators write them (serial, udpin, udpout, tcp, tcpin)."""

from __future__ import annotations

import termios
from dataclasses import dataclass

from companion.link.errors import LinkUrlError

__all__ = ["LinkUrl", "parse_url"]

#: termios speed constant of every supported baud rate (bit/s)
SERIAL_BAUDS = {
    int(name[1:]): getattr(termios, name)
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit() and int(name[1:]) >= 1200
}


@dataclass(frozen=True)
class LinkUrl:
    """A parsed connection URL.

    ``scheme``: serial | udpin | udpout | tcp | tcpin. For serial, ``host`` is the device path and
    ``port`` the baud rate (bit/s); otherwise ``host``/``port`` are the IP address (or name) and
    UDP/TCP port. ``url`` is the text as written.
    """

    scheme: str
    host: str
    port: int
    url: str

    @property
    def device(self) -> str:
        """Serial device path (serial only)."""
        return self.host

    @property
    def baud(self) -> int:
        """Serial baud rate in bit/s (serial only)."""
        return self.port


_SCHEME_ALIASES = {"serial": "serial", "udpin": "udpin", "udp": "udpin", "udpout": "udpout",
                   "tcp": "tcp", "tcpout": "tcp", "tcpin": "tcpin"}


def parse_url(url: str, default_baud: int = 57600) -> LinkUrl:
    """Parse a connection URL as operators write them.

    Accepted: ``serial:///dev/serial0:921600`` (also ``serial:/dev/ttyUSB0:57600`` and a bare
    ``/dev/ttyACM0[:baud]``; baud defaults to ``default_baud``), ``udpin://0.0.0.0:14550``
    (listen; ``udp://`` and ``udpin://:14540`` too), ``udpout://host:port`` (send to),
    ``tcp://host:port`` (client), ``tcpin://host:port`` (server). ``//`` after the scheme is
    optional (``udpin:0.0.0.0:14550`` as in mavutil). IPv6 hosts go in brackets.

    Raises :class:`LinkUrlError` naming the URL, the bad part and why.
    """
    if not isinstance(url, str) or not url.strip():
        raise LinkUrlError(str(url), "empty URL")
    text = url.strip()
    if text.startswith("/dev/"):
        scheme, rest = "serial", text
    else:
        if ":" not in text:
            raise LinkUrlError(url, "missing scheme (serial, udpin, udpout, tcp, tcpin)")
        scheme_raw, rest = text.split(":", 1)
        scheme_key = scheme_raw.lower()
        if scheme_key not in _SCHEME_ALIASES:
            raise LinkUrlError(
                url, f"unknown scheme {scheme_raw!r}; use one of serial, udpin, udpout, tcp, tcpin")
        scheme = _SCHEME_ALIASES[scheme_key]
        if rest.startswith("//"):
            rest = rest[2:]
    if scheme == "serial":
        return _parse_serial(url, rest, default_baud)
    host, port = _split_host_port(url, rest)
    if scheme in ("udpout", "tcp") and not host:
        raise LinkUrlError(url, f"{scheme} needs a host to connect to")
    if port == 0 and scheme in ("udpout", "tcp"):
        raise LinkUrlError(url, f"{scheme} needs a port in 1..65535 to connect to, got 0")
    if not host:
        # listen on the loopback unless told otherwise (udpin://0.0.0.0:14550 to serve the
        # network): a local router or simulator is all a companion needs (issue 13)
        host = "127.0.0.1"
    return LinkUrl(scheme, host, port, url)


def _parse_serial(url: str, rest: str, default_baud: int) -> LinkUrl:
    device, baud_text = rest, ""
    for sep in (",", ":"):
        if sep in rest:
            device, baud_text = rest.rsplit(sep, 1)
            break
    if not device:
        raise LinkUrlError(url, "serial URL without a device path")
    if not device.startswith("/"):
        raise LinkUrlError(url, f"serial device {device!r} must be an absolute path like "
                                "/dev/serial0")
    if baud_text == "":
        baud = default_baud
    else:
        try:
            baud = int(baud_text)
        except ValueError:
            raise LinkUrlError(url, f"baud rate {baud_text!r} is not an integer") from None
    if baud not in SERIAL_BAUDS:
        raise LinkUrlError(url, f"baud rate {baud} is not supported; use one of "
                                f"{', '.join(str(b) for b in sorted(SERIAL_BAUDS))}")
    return LinkUrl("serial", device, baud, url)


def _split_host_port(url: str, rest: str) -> tuple[str, int]:
    rest = rest.rstrip("/")
    if rest.startswith("["):
        end = rest.find("]")
        if end < 0 or not rest[end + 1:].startswith(":"):
            raise LinkUrlError(url, "IPv6 host must be written [addr]:port")
        host, port_text = rest[1:end], rest[end + 2:]
    else:
        if ":" not in rest:
            raise LinkUrlError(url, "missing port (write host:port)")
        host, port_text = rest.rsplit(":", 1)
        if ":" in host:
            raise LinkUrlError(url, f"host {host!r} has a ':'; write IPv6 hosts as [addr]:port")
    if "/" in host or " " in host:
        raise LinkUrlError(url, f"host {host!r} is not a host name or address")
    try:
        port = int(port_text)
    except ValueError:
        raise LinkUrlError(url, f"port {port_text!r} is not an integer") from None
    if not 0 <= port <= 65535:  # 0 = any free port, for listening sockets only
        raise LinkUrlError(url, f"port {port} is outside 1..65535")
    return host, port
