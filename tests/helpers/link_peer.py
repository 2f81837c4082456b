"""A real pymavlink peer (mavutil) driven from the asyncio loop, linked to a MavLink, for the
link tests and the ground-station flight tests."""

from __future__ import annotations

import asyncio
import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from companion.link import (
    MavLink,
    mavlink2,
)
from sim_bridge.clock import run_lockstep

KEY = bytes(range(32))


# ------------------------------------------------------------------------------------------
# a pymavlink peer driven by the test, read through the running loop
# ------------------------------------------------------------------------------------------
class Peer:
    """A real pymavlink connection (mavutil) whose incoming messages land in an asyncio list."""

    def __init__(self, url: str, system: int = 1, component: int = 1, key: bytes | None = None):
        self.conn = mavutil.mavlink_connection(url, source_system=system,
                                               source_component=component)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)
        self.mav = self.conn.mav
        self.received: list = []
        self._new = asyncio.Event()
        self._hb_task: asyncio.Task | None = None
        self.auto_ack: dict[int, int] = {}
        self._fd: int | None = None
        self._watch()

    def _watch(self) -> None:
        loop = asyncio.get_running_loop()
        if self._fd is not None:
            loop.remove_reader(self._fd)
        self._fd = self.conn.fd
        loop.add_reader(self._fd, self._readable)

    def _readable(self) -> None:
        if self.conn.fd != self._fd:  # mavutil's tcpin swaps to the accepted socket
            self._watch()
        while True:
            try:
                m = self.conn.recv_msg()
            except ConnectionRefusedError:
                return
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                continue
            m._rx_t = asyncio.get_running_loop().time()
            self.received.append(m)
            if m.get_type() == "COMMAND_LONG" and m.command in self.auto_ack:
                self.ack(m, self.auto_ack[m.command])
            self._new.set()
        if self.conn.fd != self._fd:
            self._watch()

    def ack(self, cmd_msg, result: int, progress: int = 0, src_component: int | None = None):
        mav = self.mav
        if src_component is not None:
            old = mav.srcComponent
            mav.srcComponent = src_component
        mav.command_ack_send(cmd_msg.command, result, progress, 0, cmd_msg.get_srcSystem(),
                             cmd_msg.get_srcComponent())
        if src_component is not None:
            mav.srcComponent = old

    async def wait(self, mtype: str, timeout: float = 2.0, cond=None, start: int = 0):
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        i = start
        while True:
            while i < len(self.received):
                m = self.received[i]
                i += 1
                if m.get_type() == mtype and (cond is None or cond(m)):
                    return m
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise TimeoutError(f"peer got no {mtype}")
            self._new.clear()
            try:
                await asyncio.wait_for(self._new.wait(), remaining)
            except TimeoutError:
                pass

    def of_type(self, mtype: str) -> list:
        return [m for m in self.received if m.get_type() == mtype]

    def heartbeat(self, custom_mode: int = 4, base_mode: int = 1, gcs: bool = False) -> None:
        """An autopilot's HEARTBEAT (ArduCopter, ``custom_mode`` 4 GUIDED), or with ``gcs`` a
        ground station's (MAV_TYPE_GCS, no autopilot), as QGC and MAVProxy send it."""
        if gcs:
            self.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                    mavlink2.MAV_STATE_ACTIVE)
            return
        self.mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                base_mode, custom_mode, mavlink2.MAV_STATE_STANDBY)

    def start_heartbeats(self, rate_hz: float = 1.0, gcs: bool = False) -> None:
        async def beat() -> None:
            while True:
                self.heartbeat(gcs=gcs)
                await asyncio.sleep(1.0 / rate_hz)
        self._hb_task = asyncio.get_running_loop().create_task(beat())

    def stop_heartbeats(self) -> None:
        if self._hb_task is not None:
            self._hb_task.cancel()
            self._hb_task = None

    def close(self) -> None:
        self.stop_heartbeats()
        asyncio.get_running_loop().remove_reader(self._fd)
        self.conn.close()


async def open_pair(**link_kw) -> tuple[MavLink, Peer]:
    """A link listening on udpin (free port) and an autopilot-like peer sending to it."""
    key = link_kw.pop("peer_key", None)
    link = await MavLink.connect("udpin://127.0.0.1:0", **link_kw)
    peer = Peer(f"udpout:127.0.0.1:{link.local_address[1]}", key=key)
    return link, peer


async def connected_pair(**link_kw) -> tuple[MavLink, Peer]:
    link, peer = await open_pair(**link_kw)
    peer.start_heartbeats()
    await link.wait_connected(2.0)
    await peer.wait("HEARTBEAT", 2.0)  # the link replies once it knows the peer
    return link, peer


def lockstep(coro_fn):
    """Decorator: run an ``async def`` test body on the virtual-time loop."""
    def wrapper(*a, **kw):
        return run_lockstep(coro_fn(*a, **kw))
    wrapper.__name__ = coro_fn.__name__
    wrapper.__doc__ = coro_fn.__doc__
    return wrapper
