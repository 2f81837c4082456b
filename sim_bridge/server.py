"""Run the simulated vehicle (world + autopilot) on the current asyncio loop behind MAVLink
endpoints that real clients connect to.

Endpoint URLs (pymavlink's grammar; ``://`` after the scheme is accepted too):

- ``udpout:HOST:PORT``: the vehicle sends to a client listening on HOST:PORT (as SITL's
  ``--out``; QGroundControl and MAVProxy listen on 14550, MAVSDK's ``udpin://0.0.0.0:14540``).
  Replies come back to the vehicle's ephemeral port.
- ``udpin:HOST:PORT`` (or ``udp:``): the vehicle binds HOST:PORT; every client that sends to it
  (pymavlink ``udpout:``, MAVSDK ``udpout://``) gets its own link.
- ``tcpin:HOST:PORT`` (or ``tcp:``): TCP server; one link per accepted connection (SITL's 5760).

Each client has its own link (parser, sequence numbers, message intervals), so one client asking
for 50 Hz attitude does not flood another, and two clients never share a port. PORT 0 picks a free
port; :attr:`Endpoint.address` tells which.

With more than one client the vehicle also routes between them as ArduPilot does (its MAVLink
routing, ``GCS_MAVLink/MAVLink_routing``): a frame with a target goes to the links where that
system / component was heard, one without a target (heartbeat, STATUSTEXT) or for target system
0 to every other link, a frame for the autopilot alone to none; frames are forwarded as
received (signatures intact). So a ground station on one endpoint commands the companion on
another (its component 191), as through a real autopilot's serial ports.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

from sim_bridge.autopilot import Channel, LinkStats, SimAutopilot

__all__ = [
    "DEFAULT_ENDPOINTS",
    "Endpoint",
    "SimHandle",
    "parse_endpoint",
    "start_sim",
]

log = logging.getLogger(__name__)

DEFAULT_ENDPOINTS = ("udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760")

_KINDS = {"udpout": "udpout", "udpin": "udpin", "udp": "udpin", "tcpin": "tcpin",
          "tcp": "tcpin"}
_MAX_TCP_BUFFER = 1 << 20   # bytes queued for a client that stopped reading: drop beyond this


def parse_endpoint(url: str) -> tuple[str, str, int]:
    """``"udpout:127.0.0.1:14550"`` -> ("udpout", "127.0.0.1", 14550). Raises ValueError naming
    the URL and what is wrong with it."""
    text = url.strip()
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise ValueError(f"endpoint {url!r}: expected KIND:HOST:PORT (udpout, udpin, tcpin)")
    rest = rest[2:] if rest.startswith("//") else rest
    kind = _KINDS.get(scheme.lower())
    if kind is None:
        raise ValueError(f"endpoint {url!r}: unknown kind {scheme!r} (udpout, udpin, udp, "
                         "tcpin, tcp)")
    host, sep, port_s = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"endpoint {url!r}: expected KIND:HOST:PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"endpoint {url!r}: port {port_s!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"endpoint {url!r}: port {port} out of range 0..65535")
    if kind == "udpout" and port == 0:
        raise ValueError(f"endpoint {url!r}: udpout needs the client's port")
    return kind, host, port


@dataclass
class Endpoint:
    """One open endpoint: ``url`` as given, ``kind``, ``address`` (host, port) actually bound
    (udpin/tcpin) or sent to (udpout)."""

    url: str
    kind: str
    address: tuple[str, int]
    _closers: list[Any] = field(default_factory=list, repr=False)

    def close(self) -> None:
        """Close the sockets of this endpoint."""
        for c in self._closers:
            with contextlib.suppress(Exception):
                c.close()


class _Router:
    """ArduPilot-style forwarding between the vehicle's links (module docstring). Parses only
    while more than one link is open, with a parser per link of its own."""

    def __init__(self, ap: SimAutopilot) -> None:
        self.ap = ap
        self.routes: dict[tuple[int, int], Channel] = {}
        self._parsers: dict[int, Any] = {}
        self.forwarded = 0

    def feed(self, ch: Channel, data: bytes) -> None:
        if len(self.ap.channels) > 1:
            try:
                self._route(ch, data)
            except Exception:  # routing never takes the vehicle down
                log.debug("routing on %s failed", ch.name, exc_info=True)
        self.ap.feed(ch, data)

    def _route(self, ch: Channel, data: bytes) -> None:
        parser = self._parsers.get(id(ch))
        if parser is None:
            parser = _mavlink.MAVLink(None)
            parser.robust_parsing = True
            self._parsers[id(ch)] = parser
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src != (self.ap.sysid, self.ap.compid):
                self.routes[src] = ch
            ts = getattr(msg, "target_system", None)
            tc = getattr(msg, "target_component", None)
            if ts is None or ts == 0:
                outs = [c for c in self.ap.channels if c is not ch]
            elif (ts, tc) == (self.ap.sysid, self.ap.compid):
                outs = []
            else:
                outs = list({id(c): c for (sy, co), c in self.routes.items()
                             if sy == ts and (not tc or co == tc) and c is not ch}.values())
            buf = bytes(msg.get_msgbuf())
            for c in outs:
                if c in self.ap.channels and not c.closed:
                    c.write(buf)
                    self.forwarded += 1
        if ch.datagram:
            parser.buf = bytearray()
            parser.buf_index = 0

    def forget(self, ch: Channel) -> None:
        self._parsers.pop(id(ch), None)
        for k in [k for k, c in self.routes.items() if c is ch]:
            del self.routes[k]


UDP_IDLE_S = 10.0
"""A listening endpoint forgets a sender it has not heard for this long (s): its channel, its
streams and its parser go (issue 13: 3,000 one-datagram senders left 3,000 channels streaming
heartbeats forever). Every MAVLink client sends its HEARTBEAT at 1 Hz, so a live one stays."""

MAX_UDP_PEERS = 64
"""Most senders a listening endpoint keeps at once; a new one beyond it evicts the one heard
least recently."""


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, ap: SimAutopilot, url: str, remote: tuple[str, int] | None,
                 router: _Router) -> None:
        self.ap = ap
        self.router = router
        self.url = url
        self.remote = remote
        self.transport: asyncio.DatagramTransport | None = None
        self.peers: dict[Any, Channel] = {}
        self.heard: dict[Any, float] = {}     # sender -> loop time of its last datagram
        self.expired = 0
        self._sweeper: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        if self.remote is not None:
            # udpout: one link to the client, created at once so heartbeats start flowing
            self.peers[None] = self.ap.add_channel(self._sender(None), name=self.url,
                                                   datagram=True)
        else:
            self._sweeper = asyncio.get_running_loop().call_later(UDP_IDLE_S / 2, self._sweep)

    def _forget(self, key: Any) -> None:
        ch = self.peers.pop(key, None)
        self.heard.pop(key, None)
        if ch is not None:
            self.ap.remove_channel(ch)
            self.router.forget(ch)
            self.expired += 1

    def _sweep(self) -> None:
        loop = asyncio.get_running_loop()
        now = loop.time()
        for key in [k for k, t in self.heard.items() if now - t > UDP_IDLE_S]:
            self._forget(key)
        if self.transport is not None and not self.transport.is_closing():
            self._sweeper = loop.call_later(UDP_IDLE_S / 2, self._sweep)

    def _sender(self, addr: Any) -> Any:
        def send(data: bytes) -> None:
            t = self.transport
            if t is None or t.is_closing():
                return
            if addr is None:
                t.sendto(data)
            else:
                t.sendto(data, addr)
        return send

    def datagram_received(self, data: bytes, addr: Any) -> None:
        key = None if self.remote is not None else addr
        ch = self.peers.get(key)
        if ch is None:
            if key is not None and len(self.peers) >= MAX_UDP_PEERS:
                self._forget(min(self.heard, key=self.heard.__getitem__))
            ch = self.ap.add_channel(self._sender(addr), name=f"{self.url}<-{addr[0]}:{addr[1]}",
                                     datagram=True)
            self.peers[key] = ch
        if key is not None:
            self.heard[key] = asyncio.get_running_loop().time()
        self.router.feed(ch, data)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the client is not listening yet: harmless, keep sending
        log.debug("%s: %s", self.url, exc)

    def connection_lost(self, exc: Exception | None) -> None:
        if self._sweeper is not None:
            self._sweeper.cancel()
        for ch in self.peers.values():
            self.ap.remove_channel(ch)
            self.router.forget(ch)
        self.peers.clear()
        self.heard.clear()


async def _open(ap: SimAutopilot, url: str, router: _Router) -> Endpoint:
    kind, host, port = parse_endpoint(url)
    loop = asyncio.get_running_loop()
    if kind == "udpout":
        transport, _proto = await loop.create_datagram_endpoint(
            lambda: _Udp(ap, url, (host, port), router), remote_addr=(host, port))
        return Endpoint(url, kind, (host, port), [transport])
    if kind == "udpin":
        transport, _proto = await loop.create_datagram_endpoint(
            lambda: _Udp(ap, url, None, router), local_addr=(host, port))
        addr = transport.get_extra_info("sockname")
        return Endpoint(url, kind, (addr[0], addr[1]), [transport])

    async def on_client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = writer.get_extra_info("peername")

        def send(data: bytes) -> None:
            if writer.is_closing():
                return
            if writer.transport.get_write_buffer_size() > _MAX_TCP_BUFFER:
                ap.stats.dropped_tx += 1
                return
            writer.write(data)

        ch = ap.add_channel(send, name=f"{url}<-{peer}", datagram=False)
        try:
            while True:
                data = await reader.read(4096)
                if not data:
                    break
                router.feed(ch, data)
        except (ConnectionError, OSError) as exc:
            log.debug("%s: %s", ch.name, exc)
        finally:
            ap.remove_channel(ch)
            router.forget(ch)
            with contextlib.suppress(Exception):
                writer.close()

    server = await asyncio.start_server(on_client, host, port)
    addr = server.sockets[0].getsockname()
    return Endpoint(url, kind, (addr[0], addr[1]), [server])


@dataclass
class SimHandle:
    """What :func:`start_sim` yields: the running ``world``, its ``autopilot`` and the open
    ``endpoints``."""

    world: Any
    autopilot: SimAutopilot
    endpoints: list[Endpoint]

    @property
    def stats(self) -> LinkStats:
        """The autopilot's link counters (malformed, unknown, dropped ...)."""
        return self.autopilot.stats

    def address(self, index: int = 0) -> tuple[str, int]:
        """(host, port) of endpoint ``index``."""
        return self.endpoints[index].address


def _make_world(airframe: Any, mission: Any, world_kwargs: dict[str, Any]) -> Any:
    from mission.airframe import load_airframe
    from sim_bridge.world import World

    if mission is not None:
        # the mission's airframe, its origin as home, its panels in the world
        return World.from_mission(mission, **world_kwargs)
    af = airframe if airframe is not None and not isinstance(airframe, str) else \
        load_airframe(airframe)
    return World(af, **world_kwargs)


@contextlib.asynccontextmanager
async def start_sim(flavor: str = "arducopter", endpoints: Sequence[str] = DEFAULT_ENDPOINTS,
                    *, world: Any = None, airframe: Any = None, mission: Any = None,
                    params: dict[str, float] | None = None, sysid: int = 1,
                    signing_key: bytes | None = None,
                    **world_kwargs: Any) -> AsyncIterator[SimHandle]:
    """Run a simulated vehicle on the current loop while the ``async with`` body runs.

    ``flavor``: "arducopter" or "px4". ``endpoints``: URLs (module docstring). ``world``: a
    ready world (``sim_bridge.world.World`` or anything with vehicle/sensors/faults/origin and
    an async ``run()``); otherwise one is built from ``mission`` (a ``mission.loader.Mission``:
    its airframe, panels and origin) or ``airframe`` (an Airframe, a preset name or a TOML
    path; default preset), with ``world_kwargs`` passed to ``World``. ``params``: autopilot
    parameter overrides. On exit the world and autopilot tasks are cancelled, sockets closed.
    """
    if world is None:
        world = _make_world(airframe, mission, world_kwargs)
    ap = SimAutopilot(world, flavor, sysid=sysid, params=params, signing_key=signing_key)
    opened: list[Endpoint] = []
    tasks: list[asyncio.Task[Any]] = []
    try:
        # the autopilot first, so its clock is running before any client can talk to it
        tasks.append(asyncio.create_task(ap.run(), name="sim-autopilot"))
        if hasattr(world, "run"):
            tasks.append(asyncio.create_task(world.run(), name="sim-world"))
        router = _Router(ap)
        for url in endpoints:
            opened.append(await _open(ap, url, router))
        await asyncio.sleep(0)
        yield SimHandle(world, ap, opened)
    finally:
        for ep in opened:
            ep.close()
        for t in tasks:
            t.cancel()
        results = await asyncio.gather(*tasks, return_exceptions=True)
        for t, r in zip(tasks, results):
            if isinstance(r, Exception) and not isinstance(r, asyncio.CancelledError):
                log.error("%s ended with %r", t.get_name(), r)
