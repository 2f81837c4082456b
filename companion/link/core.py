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
import inspect
import logging
import math
import time
from collections.abc import Awaitable, Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.errors import (
    RESULT_ERRORS,
    CommandFailed,
    CommandTimeout,
    LinkClosedError,
    LinkError,
    MessageTimeout,
    NotConnectedError,
)
from companion.link.events import CommandAck, LinkEvent, LinkState, LinkStats
from companion.link.signing import (
    DEFAULT_UNSIGNED_ALLOWED,
    UnsignedFilter,
    enable_signing,
    signing_key_bytes,
)
from companion.link.subscription import Subscription
from companion.link.tlog import TlogWriter
from companion.link.transports import Transport, local_address_of, open_transport
from companion.link.url import LinkUrl, parse_url

__all__ = ["INT32_UNUSED", "MavLink"]

log = logging.getLogger("companion.link")

#: Value of an unused integer command parameter (COMMAND_INT x / y), per the MAVLink spec.
INT32_UNUSED = 2**31 - 1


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
        self._signing_key = signing_key_bytes(signing_key)
        self._signing_link_id = int(signing_link_id)
        self._unsigned_policy = unsigned_policy
        self._unsigned_allowed = frozenset(unsigned_allowed)
        self._allow_unsigned = UnsignedFilter(unsigned_policy, self._unsigned_allowed)

        self.mav = mavlink2.MAVLink(_LinkWriter(self), srcSystem=self.system_id,
                                    srcComponent=self.component_id)
        self.mav.robust_parsing = True
        self._transport: Transport | None = None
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
            enable_signing(self.mav, self._signing_key, self._signing_link_id, self._epoch0,
                           self._allow_unsigned)
        self._transport = await open_transport(self.url, self._on_bytes, self._on_datagram,
                                               self.stats)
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
        return None if self._transport is None else local_address_of(self._transport)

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
            if self.mav.buf_len() == 0:
                # nothing left: what parse_char(b"") would do (return None after clearing the
                # prefix-error latch) without a call per datagram
                self.mav.have_prefix_error = False
                return

    def _on_datagram(self, data: bytes) -> None:
        # MAVLink frames never span UDP datagrams: bytes left over at the end of one are a
        # broken frame, and keeping them would swallow the first frame of the next datagram
        self._on_bytes(data)
        if self.mav.buf_len() > 0:
            self.stats.bad_data += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2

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
            self._transport.offer_peer(bool(getattr(msg, "_signed", False)))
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
            # the identity the link locks onto: this system/component, at this address
            self.autopilot = _AutopilotSeen(msg.get_srcSystem(), msg.get_srcComponent())
            if self._transport is not None:
                self._transport.lock_peer()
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
                        err = RESULT_ERRORS.get(ack.result, CommandFailed)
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
