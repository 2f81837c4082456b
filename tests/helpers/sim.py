"""A MAVLink client of the simulated autopilot (pymavlink, lockstep loop) and the session
helpers the simulator tests share."""

from __future__ import annotations

import asyncio
import contextlib
import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim
from sim_bridge.world import World

# type_mask values (POSITION_TARGET_TYPEMASK)
POS_YAW = 0b100111111000          # 2552: position + yaw (what MAVSDK's offboard sends)
POS_ONLY = 0b110111111000         # position, yaw ignored
VEL_ONLY = 0b110111000111         # velocity, yaw and yaw rate ignored
VEL_YAWRATE = 0b010111000111      # velocity + yaw rate


class Client:
    """A pymavlink GCS (sysid 255, component 190) polled from the asyncio loop."""

    def __init__(self, url: str, sysid: int = 255, compid: int = 190) -> None:
        self.c = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                            dialect="ardupilotmega")
        self.mav = self.c.mav
        self.log: list[tuple[float, object]] = []
        self._hb: asyncio.Task | None = None
        # read continuously so every message is stamped with (virtual) arrival time +- 5 ms
        self._pump = asyncio.create_task(self._pump_loop())

    async def _pump_loop(self) -> None:
        while True:
            self.pump()
            await asyncio.sleep(0.005)

    def pump(self) -> None:
        now = asyncio.get_running_loop().time()
        while True:
            try:
                m = self.c.recv_msg()
            except ConnectionError:
                return
            if m is None:
                return
            if m.get_type() != "BAD_DATA":
                self.log.append((now, m))

    async def recv(self, mtype: str, timeout: float = 3.0, cond=None, since: float | None = None):
        """First ``mtype`` satisfying ``cond`` received after this call (or, with ``since``,
        stamped at or after that loop time)."""
        loop = asyncio.get_running_loop()
        self.pump()
        i = 0 if since is not None else len(self.log)
        end = loop.time() + timeout
        while True:
            self.pump()
            for t, m in self.log[i:]:
                if (since is None or t >= since) and m.get_type() == mtype and (
                        cond is None or cond(m)):
                    return m
            i = len(self.log)
            if loop.time() >= end:
                return None
            await asyncio.sleep(0.005)

    def count(self, mtype: str, t0: float, t1: float) -> int:
        self.pump()
        return sum(1 for t, m in self.log if t0 <= t < t1 and m.get_type() == mtype)

    def latest(self, mtype: str):
        self.pump()
        for _, m in reversed(self.log):
            if m.get_type() == mtype:
                return m
        return None

    def start_heartbeat(self) -> None:
        async def beat() -> None:
            while True:
                self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                await asyncio.sleep(1.0)
        self._hb = asyncio.create_task(beat())

    async def command(self, cmd: int, *params: float, timeout: float = 1.0, target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        self.pump()
        self.mav.command_long_send(target[0], target[1], cmd, 0, *p)
        return await self.recv("COMMAND_ACK", timeout, lambda m: m.command == cmd)

    async def command_int(self, cmd: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0,
                          z=0.0, timeout: float = 1.0):
        self.pump()
        self.mav.command_int_send(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        return await self.recv("COMMAND_ACK", timeout, lambda m: m.command == cmd)

    async def interval(self, msgid: int, hz: float) -> None:
        ack = await self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack

    async def mode(self, custom: float, sub: float = 0.0):
        return await self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                  custom, sub)

    def close(self) -> None:
        self._pump.cancel()
        if self._hb is not None:
            self._hb.cancel()
        self.c.close()


@contextlib.asynccontextmanager
async def session(flavor: str = "arducopter", params=None, heartbeat: bool = True, **world_kw):
    world = World(seed=1, **world_kw)
    async with start_sim(flavor, ["udpin:127.0.0.1:0"], world=world, params=params) as sim:
        port = sim.address()[1]
        cl = Client(f"udpout:127.0.0.1:{port}")
        if heartbeat:
            cl.start_heartbeat()
        else:
            cl.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        try:
            yield sim, cl
        finally:
            cl.close()


async def wait_ekf(cl: Client, timeout: float = 10.0) -> None:
    await cl.interval(M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 5)
    m = await cl.recv("EKF_STATUS_REPORT", timeout, lambda m: m.flags & M.EKF_POS_HORIZ_ABS)
    assert m is not None, "EKF never got an absolute position"


async def hb_where(cl: Client, cond, timeout: float = 3.0):
    return await cl.recv("HEARTBEAT", timeout, lambda m: m.get_srcComponent() == 1 and cond(m))


async def airborne(cl: Client, alt: float = 5.0):
    """GUIDED, arm, take off to ``alt`` m; returns after reaching it (LOCAL_POSITION_NED)."""
    await wait_ekf(cl)
    await cl.interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10)
    await cl.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10)
    assert (await cl.mode(4)).result == M.MAV_RESULT_ACCEPTED
    assert (await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == M.MAV_RESULT_ACCEPTED
    ack = await cl.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    m = await cl.recv("LOCAL_POSITION_NED", 15, lambda m: abs(-m.z - alt) < 0.2)
    assert m is not None, "never reached takeoff altitude"


def run(coro):
    return run_lockstep(coro)
