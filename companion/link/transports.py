"""Byte transports as non-blocking file descriptors on the event loop (``loop.add_reader``):
UDP (listen / send-to), TCP client and server, serial (termios raw 8N1). The reader never
blocks the loop, so the same code runs on the lockstep virtual-time loop of
``sim_bridge.clock``."""

from __future__ import annotations

import asyncio
import contextlib
import errno
import ipaddress
import logging
import os
import socket
import termios
from collections.abc import Callable
from typing import Any

from companion.link.errors import LinkError
from companion.link.events import LinkStats
from companion.link.url import SERIAL_BAUDS, LinkUrl

__all__ = ["Transport", "local_address_of", "open_transport"]

log = logging.getLogger("companion.link")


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

    def offer_peer(self, signed: bool) -> None:
        """A valid frame is being parsed (UDP listening transports may reply to its sender)."""

    def lock_peer(self) -> None:
        """The frame being parsed is the autopilot's (its first heartbeat): UDP listening
        transports reply to its sender from now on and to nobody else."""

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
    """udpin: bind and reply to the autopilot; udpout: send to a fixed address.

    Who may talk to the link (issue 13): udpout takes datagrams from its peer only; udpin
    takes them from anyone until the link locks onto the autopilot (:meth:`lock_peer`, on the
    autopilot's first heartbeat), and from then on from that address only, replying there and
    nowhere else. Before the lock it replies to the first sender (a GCS talking to the
    companion directly), and only a validly signed frame moves that (:meth:`offer_peer`).
    Everything else is dropped and counted (``stats.foreign_datagrams``). udpout
    binds the loopback when its peer is on the loopback (a link to a local router or simulator
    is not reachable from the network at all).
    """

    def __init__(self, *a: Any, listen: bool, **kw: Any):
        super().__init__(*a, **kw)
        self.listen = listen
        self.peer: tuple[Any, ...] | None = None
        self.locked = False
        #: source address of the datagram being parsed (for the link's identity lock)
        self.current: tuple[Any, ...] | None = None
        self.sock: socket.socket | None = None

    def offer_peer(self, signed: bool) -> None:
        """The datagram being parsed held a valid frame. udpin, not locked yet: its sender
        becomes the reply address if there is none yet, or if the frame was validly signed
        (the key authenticates it); an unsigned second sender never takes the traffic."""
        if self.listen and not self.locked and self.current is not None and (
                self.peer is None or signed):
            self.peer = self.current

    def lock_peer(self) -> None:
        """The datagram being parsed is the autopilot's: from now on reply to its sender only
        and drop datagrams from anyone else (udpin; udpout is locked from the start)."""
        if self.listen and not self.locked and self.current is not None:
            self.peer, self.locked = self.current, True
            log.info("%s: locked onto the autopilot at %s", self.url.url, self.peer)

    async def open(self) -> None:
        fam, addr = await _resolve(self.loop, self.url.host, self.url.port, socket.SOCK_DGRAM)
        sock = socket.socket(fam, socket.SOCK_DGRAM)
        sock.setblocking(False)
        try:
            if self.listen:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind(addr)
            else:
                loopback = ipaddress.ip_address(addr[0]).is_loopback
                any_addr = "::" if fam == socket.AF_INET6 else "0.0.0.0"
                local = ("::1" if fam == socket.AF_INET6 else "127.0.0.1") if loopback \
                    else any_addr
                sock.bind((local, 0))
                self.peer, self.locked = addr, True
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
            if self.locked and addr[:2] != self.peer[:2]:   # type: ignore[index]
                # not the autopilot's address: whatever it claims to be, it is not heard
                self.stats.foreign_datagrams += 1
                continue
            self.current = addr
            self.on_data(data)
            self.current = None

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
    speed = SERIAL_BAUDS[baud]
    termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])


async def open_transport(url: LinkUrl, on_bytes: Callable[[bytes], None],
                         on_datagram: Callable[[bytes], None], stats: LinkStats) -> Transport:
    """Open the transport of ``url``'s scheme; UDP hands whole datagrams to ``on_datagram``,
    stream transports hand bytes as they come to ``on_bytes``."""
    kind = url.scheme
    args = (url, on_bytes, stats)
    transport: _Transport
    if kind == "udpin":
        transport = _UdpTransport(url, on_datagram, stats, listen=True)
    elif kind == "udpout":
        transport = _UdpTransport(url, on_datagram, stats, listen=False)
    elif kind == "tcp":
        transport = _TcpClientTransport(*args)
    elif kind == "tcpin":
        transport = _TcpServerTransport(*args)
    else:
        transport = _SerialTransport(*args)
    await transport.open()
    return transport


def local_address_of(t: _Transport) -> tuple[Any, ...] | None:
    """Local address of a UDP socket or TCP server (None for other transports)."""
    if isinstance(t, _UdpTransport):
        return t.local_address
    if isinstance(t, _TcpServerTransport) and t.server is not None:
        return t.server.getsockname()
    return None


Transport = _Transport
