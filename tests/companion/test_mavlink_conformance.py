"""Issue 15's conformance pass (docs/mavlink-conformance.md): invalid markers, HOME_POSITION's
local z as ArduPilot 4.7 sends it, and the set-point frames each firmware accepts."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from companion.link import MavLink, mavlink2
from companion.vehicle import ActionPlugin, Autopilot, Home, Origin, Telemetry, mavlink_to_si
from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim


def _wire(msg):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.decode(bytearray(msg.pack(mav)))


def test_invalid_markers_become_unknown_not_numbers():
    g = mavlink_to_si(_wire(mavlink2.MAVLink_global_position_int_message(
        0, 244539000, 543773000, 584000, 2000, 0, 0, 0, 65535)), 0.0)
    assert g.heading_rad is None and g.alt_amsl_m == pytest.approx(584.0)
    s = mavlink_to_si(_wire(mavlink2.MAVLink_sys_status_message(
        0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)), 0.0)
    assert math.isnan(s.voltage_v) and s.current_a is None and s.remaining is None
    # ArduPilot: unused cells UINT16_MAX, unused extension cells 0 (GCS_Common.cpp)
    cells = [4200] * 4 + [65535] * 6
    b = mavlink_to_si(_wire(mavlink2.MAVLink_battery_status_message(
        0, 0, 0, 32767, cells, -1, -1, -1, -1, 0, 0, [0, 0, 0, 0], 0, 0)), 0.0)
    assert b.voltage_v == pytest.approx(16.8) and b.current_a is None and b.remaining is None


def _home_z(home_z: float, home_alt: float, origin_alt: float | None) -> float:
    ap = Autopilot.__new__(Autopilot)   # _home_z reads the telemetry only
    ap.telemetry = Telemetry(
        home=Home(0.0, 24.45, 54.37, home_alt, np.array([0.0, 0.0, home_z])),
        origin=None if origin_alt is None else Origin(0.0, 24.45, 54.37, origin_alt))
    return ActionPlugin(ap)._home_z()


def test_home_local_z_nan_from_ardupilot_4_7_comes_from_the_altitudes():
    # GCS_Common.cpp 4.7 send_home_position: NaN x/y/z without a home-to-origin vector
    assert _home_z(math.nan, 586.5, 584.0) == pytest.approx(-2.5)
    assert _home_z(-1.0, 586.5, 584.0) == -1.0          # a real z is used as sent
    assert _home_z(math.nan, 586.5, None) == 0.0


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
def test_local_offset_frame_set_points_per_firmware(flavor):
    """PX4 (mavlink_receiver.cpp) takes LOCAL_NED and BODY_NED only and says so; ArduCopter
    also takes the OFFSET frames. The companion sends LOCAL_NED (frame 1) only."""
    async def run():
        async with start_sim(flavor, ["udpin:127.0.0.1:0"]) as sim:
            link = await MavLink.connect(f"udpout://127.0.0.1:{sim.address(0)[1]}",
                                         wait_heartbeat_s=5.0)
            sub = link.subscribe("STATUSTEXT", maxsize=64)
            try:
                link.send(link.mav.set_position_target_local_ned_encode(
                    0, 1, 1, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, 2552, 1.0, 0, 0,
                    0, 0, 0, 0, 0, 0, 0.0, 0))
                texts = []
                try:
                    while True:
                        texts.append((await asyncio.wait_for(sub.get(), 2.0)).text)
                except TimeoutError:
                    pass
                return texts
            finally:
                sub.close()
                await link.close()
    texts = run_lockstep(run())   # PX4's text, of which the first 50 characters come here
    refused = [t for t in texts if t.startswith("SET_POSITION_TARGET_LOCAL_NED coordinate "
                                                "frame 7")]
    assert bool(refused) == (flavor == "px4")
