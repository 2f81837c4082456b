"""A simulator + link + vehicle facade for one test (``Flight``) and the lockstep decorator."""

from __future__ import annotations

import asyncio

from companion.link import MavLink
from companion.vehicle import (
    Autopilot,
)
from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim

FLAVORS = ["arducopter", "px4"]


def lockstep(fn):
    def wrapper(*a, **kw):
        return run_lockstep(fn(*a, **kw))
    wrapper.__name__ = fn.__name__
    return wrapper


class Flight:
    """A simulator + link + facade for one test."""

    def __init__(self, flavor: str, **ap_kw):
        self.flavor = flavor
        self.ap_kw = ap_kw

    async def __aenter__(self):
        self._sim_cm = start_sim(self.flavor, ["udpin:127.0.0.1:0"])
        self.sim = await self._sim_cm.__aenter__()
        port = self.sim.address(0)[1]
        self.link = await MavLink.connect(f"udpout://127.0.0.1:{port}", wait_heartbeat_s=5.0)
        self.ap = Autopilot(self.link, **self.ap_kw)
        return self

    async def start(self, ready: bool = True):
        await self.ap.start(5.0)
        if ready:
            await self.ap.wait_ready(60.0)
        return self.ap

    async def fly_to_hover(self, alt: float = 3.0):
        ap = await self.start()
        await ap.takeoff(alt, timeout=60)
        await ap.take_control()
        return ap

    @property
    def truth(self):
        return self.sim.world.vehicle.state

    async def __aexit__(self, *exc):
        await self.ap.close()
        await self.link.close()
        await self._sim_cm.__aexit__(*exc)


def now() -> float:
    return asyncio.get_running_loop().time()
