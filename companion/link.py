"""The companion's MAVLink link: one asyncio connection to the autopilot over pymavlink.

The link is a proper MAVLink component (MAV_COMP_ID_ONBOARD_COMPUTER = 191): it sends its own
1 Hz HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID), watches the autopilot's
HEARTBEAT (component 1) and declares the link lost after a configurable silence, and regained
when heartbeats come back.

Design (why it looks like this):

* pymavlink is used only as a codec (``MAVLink.parse_char`` / ``MAVLink_message.pack``), never
  for I/O: every transport is a non-blocking file descriptor registered with
  ``loop.add_reader``, so the reader never blocks the event loop and the same code runs on the
  lockstep virtual-time loop of ``sim_bridge.clock`` (a thread would run in real time and break
  lockstep). Serial ports are configured with :mod:`termios` and read the same way.
* Parsing is robust: malformed bytes, bad CRCs, unknown message ids and refused (unsigned)
  frames are counted in :class:`LinkStats`, never raised.
* Subscriptions are bounded queues (oldest message dropped on overflow, counted): a slow
  consumer loses old telemetry, it never stalls the reader or grows memory.
* Commands (COMMAND_LONG / COMMAND_INT) wait for the matching COMMAND_ACK from the commanded
  system/component, re-send with an incremented ``confirmation`` after a per-attempt timeout,
  honour MAV_RESULT_IN_PROGRESS, and end in a typed :class:`CommandError` (like MAVSDK's
  ``ActionError`` results). Unused float params are NaN, unused integer params INT32_MAX.
* Every frame in and out is written to a ``.tlog`` (pymavlink's format: 8-byte big-endian
  microsecond timestamp + raw frame), readable by ``mavlogdump.py``.
* MAVLink 2 signing (pymavlink's signing state) is switched on with a 32-byte key file; with
  signing on, unsigned frames are refused (by default all but RADIO_STATUS, as the MAVLink
  signing guide recommends) and counted.

Time: all timing comes from ``asyncio.get_running_loop().time()`` and ``asyncio.sleep``. The
only wall-clock reads anchor the .tlog timestamps and the signing timestamp at start-up, which
the MAVLink formats define as wall-clock based.
"""

from __future__ import annotations

import os

# MAVLink 2 everywhere; mavutil reads this at import time (we import the v20 dialect directly).
os.environ.setdefault("MAVLINK20", "1")

import asyncio
import collections
import contextlib
import enum
import errno
import inspect
import ipaddress
import logging
import math
import socket
import struct
import termios
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mission.errors import PanelsweepError

__all__ = [
    "DEFAULT_UNSIGNED_ALLOWED",
    "INT32_UNUSED",
    "CommandAck",
    "CommandCancelled",
    "CommandDenied",
    "CommandError",
    "CommandFailed",
    "CommandTemporarilyRejected",
    "CommandTimeout",
    "CommandUnsupported",
    "CommandWrongMessage",
    "LinkClosedError",
    "LinkError",
    "LinkEvent",
    "LinkState",
    "LinkStats",
    "LinkUrl",
    "LinkUrlError",
    "MavLink",
    "MessageTimeout",
    "NotConnectedError",
    "SigningKeyError",
    "Subscription",
    "TlogWriter",
    "load_signing_key",
    "mavlink2",
    "parse_url",
    "read_tlog",
]

log = logging.getLogger(__name__)

#: Value of an unused integer command parameter (COMMAND_INT x / y), per the MAVLink spec.
INT32_UNUSED = 2**31 - 1
#: Messages accepted unsigned when signing is on (MAVLink signing guide: radios cannot sign).
DEFAULT_UNSIGNED_ALLOWED = frozenset({"RADIO_STATUS"})
#: Messages that command a component; refused unsigned even with ``unsigned_policy="commands"``.
COMMANDING_MESSAGES = frozenset({
    "COMMAND_LONG", "COMMAND_INT", "COMMAND_CANCEL", "SET_MODE", "PARAM_SET", "PARAM_EXT_SET",
    "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET",
    "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_COUNT", "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT", "SETUP_SIGNING", "FILE_TRANSFER_PROTOCOL", "SET_GPS_GLOBAL_ORIGIN",
    "SET_HOME_POSITION", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE",
})
_SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing timestamp epoch
_SERIAL_BAUDS = {
    int(name[1:]): getattr(termios, name)
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit() and int(name[1:]) >= 1200
}


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------
class LinkError(PanelsweepError):
    """Base of every error of the MAVLink link."""


class LinkUrlError(LinkError, ValueError):
    """A connection URL that cannot be used; says which URL, which part and why."""

    def __init__(self, url: str, reason: str):
        self.url = url
        self.reason = reason
        super().__init__(
            f"connection URL {url!r}: {reason} (examples: serial:///dev/serial0:921600, "
            "udpin://0.0.0.0:14550, udpout://192.168.1.10:14550, tcp://127.0.0.1:5760)")


class SigningKeyError(LinkError):
    """A signing key file that cannot be used (file, size, reason)."""


class LinkClosedError(LinkError):
    """The link (or the subscription) was closed."""


class NotConnectedError(LinkError):
    """No autopilot heartbeat yet, so the command has no target."""


class MessageTimeout(LinkError, TimeoutError):
    """No matching message arrived within the timeout."""


class CommandError(LinkError):
    """A command that did not succeed. ``result`` is the MAV_RESULT (None on timeout)."""

    def __init__(self, command: int, result: int | None, attempts: int, reason: str = "",
                 result_param2: int = 0):
        self.command = command
        self.command_name = _enum_name("MAV_CMD", command)
        self.result = result
        self.attempts = attempts
        self.result_param2 = result_param2
        self.reason = reason
        what = "no COMMAND_ACK" if result is None else _enum_name("MAV_RESULT", result)
        extra = f": {reason}" if reason else ""
        super().__init__(f"{self.command_name} ({command}) failed after {attempts} attempt(s): "
                         f"{what}{extra}")


class CommandTimeout(CommandError, TimeoutError):
    """No COMMAND_ACK after all retries (or IN_PROGRESS never finished)."""


class CommandTemporarilyRejected(CommandError):
    """MAV_RESULT_TEMPORARILY_REJECTED: valid but not now (busy); try again later."""


class CommandDenied(CommandError):
    """MAV_RESULT_DENIED: invalid parameters or not allowed in this state (e.g. pre-arm)."""


class CommandUnsupported(CommandError):
    """MAV_RESULT_UNSUPPORTED: the target does not know this command."""


class CommandFailed(CommandError):
    """MAV_RESULT_FAILED (or an unknown result): executed but failed."""


class CommandCancelled(CommandError):
    """MAV_RESULT_CANCELLED: a long-running command was cancelled."""


class CommandWrongMessage(CommandUnsupported):
    """MAV_RESULT_COMMAND_LONG_ONLY / COMMAND_INT_ONLY: resend with the other message."""


# MAV_RESULT_CANCELLED (6) is in common.xml but not in pymavlink 2.4.50's generated dialect
_MAV_RESULT_CANCELLED = 6

_RESULT_ERRORS: dict[int, type[CommandError]] = {
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED: CommandTemporarilyRejected,
    mavlink2.MAV_RESULT_DENIED: CommandDenied,
    mavlink2.MAV_RESULT_UNSUPPORTED: CommandUnsupported,
    mavlink2.MAV_RESULT_FAILED: CommandFailed,
    _MAV_RESULT_CANCELLED: CommandCancelled,
    mavlink2.MAV_RESULT_COMMAND_LONG_ONLY: CommandWrongMessage,
    mavlink2.MAV_RESULT_COMMAND_INT_ONLY: CommandWrongMessage,
}


def _enum_name(enum_name: str, value: int) -> str:
    if enum_name == "MAV_RESULT" and value == _MAV_RESULT_CANCELLED:
        return "MAV_RESULT_CANCELLED"
    entry = mavlink2.enums.get(enum_name, {}).get(value)
    return entry.name if entry is not None else f"{enum_name}_{value}"


# --------------------------------------------------------------------------------------------
# URLs
# --------------------------------------------------------------------------------------------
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
        host = "0.0.0.0"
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
    if baud not in _SERIAL_BAUDS:
        raise LinkUrlError(url, f"baud rate {baud} is not supported; use one of "
                                f"{', '.join(str(b) for b in sorted(_SERIAL_BAUDS))}")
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


# --------------------------------------------------------------------------------------------
# signing key, tlog
# --------------------------------------------------------------------------------------------
def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """Read a MAVLink 2 signing secret (32 bytes) from ``path``.

    The file holds either the 32 raw bytes or 64 hexadecimal characters (whitespace ignored).
    Raises :class:`SigningKeyError` with the file and the reason otherwise.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read signing key: {exc.strerror or exc}") from None
    if len(data) == 32:
        return data
    try:
        text = data.decode("ascii").strip()
        key = bytes.fromhex(text)
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != 32:
        raise SigningKeyError(
            f"{p}: signing key must be 32 raw bytes or 64 hex characters, got {len(data)} bytes")
    return key


class TlogWriter:
    """Append MAVLink frames to a .tlog: big-endian uint64 microseconds + the raw frame.

    ``clock()`` returns the timestamp in seconds since the Unix epoch. Writes are buffered by the
    file object (a frame is < 300 bytes) and flushed by :meth:`flush` (the link does it once a
    second) and on close, so disk I/O never stalls the event loop for long.
    """

    def __init__(self, path: str | os.PathLike[str], clock: Callable[[], float]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "ab")  # lives as long as the link
        self._clock = clock
        self.frames = 0

    def write(self, frame: bytes | bytearray) -> None:
        """Log one raw frame stamped with ``clock()`` (µs)."""
        if self._f.closed:
            return
        usec = int(self._clock() * 1e6)
        self._f.write(struct.pack(">Q", usec) + bytes(frame))
        self.frames += 1

    def flush(self) -> None:
        """Push buffered frames to the OS."""
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        """Flush and close the file."""
        if not self._f.closed:
            self._f.close()


def read_tlog(path: str | os.PathLike[str]) -> list[Any]:
    """Read every message of a .tlog with pymavlink's own reader (mavutil.mavlink_connection).

    Returns the messages in file order; each has ``_timestamp`` (s since the epoch). Used to
    check that our logs are what mavlogdump reads.
    """
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    out = []
    try:
        while True:
            m = mlog.recv_msg()
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        mlog.close()
    return out


# --------------------------------------------------------------------------------------------
# small data types
# --------------------------------------------------------------------------------------------
class LinkState(enum.Enum):
    """Kinds of :class:`LinkEvent`."""

    CONNECTED = "connected"
    LOST = "lost"
    REGAINED = "regained"


@dataclass(frozen=True)
class LinkEvent:
    """The autopilot link changed state at loop time ``t`` (s)."""

    state: LinkState
    t: float
    system_id: int
    silence_s: float = 0.0


@dataclass
class LinkStats:
    """Counters of the link (all since start)."""

    rx_frames: int = 0
    rx_bytes: int = 0
    tx_frames: int = 0
    tx_bytes: int = 0
    tx_dropped: int = 0  # no peer yet, socket full or disconnected
    bad_data: int = 0  # malformed bytes, bad CRC, bad length
    unknown_msgs: int = 0  # valid frames with an id outside the dialect
    rejected_unsigned: int = 0  # refused because signing is on and they were not (validly) signed
    bad_signature: int = 0
    handler_errors: int = 0  # exceptions in filters / callbacks / command handlers (logged)
    queue_overflows: int = 0  # messages dropped from full subscription queues
    reconnects: int = 0


@dataclass(frozen=True)
class CommandAck:
    """A successful command: the COMMAND_ACK fields plus attempts and round-trip time (s)."""

    command: int
    result: int
    progress: int
    result_param2: int
    attempts: int
    rtt_s: float


_CLOSED = object()


class Subscription:
    """Messages of some types (optionally filtered) in a bounded queue.

    Use ``await sub.get(timeout)``, ``async for msg in sub`` or ``sub.get_nowait()``. When the
    queue is full the oldest message is dropped (``dropped`` counts them) so the reader never
    blocks. Close it (or use it as a context manager) when done.
    """

    def __init__(self, link: MavLink, types: frozenset[str] | None,
                 condition: Callable[[Any], bool] | None, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"subscription maxsize must be >= 1, got {maxsize}")
        self._link = link
        self.types = types
        self.condition = condition
        self.maxsize = maxsize
        self._q: collections.deque[Any] = collections.deque()
        self._waiter: asyncio.Future[None] | None = None
        self.dropped = 0
        self.closed = False

    def _offer(self, msg: Any) -> None:
        if self.closed:
            return
        if self.condition is not None:
            try:
                if not self.condition(msg):
                    return
            except Exception:  # a bad filter must not kill the reader
                self._link.stats.handler_errors += 1
                log.exception("subscription filter raised")
                return
        self._push(msg)

    def _push(self, item: Any) -> None:
        if self.closed:
            return
        if len(self._q) >= self.maxsize:
            self._q.popleft()
            self.dropped += 1
            self._link.stats.queue_overflows += 1
        self._q.append(item)
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def qsize(self) -> int:
        """Messages waiting."""
        return sum(1 for m in self._q if m is not _CLOSED)

    def get_nowait(self) -> Any | None:
        """The oldest waiting message, or None."""
        if self._q and self._q[0] is not _CLOSED:
            return self._q.popleft()
        if self.closed and not self._q:
            raise LinkClosedError("subscription closed")
        return None

    async def get(self, timeout: float | None = None) -> Any:
        """Wait for the next message (at most ``timeout`` s; None = forever).

        Raises :class:`MessageTimeout` or :class:`LinkClosedError`.
        """
        loop = asyncio.get_running_loop()
        deadline = None if timeout is None else loop.time() + timeout
        while True:
            if self._q:
                item = self._q.popleft()
                if item is _CLOSED:
                    self._q.appendleft(item)
                    raise LinkClosedError("subscription closed")
                return item
            if self.closed:
                raise LinkClosedError("subscription closed")
            remaining = None if deadline is None else deadline - loop.time()
            if remaining is not None and remaining <= 0:
                raise MessageTimeout(f"no {self._describe()} within {timeout:.3g} s")
            self._waiter = loop.create_future()
            try:
                await asyncio.wait_for(self._waiter, remaining)
            except TimeoutError:
                raise MessageTimeout(f"no {self._describe()} within {timeout:.3g} s") from None
            finally:
                self._waiter = None

    def _describe(self) -> str:
        return "message" if self.types is None else "/".join(sorted(self.types))

    def __aiter__(self) -> AsyncIterator[Any]:
        return self

    async def __anext__(self) -> Any:
        try:
            return await self.get()
        except LinkClosedError:
            raise StopAsyncIteration from None

    def close(self) -> None:
        """Stop receiving; waiters get :class:`LinkClosedError` once the queue is drained."""
        if self.closed:
            return
        self.closed = True
        self._link._unsubscribe(self)
        self._q.append(_CLOSED)
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# transports: non-blocking fds on the event loop
# --------------------------------------------------------------------------------------------
class _Transport:
    """Byte transport. ``on_data(bytes)`` is called from the loop's reader callback."""

    def __init__(self, link_url: LinkUrl, on_data: Callable[[bytes], None], stats: LinkStats):
        self.url = link_url
        self.on_data = on_data
        self.stats = stats
        self.loop = asyncio.get_running_loop()
        self.closed = False

    async def open(self) -> None:
        raise NotImplementedError

    def write(self, buf: bytes) -> bool:
        raise NotImplementedError

    def confirm_peer(self) -> None:
        """Called for every valid frame received (UDP uses it to learn where to reply)."""

    def close(self) -> None:
        self.closed = True


async def _resolve(loop: asyncio.AbstractEventLoop, host: str, port: int,
                   kind: socket.SocketKind) -> tuple[int, tuple[Any, ...]]:
    try:
        ipaddress.ip_address(host)
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        return fam, ((host, port) if fam == socket.AF_INET else (host, port, 0, 0))
    except ValueError:
        pass
    infos = await loop.getaddrinfo(host, port, type=kind)
    if not infos:
        raise OSError(f"cannot resolve {host!r}")
    fam, _, _, _, addr = infos[0]
    return fam, addr


class _UdpTransport(_Transport):
    """udpin: bind and reply to whoever spoke last; udpout: send to a fixed address."""

    def __init__(self, *a: Any, listen: bool, **kw: Any):
        super().__init__(*a, **kw)
        self.listen = listen
        self.peer: tuple[Any, ...] | None = None
        self._current: tuple[Any, ...] | None = None
        self.sock: socket.socket | None = None

    def confirm_peer(self) -> None:
        """The datagram being parsed held a valid frame: reply to its sender (udpin)."""
        if self.listen and self._current is not None:
            self.peer = self._current

    async def open(self) -> None:
        fam, addr = await _resolve(self.loop, self.url.host, self.url.port, socket.SOCK_DGRAM)
        sock = socket.socket(fam, socket.SOCK_DGRAM)
        sock.setblocking(False)
        try:
            if self.listen:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind(addr)
            else:
                sock.bind(("::", 0) if fam == socket.AF_INET6 else ("0.0.0.0", 0))
                self.peer = addr
        except OSError as exc:
            sock.close()
            raise LinkError(f"{self.url.url}: cannot bind UDP socket: {exc.strerror or exc}"
                            ) from None
        self.sock = sock
        self.loop.add_reader(sock.fileno(), self._readable)

    @property
    def local_address(self) -> tuple[Any, ...]:
        assert self.sock is not None
        return self.sock.getsockname()

    def _readable(self) -> None:
        assert self.sock is not None
        for _ in range(256):  # bounded so one flood cannot starve the loop
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ECONNREFUSED after an ICMP error: keep listening
                return
            # the reply address is only taken from a datagram that held a valid (and, with
            # signing on, validly signed) frame: an unsigned sender cannot hijack the link
            self._current = addr
            self.on_data(data)
            self._current = None

    def write(self, buf: bytes) -> bool:
        if self.closed or self.sock is None or self.peer is None:
            return False
        try:
            self.sock.sendto(buf, self.peer)
            return True
        except (BlockingIOError, InterruptedError, ConnectionRefusedError, OSError):
            return False

    def close(self) -> None:
        super().close()
        if self.sock is not None:
            with contextlib.suppress(Exception):
                self.loop.remove_reader(self.sock.fileno())
            self.sock.close()


class _StreamTransport(_Transport):
    """A byte stream on a non-blocking fd (TCP socket or serial tty), reconnecting on loss."""

    reconnect_delays = (0.2, 0.5, 1.0, 2.0, 5.0)

    def __init__(self, *a: Any, **kw: Any):
        super().__init__(*a, **kw)
        self.fd: int | None = None
        self._out = bytearray()
        self._writer_on = False
        self._reconnect_task: asyncio.Task[None] | None = None
        self.max_buffer = 64 * 1024  # beyond this the link is stuck: drop rather than grow

    # subclasses: _connect() -> fd; _recv(n) -> bytes; _send(buf) -> int; _disconnect()
    async def _connect(self) -> int:
        raise NotImplementedError

    def _recv(self) -> bytes:
        raise NotImplementedError

    def _send(self, buf: bytes | bytearray) -> int:
        raise NotImplementedError

    def _disconnect(self) -> None:
        raise NotImplementedError

    async def open(self) -> None:
        self._attach(await self._connect())

    def _attach(self, fd: int) -> None:
        self.fd = fd
        self.loop.add_reader(fd, self._readable)

    def _detach(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(Exception):
                self.loop.remove_reader(self.fd)
            if self._writer_on:
                with contextlib.suppress(Exception):
                    self.loop.remove_writer(self.fd)
                self._writer_on = False
            with contextlib.suppress(Exception):
                self._disconnect()
        self.fd = None
        self._out.clear()

    def _lost(self, why: str) -> None:
        log.warning("%s: connection lost (%s); reconnecting", self.url.url, why)
        self._detach()
        if not self.closed and (self._reconnect_task is None or self._reconnect_task.done()):
            self._reconnect_task = self.loop.create_task(self._reconnect())

    async def _reconnect(self) -> None:
        i = 0
        while not self.closed:
            await asyncio.sleep(self.reconnect_delays[min(i, len(self.reconnect_delays) - 1)])
            i += 1
            try:
                fd = await self._connect()
            except (OSError, LinkError):
                continue
            if self.closed:
                self._disconnect()
                return
            self.stats.reconnects += 1
            self._attach(fd)
            return

    def _readable(self) -> None:
        for _ in range(64):
            try:
                data = self._recv()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._lost(exc.strerror or str(exc))
                return
            if not data:
                self._lost("end of stream")
                return
            self.on_data(data)

    def write(self, buf: bytes) -> bool:
        if self.closed or self.fd is None:
            return False
        if self._out:
            if len(self._out) + len(buf) > self.max_buffer:
                return False
            self._out += buf
            return True
        try:
            n = self._send(buf)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError as exc:
            self._lost(exc.strerror or str(exc))
            return False
        if n < len(buf):
            self._out += buf[n:]
            self.loop.add_writer(self.fd, self._writable)
            self._writer_on = True
        return True

    def _writable(self) -> None:
        try:
            n = self._send(self._out)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._lost(exc.strerror or str(exc))
            return
        del self._out[:n]
        if not self._out and self.fd is not None:
            self.loop.remove_writer(self.fd)
            self._writer_on = False

    def close(self) -> None:
        super().close()
        if self._reconnect_task is not None:
            self._reconnect_task.cancel()
        self._detach()


class _TcpClientTransport(_StreamTransport):
    sock: socket.socket | None = None

    async def _connect(self) -> int:
        fam, addr = await _resolve(self.loop, self.url.host, self.url.port, socket.SOCK_STREAM)
        sock = socket.socket(fam, socket.SOCK_STREAM)
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            await asyncio.wait_for(self.loop.sock_connect(sock, addr), 5.0)
        except (OSError, TimeoutError) as exc:
            sock.close()
            raise LinkError(f"{self.url.url}: cannot connect: {exc}") from None
        self.sock = sock
        return sock.fileno()

    def _recv(self) -> bytes:
        assert self.sock is not None
        return self.sock.recv(65536)

    def _send(self, buf: bytes | bytearray) -> int:
        assert self.sock is not None
        return self.sock.send(buf)

    def _disconnect(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class _TcpServerTransport(_StreamTransport):
    """tcpin: listen and talk to the most recent client."""

    def __init__(self, *a: Any, **kw: Any):
        super().__init__(*a, **kw)
        self.server: socket.socket | None = None
        self.sock: socket.socket | None = None

    async def open(self) -> None:
        fam, addr = await _resolve(self.loop, self.url.host, self.url.port, socket.SOCK_STREAM)
        srv = socket.socket(fam, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            srv.bind(addr)
        except OSError as exc:
            srv.close()
            raise LinkError(f"{self.url.url}: cannot listen: {exc.strerror or exc}") from None
        srv.listen(4)
        srv.setblocking(False)
        self.server = srv
        self.loop.add_reader(srv.fileno(), self._accept)

    def _accept(self) -> None:
        assert self.server is not None
        try:
            sock, _ = self.server.accept()
        except (BlockingIOError, InterruptedError):
            return
        sock.setblocking(False)
        self._detach()  # one client at a time: the newest wins
        self.sock = sock
        self._attach(sock.fileno())

    def _lost(self, why: str) -> None:  # wait for the next client instead of reconnecting
        self._detach()

    _recv = _TcpClientTransport._recv
    _send = _TcpClientTransport._send
    _disconnect = _TcpClientTransport._disconnect

    def close(self) -> None:
        super().close()
        if self.server is not None:
            with contextlib.suppress(Exception):
                self.loop.remove_reader(self.server.fileno())
            self.server.close()


class _SerialTransport(_StreamTransport):
    """A serial port in raw 8N1 mode at the URL's baud rate, read through the event loop."""

    async def _connect(self) -> int:
        try:
            fd = os.open(self.url.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise LinkError(f"{self.url.url}: cannot open {self.url.device}: "
                            f"{exc.strerror or exc}") from None
        try:
            _configure_serial(fd, self.url.baud)
        except (termios.error, OSError) as exc:
            os.close(fd)
            raise LinkError(f"{self.url.url}: {self.url.device} is not a serial port ({exc})"
                            ) from None
        return fd

    def _recv(self) -> bytes:
        assert self.fd is not None
        try:
            return os.read(self.fd, 4096)
        except OSError as exc:
            if exc.errno == errno.EAGAIN:
                raise BlockingIOError from None
            raise

    def _send(self, buf: bytes | bytearray) -> int:
        assert self.fd is not None
        return os.write(self.fd, buf)

    def _disconnect(self) -> None:
        if self.fd is not None:
            os.close(self.fd)


def _configure_serial(fd: int, baud: int) -> None:
    """Raw 8N1, no flow control, non-blocking reads (what cfmakeraw does), at ``baud``."""
    iflag, oflag, cflag, lflag, _, _, cc = termios.tcgetattr(fd)
    iflag &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
               | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF | termios.IXANY)
    oflag &= ~termios.OPOST
    lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
    cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
    cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
    cc[termios.VMIN] = 0
    cc[termios.VTIME] = 0
    speed = _SERIAL_BAUDS[baud]
    termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])


# --------------------------------------------------------------------------------------------
# the link
# --------------------------------------------------------------------------------------------
@dataclass
class _AutopilotSeen:
    system_id: int
    component_id: int
    last_heartbeat: Any = None
    last_t: float = -math.inf
    heartbeats: int = 0


CommandHandler = Callable[[Any], "int | Awaitable[int]"]


class MavLink:
    """An asyncio MAVLink 2 connection as component ``component_id`` of ``system_id``.

    Create with ``await MavLink.connect(url, ...)`` (or construct and ``await start()``); close
    with ``await link.close()`` or ``async with``. Parameters (SI units):

    * ``system_id`` / ``component_id``: our ids (companion = same system as the autopilot, 191).
    * ``target_system``: the autopilot's system id; None = the first autopilot heartbeat seen.
      ``target_component``: the autopilot component (1).
    * ``heartbeat_rate_hz``: our HEARTBEAT rate (1 Hz). ``heartbeat_timeout_s``: silence of the
      autopilot after which the link is lost (3 s, as MAVSDK).
    * ``command_timeout_s`` / ``command_retries``: per-attempt ack timeout and re-sends.
    * ``tlog``: path of the .tlog to append every frame to (None = no log).
    * ``signing_key``: 32-byte secret (bytes) or key file path; None = signing off.
      ``signing_link_id``: our signing link id. ``unsigned_policy``: "reject" (drop all unsigned
      except ``unsigned_allowed``) or "commands" (drop only unsigned commanding messages).
    """

    def __init__(self, url: str | LinkUrl, *, system_id: int = 1,
                 component_id: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER,
                 target_system: int | None = None,
                 target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
                 heartbeat_rate_hz: float = 1.0, heartbeat_timeout_s: float = 3.0,
                 command_timeout_s: float = 1.0, command_retries: int = 3,
                 tlog: str | os.PathLike[str] | None = None,
                 signing_key: bytes | str | os.PathLike[str] | None = None,
                 signing_link_id: int = 0, unsigned_policy: str = "reject",
                 unsigned_allowed: Iterable[str] = DEFAULT_UNSIGNED_ALLOWED,
                 mav_type: int = mavlink2.MAV_TYPE_ONBOARD_CONTROLLER):
        self.url = url if isinstance(url, LinkUrl) else parse_url(url)
        for name, val, lo, hi in (("system_id", system_id, 1, 255),
                                  ("component_id", component_id, 1, 255),
                                  ("target_component", target_component, 1, 255),
                                  ("signing_link_id", signing_link_id, 0, 255)):
            if not lo <= int(val) <= hi:
                raise LinkError(f"link option {name} = {val}: must be in {lo}..{hi}")
        if target_system is not None and not 1 <= target_system <= 255:
            raise LinkError(f"link option target_system = {target_system}: must be in 1..255")
        if heartbeat_rate_hz <= 0 or heartbeat_timeout_s <= 0 or command_timeout_s <= 0:
            raise LinkError("link options heartbeat_rate_hz, heartbeat_timeout_s and "
                            "command_timeout_s must be > 0")
        if command_retries < 0:
            raise LinkError(f"link option command_retries = {command_retries}: must be >= 0")
        if unsigned_policy not in ("reject", "commands"):
            raise LinkError(f"link option unsigned_policy = {unsigned_policy!r}: use 'reject' "
                            "or 'commands'")
        self.system_id = int(system_id)
        self.component_id = int(component_id)
        self.target_component = int(target_component)
        self._fixed_target_system = target_system
        self.heartbeat_rate_hz = float(heartbeat_rate_hz)
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        self.command_timeout_s = float(command_timeout_s)
        self.command_retries = int(command_retries)
        self.mav_type = int(mav_type)
        #: our HEARTBEAT system_status (MAV_STATE); the service may raise it to CRITICAL etc.
        self.system_status = mavlink2.MAV_STATE_ACTIVE
        self.stats = LinkStats()
        self._tlog_path = tlog
        self.tlog: TlogWriter | None = None
        if isinstance(signing_key, bytes | bytearray):
            if len(signing_key) != 32:
                raise SigningKeyError(f"signing key must be 32 bytes, got {len(signing_key)}")
            self._signing_key: bytes | None = bytes(signing_key)
        elif signing_key is not None:
            self._signing_key = load_signing_key(signing_key)
        else:
            self._signing_key = None
        self._signing_link_id = int(signing_link_id)
        self._unsigned_policy = unsigned_policy
        self._unsigned_allowed = frozenset(unsigned_allowed)

        self.mav = mavlink2.MAVLink(_LinkWriter(self), srcSystem=self.system_id,
                                    srcComponent=self.component_id)
        self.mav.robust_parsing = True
        self._transport: _Transport | None = None
        self._sinks: dict[str | None, list[Subscription]] = collections.defaultdict(list)
        self._link_callbacks: list[Callable[[LinkEvent], Any]] = []
        self._link_subs: list[Subscription] = []
        self._command_handlers: dict[int, CommandHandler] = {}
        self._message_producers: dict[int, Callable[[], Any]] = {}
        self._cmd_locks: dict[tuple[int, int, int], asyncio.Lock] = {}
        self._tasks: list[asyncio.Task[Any]] = []
        self._bg: set[asyncio.Task[Any]] = set()
        #: last message of each type (like mavutil's ``messages``), for rare messages
        self.messages: dict[str, Any] = {}
        self.autopilot: _AutopilotSeen | None = None
        self.connected = asyncio.Event()
        self.link_lost = asyncio.Event()
        self._ever_connected = False
        self._started = False
        self._closed = False
        self._t0 = 0.0
        self._epoch0 = 0.0
        self.register_command_handler(mavlink2.MAV_CMD_REQUEST_MESSAGE, self._on_request_message)
        self.register_message_producer(mavlink2.MAVLINK_MSG_ID_HEARTBEAT, self._heartbeat_msg)

    # ---- lifecycle ---------------------------------------------------------------------
    @classmethod
    async def connect(cls, url: str | LinkUrl, *, wait_heartbeat_s: float | None = None,
                      **kwargs: Any) -> MavLink:
        """Open the link and start its tasks; with ``wait_heartbeat_s`` also wait (s) for the
        first autopilot heartbeat (raises :class:`MessageTimeout`)."""
        link = cls(url, **kwargs)
        await link.start()
        if wait_heartbeat_s is not None:
            try:
                await link.wait_connected(wait_heartbeat_s)
            except BaseException:
                await link.close()
                raise
        return link

    async def start(self) -> None:
        """Open the transport, the tlog and start the heartbeat and watchdog tasks."""
        if self._started:
            return
        loop = asyncio.get_running_loop()
        self._t0 = loop.time()
        # wall-clock anchor for the .tlog and signing timestamps (both defined as wall time);
        # from here on both advance with the loop clock, so virtual-time logs stay consistent.
        self._epoch0 = time.time()
        if self._signing_key is not None:
            s = self.mav.signing
            s.secret_key = self._signing_key
            s.link_id = self._signing_link_id
            s.sign_outgoing = True
            s.timestamp = int((self._epoch0 - _SIGNING_EPOCH) * 1e5)
            s.allow_unsigned_callback = self._allow_unsigned
        kind = self.url.scheme
        args = (self.url, self._on_bytes, self.stats)
        transport: _Transport
        if kind == "udpin":
            transport = _UdpTransport(self.url, self._on_datagram, self.stats, listen=True)
        elif kind == "udpout":
            transport = _UdpTransport(self.url, self._on_datagram, self.stats, listen=False)
        elif kind == "tcp":
            transport = _TcpClientTransport(*args)
        elif kind == "tcpin":
            transport = _TcpServerTransport(*args)
        else:
            transport = _SerialTransport(*args)
        await transport.open()
        self._transport = transport
        if self._tlog_path is not None:
            self.tlog = TlogWriter(self._tlog_path, self.wall_time)
        self._started = True
        self._tasks = [loop.create_task(self._heartbeat_loop(), name="mavlink-heartbeat"),
                       loop.create_task(self._watchdog_loop(), name="mavlink-watchdog")]

    async def close(self) -> None:
        """Stop the tasks, close subscriptions, the transport and the tlog."""
        if self._closed:
            return
        self._closed = True
        tasks = self._tasks + list(self._bg)
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        for subs in list(self._sinks.values()):
            for s in list(subs):
                s.close()
        for s in list(self._link_subs):
            s.close()
        if self._transport is not None:
            self._transport.close()
        if self.tlog is not None:
            self.tlog.close()

    async def __aenter__(self) -> MavLink:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def local_address(self) -> tuple[Any, ...] | None:
        """Local address of a UDP socket or TCP server (useful with port 0 in tests)."""
        t = self._transport
        if isinstance(t, _UdpTransport):
            return t.local_address
        if isinstance(t, _TcpServerTransport) and t.server is not None:
            return t.server.getsockname()
        return None

    def time(self) -> float:
        """Seconds since the link started, on the loop clock."""
        return asyncio.get_running_loop().time() - self._t0

    def wall_time(self) -> float:
        """Wall-clock-like time (s since the epoch): start-up anchor + loop time elapsed."""
        return self._epoch0 + (asyncio.get_running_loop().time() - self._t0)

    def boot_ms(self) -> int:
        """Milliseconds since the link started (for time_boot_ms fields), wrapped to uint32."""
        return int(self.time() * 1000) & 0xFFFFFFFF

    # ---- sending -----------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """Send a pymavlink message (signed if signing is on) and log it to the tlog.

        Build messages with ``link.mav.<name>_encode(...)``. Never blocks; a frame that cannot
        be sent now (no peer yet, socket full) is counted in ``stats.tx_dropped``.
        """
        if self._closed:
            raise LinkClosedError(f"{self.url.url}: link closed")
        if not self._started:
            raise LinkError(f"{self.url.url}: link not started (use await MavLink.connect())")
        self.mav.send(msg)

    def _write_frame(self, buf: bytes) -> None:
        ok = self._transport is not None and self._transport.write(buf)
        if ok:
            self.stats.tx_frames += 1
            self.stats.tx_bytes += len(buf)
        else:
            self.stats.tx_dropped += 1
        if self.tlog is not None:
            self.tlog.write(buf)

    # ---- receiving ---------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        self.stats.rx_bytes += len(data)
        chunk: bytes = data
        while True:
            before = self.mav.buf_index
            try:
                msg = self.mav.parse_char(chunk)
            except Exception:
                # robust parsing turns MAVErrors into BAD_DATA; anything else (a payload that
                # trips the unpacker) is counted, and the parser goes on after that frame
                self.stats.bad_data += 1
                chunk = b""
                if self.mav.buf_len() == 0:
                    return
                if self.mav.buf_index == before:
                    self.mav.buf_index += 1  # no progress: skip a byte to resynchronise
                    self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
                continue
            chunk = b""
            if msg is None:  # the parser needs more bytes
                return
            self._on_message(msg)

    def _on_datagram(self, data: bytes) -> None:
        # MAVLink frames never span UDP datagrams: bytes left over at the end of one are a
        # broken frame, and keeping them would swallow the first frame of the next datagram
        self._on_bytes(data)
        if self.mav.buf_len() > 0:
            self.stats.bad_data += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def _allow_unsigned(self, mav: Any, msg_id: int) -> bool:
        cls = mavlink2.mavlink_map.get(msg_id)
        name = cls.msgname if cls is not None else None
        if name in self._unsigned_allowed:
            return True
        if self._unsigned_policy == "commands":
            return name is not None and name not in COMMANDING_MESSAGES
        return False

    def _on_message(self, msg: Any) -> None:
        mtype = msg.get_type()
        self.stats.bad_signature = self.mav.signing.badsig_count
        if mtype == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "signature" in reason.lower():
                self.stats.rejected_unsigned += 1
            else:
                self.stats.bad_data += 1
            return
        self.stats.rx_frames += 1
        if self._transport is not None:
            self._transport.confirm_peer()
        if self.tlog is not None:
            with contextlib.suppress(Exception):
                self.tlog.write(msg.get_msgbuf())
        if mtype == "UNKNOWN" or mtype.startswith("UNKNOWN_"):
            self.stats.unknown_msgs += 1
            return
        self.messages[mtype] = msg
        try:
            if mtype == "HEARTBEAT":
                self._on_heartbeat(msg)
            elif mtype in ("COMMAND_LONG", "COMMAND_INT"):
                self._on_command(msg)
        except Exception:
            self.stats.handler_errors += 1
            log.exception("handling %s", mtype)
        for key in (mtype, None):
            subs = self._sinks.get(key)
            if subs:
                for s in list(subs):
                    s._offer(msg)

    def _is_autopilot_heartbeat(self, msg: Any) -> bool:
        if msg.get_srcComponent() != self.target_component:
            return False
        if self._fixed_target_system is not None:
            return msg.get_srcSystem() == self._fixed_target_system
        if self.autopilot is not None:
            return msg.get_srcSystem() == self.autopilot.system_id
        return (msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
                and msg.type != mavlink2.MAV_TYPE_GCS)

    def _on_heartbeat(self, msg: Any) -> None:
        if not self._is_autopilot_heartbeat(msg):
            return
        now = asyncio.get_running_loop().time()
        if self.autopilot is None:
            self.autopilot = _AutopilotSeen(msg.get_srcSystem(), msg.get_srcComponent())
        ap = self.autopilot
        silence = now - ap.last_t
        ap.last_heartbeat = msg
        ap.last_t = now
        ap.heartbeats += 1
        if not self._ever_connected:
            self._ever_connected = True
            self.connected.set()
            self._emit(LinkEvent(LinkState.CONNECTED, now, ap.system_id))
        elif self.link_lost.is_set():
            self.link_lost.clear()
            self.connected.set()
            self._emit(LinkEvent(LinkState.REGAINED, now, ap.system_id, silence))

    # ---- link state --------------------------------------------------------------------
    @property
    def target_system(self) -> int | None:
        """The autopilot's system id (configured, or learnt from its first heartbeat)."""
        if self._fixed_target_system is not None:
            return self._fixed_target_system
        return self.autopilot.system_id if self.autopilot is not None else None

    @property
    def is_connected(self) -> bool:
        """An autopilot heartbeat was seen and the link is not lost."""
        return self.connected.is_set()

    async def wait_connected(self, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until the autopilot's heartbeat is seen (again)."""
        try:
            await asyncio.wait_for(self.connected.wait(), timeout)
        except TimeoutError:
            raise MessageTimeout(f"{self.url.url}: no autopilot HEARTBEAT within {timeout:.3g} s"
                                 ) from None

    def on_link_change(self, callback: Callable[[LinkEvent], Any]) -> None:
        """Call ``callback(event)`` on connected / lost / regained (sync or async callable)."""
        self._link_callbacks.append(callback)

    def subscribe_link_events(self, maxsize: int = 16) -> Subscription:
        """A queue of :class:`LinkEvent` (connected, lost, regained)."""
        sub = Subscription(self, None, None, maxsize)
        self._link_subs.append(sub)
        return sub

    def _emit(self, ev: LinkEvent) -> None:
        log.info("autopilot link %s (system %d)", ev.state.value, ev.system_id)
        for s in list(self._link_subs):
            s._push(ev)
        for cb in list(self._link_callbacks):
            try:
                r = cb(ev)
                if inspect.isawaitable(r):
                    self._spawn(r)
            except Exception:
                self.stats.handler_errors += 1
                log.exception("link callback raised")

    def _spawn(self, aw: Awaitable[Any]) -> None:
        async def run() -> None:
            try:
                await aw
            except asyncio.CancelledError:
                raise
            except Exception:
                self.stats.handler_errors += 1
                log.exception("link background task raised")

        t = asyncio.get_running_loop().create_task(run())
        self._bg.add(t)
        t.add_done_callback(self._bg.discard)

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.heartbeat_rate_hz
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while True:
            with contextlib.suppress(LinkError):
                self.send(self._heartbeat_msg())
            if self.tlog is not None:
                self.tlog.flush()
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))

    def _heartbeat_msg(self) -> Any:
        return self.mav.heartbeat_encode(self.mav_type, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                         self.system_status)

    async def _watchdog_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            ap = self.autopilot
            now = loop.time()
            if ap is None or self.link_lost.is_set():
                # nothing to time out yet; re-check at a fraction of the timeout
                await asyncio.sleep(self.heartbeat_timeout_s / 4)
                continue
            silence = now - ap.last_t
            if silence >= self.heartbeat_timeout_s:
                self.connected.clear()
                self.link_lost.set()
                self._emit(LinkEvent(LinkState.LOST, now, ap.system_id, silence))
                continue
            await asyncio.sleep(self.heartbeat_timeout_s - silence + 1e-3)

    # ---- subscriptions -----------------------------------------------------------------
    def subscribe(self, types: str | Iterable[str] | None = None,
                  condition: Callable[[Any], bool] | None = None, *, maxsize: int = 64,
                  src_system: int | None = None, src_component: int | None = None
                  ) -> Subscription:
        """Subscribe to messages by type name (``"ATTITUDE"``, or several; None = all).

        ``condition(msg) -> bool`` filters; ``src_system``/``src_component`` select the
        sender. Returns a bounded :class:`Subscription` (async iterator). Subscribe *before*
        the action whose reply you await.
        """
        tset = None if types is None else frozenset([types] if isinstance(types, str) else types)
        if tset is not None:
            unknown = [t for t in tset if t not in _MSG_NAMES]
            if unknown:
                raise LinkError(f"unknown MAVLink message type(s) {sorted(unknown)}")
        cond = condition
        if src_system is not None or src_component is not None:
            def cond(m: Any, _c: Callable[[Any], bool] | None = condition) -> bool:
                if src_system is not None and m.get_srcSystem() != src_system:
                    return False
                if src_component is not None and m.get_srcComponent() != src_component:
                    return False
                return _c is None or _c(m)
        sub = Subscription(self, tset, cond, maxsize)
        for key in (tset if tset is not None else (None,)):
            self._sinks[key].append(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        if sub in self._link_subs:
            self._link_subs.remove(sub)
            return
        for key in (sub.types if sub.types is not None else (None,)):
            lst = self._sinks.get(key)
            if lst and sub in lst:
                lst.remove(sub)

    async def recv_match(self, types: str | Iterable[str], timeout: float,
                         condition: Callable[[Any], bool] | None = None, *,
                         src_system: int | None = None, src_component: int | None = None) -> Any:
        """Wait (at most ``timeout`` s) for the next message of ``types`` matching ``condition``.

        Raises :class:`MessageTimeout`. Only messages arriving after the call are considered;
        for rare messages that may already have arrived see :attr:`messages`.
        """
        with self.subscribe(types, condition, maxsize=1, src_system=src_system,
                            src_component=src_component) as sub:
            return await sub.get(timeout)

    # ---- commands ----------------------------------------------------------------------
    def _targets(self, target_system: int | None, target_component: int | None
                 ) -> tuple[int, int]:
        tsys = target_system if target_system is not None else self.target_system
        if tsys is None:
            raise NotConnectedError(f"{self.url.url}: no autopilot heartbeat yet, so no target "
                                    "system for the command")
        return tsys, (target_component if target_component is not None
                      else self.target_component)

    async def command_long(self, command: int, params: Sequence[float | None] = (), *,
                           target_system: int | None = None,
                           target_component: int | None = None, timeout: float | None = None,
                           retries: int | None = None, in_progress_timeout: float = 30.0,
                           progress: Callable[[int], Any] | None = None) -> CommandAck:
        """Send COMMAND_LONG and wait for its COMMAND_ACK.

        ``params``: up to 7 values; missing or None entries are sent as NaN (unused). Each
        attempt waits ``timeout`` s (default ``command_timeout_s``); re-sends ``retries`` times
        with ``confirmation`` incremented. MAV_RESULT_IN_PROGRESS extends the wait by
        ``in_progress_timeout`` s and calls ``progress(percent)``. Returns :class:`CommandAck`;
        raises a :class:`CommandError` subclass.
        """
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
        p = [math.nan if v is None else float(v) for v in params]
        p += [math.nan] * (7 - len(p))
        tsys, tcomp = self._targets(target_system, target_component)

        def make(confirmation: int) -> Any:
            return self.mav.command_long_encode(tsys, tcomp, command, confirmation, *p)

        return await self._run_command(command, tsys, tcomp, make, timeout, retries,
                                       in_progress_timeout, progress)

    async def command_int(self, command: int, params: Sequence[float | None] = (),
                          x: int | None = None, y: int | None = None, z: float | None = None,
                          *, frame: int = mavlink2.MAV_FRAME_GLOBAL,
                          target_system: int | None = None, target_component: int | None = None,
                          timeout: float | None = None, retries: int | None = None,
                          in_progress_timeout: float = 30.0,
                          progress: Callable[[int], Any] | None = None) -> CommandAck:
        """Send COMMAND_INT (params 1-4 floats, ``x``/``y`` int32 e.g. lat/lon deg*1e7, ``z``
        float e.g. altitude m in ``frame``) and wait for its COMMAND_ACK.

        Unused float params are NaN, unused x/y INT32_MAX. Retries: COMMAND_INT has no
        ``confirmation`` field, so the same message is re-sent. Otherwise as
        :meth:`command_long`.
        """
        if len(params) > 4:
            raise ValueError(f"COMMAND_INT takes at most 4 float params, got {len(params)}")
        p = [math.nan if v is None else float(v) for v in params]
        p += [math.nan] * (4 - len(p))
        xi = INT32_UNUSED if x is None else int(x)
        yi = INT32_UNUSED if y is None else int(y)
        zf = math.nan if z is None else float(z)
        tsys, tcomp = self._targets(target_system, target_component)

        def make(confirmation: int) -> Any:
            return self.mav.command_int_encode(tsys, tcomp, frame, command, 0, 0, *p, xi, yi, zf)

        return await self._run_command(command, tsys, tcomp, make, timeout, retries,
                                       in_progress_timeout, progress)

    async def _run_command(self, command: int, tsys: int, tcomp: int,
                           make: Callable[[int], Any], timeout: float | None,
                           retries: int | None, in_progress_timeout: float,
                           progress: Callable[[int], Any] | None) -> CommandAck:
        timeout = self.command_timeout_s if timeout is None else float(timeout)
        retries = self.command_retries if retries is None else int(retries)
        loop = asyncio.get_running_loop()
        # acks are matched by command id only, so one command of a kind in flight per target
        lock = self._cmd_locks.setdefault((tsys, tcomp, command), asyncio.Lock())
        me_sys, me_comp = self.system_id, self.component_id

        def is_ours(m: Any) -> bool:
            return (m.command == command and m.get_srcSystem() == tsys
                    and m.get_srcComponent() == tcomp
                    and getattr(m, "target_system", 0) in (0, me_sys)
                    and getattr(m, "target_component", 0) in (0, me_comp))

        async with lock:
            with self.subscribe("COMMAND_ACK", is_ours, maxsize=8) as sub:
                attempts = 0
                t_first = loop.time()
                in_progress = False
                while attempts <= retries and not in_progress:
                    attempts += 1
                    self.send(make(attempts - 1))
                    deadline = loop.time() + timeout
                    while True:
                        try:
                            ack = await sub.get(timeout=max(0.0, deadline - loop.time()))
                        except MessageTimeout:
                            break
                        if ack.result == mavlink2.MAV_RESULT_IN_PROGRESS:
                            in_progress = True
                            deadline = loop.time() + in_progress_timeout
                            if progress is not None:
                                try:
                                    progress(int(ack.progress))
                                except Exception:
                                    self.stats.handler_errors += 1
                            continue
                        rp2 = int(getattr(ack, "result_param2", 0))
                        if ack.result == mavlink2.MAV_RESULT_ACCEPTED:
                            return CommandAck(command, ack.result, int(ack.progress), rp2,
                                              attempts, loop.time() - t_first)
                        err = _RESULT_ERRORS.get(ack.result, CommandFailed)
                        raise err(command, int(ack.result), attempts, result_param2=rp2)
                why = ("IN_PROGRESS without a final result" if in_progress
                       else f"no COMMAND_ACK within {timeout:.3g} s per attempt")
                raise CommandTimeout(command, None, attempts, why)

    # ---- commands to us ----------------------------------------------------------------
    def register_command_handler(self, command: int, handler: CommandHandler) -> None:
        """Handle MAV_CMD ``command`` sent to this component: ``handler(msg) -> MAV_RESULT``
        (sync or async). The link sends the COMMAND_ACK; unhandled commands addressed to us
        get MAV_RESULT_UNSUPPORTED."""
        self._command_handlers[int(command)] = handler

    def register_message_producer(self, msg_id: int, producer: Callable[[], Any]) -> None:
        """Let MAV_CMD_REQUEST_MESSAGE(``msg_id``) be answered with ``producer()``."""
        self._message_producers[int(msg_id)] = producer

    def _on_command(self, msg: Any) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        if msg.target_component not in (0, self.component_id):
            return
        handler = self._command_handlers.get(msg.command)
        if handler is None:
            if msg.target_component == self.component_id:
                self._ack(msg, mavlink2.MAV_RESULT_UNSUPPORTED)
            return
        result = handler(msg)
        if inspect.isawaitable(result):
            async def finish(aw: Awaitable[int] = result) -> None:
                self._ack(msg, int(await aw))
            self._spawn(finish())
        else:
            self._ack(msg, int(result))

    def _ack(self, msg: Any, result: int) -> None:
        ack = self.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(),
                                          msg.get_srcComponent())
        with contextlib.suppress(LinkError):
            self.send(ack)

    def _on_request_message(self, msg: Any) -> int:
        p1 = msg.param1
        if isinstance(p1, float) and math.isnan(p1):
            return mavlink2.MAV_RESULT_DENIED
        producer = self._message_producers.get(int(p1))
        if producer is None:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        reply = producer()
        # acknowledged first, then the message, as the command protocol describes
        loop = asyncio.get_running_loop()
        loop.call_soon(lambda: self._send_quiet(reply))
        return mavlink2.MAV_RESULT_ACCEPTED

    def _send_quiet(self, msg: Any) -> None:
        with contextlib.suppress(LinkError):
            self.send(msg)


class _LinkWriter:
    """The ``file`` pymavlink's MAVLink object writes packed frames to."""

    def __init__(self, link: MavLink):
        self._link = link

    def write(self, buf: bytes) -> None:
        self._link._write_frame(buf)


_MSG_NAMES = frozenset(cls.msgname for cls in mavlink2.mavlink_map.values())
