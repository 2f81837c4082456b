"""The simulated autopilot flown by MAVSDK-Python 4.x (the native ``libcmavsdk`` binding, API
``Mavsdk(Configuration)``), unmodified, over loopback UDP.

MAVSDK runs its own threads in wall time, so these tests run the simulation on the scaled
real-time loop (``run_realtime``) at a modest speedup rather than in lockstep; flights are short.
"""

from __future__ import annotations

import asyncio
import math
import socket

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

from sim_bridge.clock import run_realtime  # noqa: E402
from sim_bridge.server import start_sim  # noqa: E402
from sim_bridge.world import World  # noqa: E402

SPEEDUP = 4.0
CMD_INT_REPOSITION = 192


def test_mavsdk_version_is_the_pinned_native_binding():
    assert mavsdk.__version__ == "4.1.0"


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


async def _until(fn, timeout: float, what: str, period: float = 0.1):
    """Poll async ``fn()`` until it returns a truthy value (sim seconds)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    last = None
    while loop.time() < end:
        last = await fn()
        if last:
            return last
        await asyncio.sleep(period)
    raise AssertionError(f"timed out waiting for {what} (last: {last!r})")


async def _connect(m: Mavsdk, port: int):
    await m.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await m.first_autopilot(timeout_s=10.0)
    assert system is not None, "MAVSDK found no autopilot"
    return system


def test_mavsdk_arducopter_telemetry_arm_takeoff_goto_offboard_land():
    async def main():
        port = _free_udp_port()
        world = World(seed=11, ekf_delay_s=5.0)
        async with start_sim("arducopter", [f"udpout:127.0.0.1:{port}"], world=world) as sim:
            ap = sim.autopilot
            cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            async with Mavsdk(cfg) as m:
                system = await _connect(m, port)
                tel, act = TelemetryAsync(system), ActionAsync(system)
                # ArduCopter streams nothing unasked: the client must set the rates it needs
                await tel.set_rate_position(10.0)
                await tel.set_rate_in_air(5.0)
                await tel.set_rate_battery(2.0)
                await tel.set_rate_attitude_euler(10.0)
                assert await tel.flight_mode() == FlightMode.STABILIZED
                # before the EKF has a position MAVSDK's takeoff (GUIDED first) must fail
                assert not world.sensors.ekf_position_ok()
                with pytest.raises(ActionError):
                    await act.takeoff()
                # parameters (ArduPilot's cast encoding) and the mission protocol
                param = ParamAsync(system)
                assert await param.get_param_int("FRAME_CLASS") == 2
                assert await param.get_param_float("WPNAV_SPEED") == pytest.approx(500.0)
                await param.set_param_float("WPNAV_SPEED", 400.0)
                assert ap.params["WPNAV_SPEED"] == pytest.approx(400.0)
                with pytest.raises(ParamError):        # unknown name: no reply, MAVSDK times out
                    await param.get_param_int("MAV1_POSITION")
                items = await MissionRawAsync(system).download_mission()
                assert len(items) == 1                 # ArduPilot's item 0 is home
                await _until(lambda: _home_ok(tel), 15, "home position")
                pos = await _until(lambda: _pos_valid(tel), 5, "global position")
                lat0, lon0, alt0 = world.origin
                assert pos.latitude_deg == pytest.approx(lat0, abs=1e-6)
                assert pos.longitude_deg == pytest.approx(lon0, abs=1e-6)
                assert pos.absolute_altitude_m == pytest.approx(alt0, abs=0.2)
                bat = await tel.battery()
                assert bat.voltage_v == pytest.approx(world.vehicle.state.battery_v, abs=0.2)
                await act.arm()
                await _until(tel.armed, 3, "armed in telemetry")
                await act.set_takeoff_altitude(4.0)
                await act.takeoff()
                await _until(tel.in_air, 5, "in air")
                p = await _until(lambda: _alt_near(tel, 4.0, 0.25), 15, "takeoff altitude")
                # MAVSDK shows ArduCopter's GUIDED as OFFBOARD
                assert await tel.flight_mode() == FlightMode.OFFBOARD and ap.mode == "GUIDED"
                lat, lon, _ = ap.ned_to_global([8.0, 4.0, 0.0])
                await act.goto_location(lat, lon, p.absolute_altitude_m, 0.0)
                await _until(lambda: _near_truth(world, 8.0, 4.0, 0.3), 20, "goto target")
                # Copter ignores DO_REPOSITION's yaw; WP_YAW_BEHAVIOR 2 faces the way it flew
                yaw = math.degrees(world.vehicle.state.rpy[2])
                assert yaw == pytest.approx(math.degrees(math.atan2(4.0, 8.0)), abs=3.0)
                p = await tel.position()
                assert p.latitude_deg == pytest.approx(lat, abs=5e-6)
                assert p.relative_altitude_m == pytest.approx(4.0, abs=0.3)
                # offboard on ArduCopter: GUIDED with a set-point stream; stop -> BRAKE (4.1.0)
                off = OffboardAsync(system)
                await off.set_position_ned(PositionNedYaw(4.0, 6.0, -5.0, -90.0))
                await off.start()
                await _until(lambda: _near_truth(world, 4.0, 6.0, 0.25), 20, "offboard target")
                assert ap.mode == "GUIDED"
                assert math.degrees(world.vehicle.state.rpy[2]) == pytest.approx(-90.0, abs=3.0)
                await off.stop()
                await _until(lambda: _ap_mode(ap, "BRAKE"), 3, "BRAKE after offboard stop")
                await act.land()
                await _until(lambda: _not(tel.armed), 20, "disarmed after landing")
                assert not await tel.in_air()
                assert await tel.flight_mode() == FlightMode.LAND
                st = world.vehicle.state
                assert st.landed and math.hypot(st.pos_ned[0] - 4, st.pos_ned[1] - 6) < 0.5
            # what MAVSDK actually sent, as the autopilot saw it
            cmds = ap.stats.commands
            for c in (400, 176, 22, CMD_INT_REPOSITION, 21, 511):
                assert cmds.get(c, 0) >= 1, (c, cmds)
            assert ap.stats.handler_errors == 0 and ap.stats.malformed == 0
    run_realtime(main(), speedup=SPEEDUP)


def test_mavsdk_px4_takeoff_goto_offboard_land():
    async def main():
        port = _free_udp_port()
        world = World(seed=12, ekf_delay_s=2.0)
        async with start_sim("px4", [f"udpout:127.0.0.1:{port}"], world=world) as sim:
            ap = sim.autopilot
            cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            async with Mavsdk(cfg) as m:
                system = await _connect(m, port)
                tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
                await tel.set_rate_position(10.0)
                await tel.set_rate_in_air(5.0)
                await _until(lambda: _home_ok(tel), 10, "home position")
                await _until(lambda: _pos_valid(tel), 5, "global position")
                assert await tel.flight_mode() == FlightMode.HOLD
                param = ParamAsync(system)
                assert await param.get_param_int("MAV_TYPE") == 13     # PX4 bytewise ints
                assert await MissionRawAsync(system).download_mission() == []
                await act.set_takeoff_altitude(3.0)   # PARAM_SET MIS_TAKEOFF_ALT, echoed
                assert ap.params["MIS_TAKEOFF_ALT"] == pytest.approx(3.0)
                assert await act.get_takeoff_altitude() == pytest.approx(3.0)
                await act.arm()
                await act.takeoff()
                p = await _until(lambda: _alt_near(tel, 3.0, 0.25), 15, "takeoff altitude")
                await _until(lambda: _mode_is(tel, FlightMode.HOLD), 5, "HOLD after takeoff")
                lat, lon, _ = ap.ned_to_global([-6.0, 5.0, 0.0])
                await act.goto_location(lat, lon, p.absolute_altitude_m, 90.0)
                await _until(lambda: _near_truth(world, -6.0, 5.0, 0.3), 20, "goto target")
                # PX4 takes DO_REPOSITION's yaw (MAVSDK sends it in radians)
                await _until(lambda: _yaw_near(world, 90.0, 3.0), 5, "goto yaw")
                # offboard: one set-point, start (mode OFFBOARD), MAVSDK streams at 20 Hz
                await off.set_position_ned(PositionNedYaw(2.0, -2.0, -4.0, 45.0))
                await off.start()
                await _until(lambda: _mode_is(tel, FlightMode.OFFBOARD), 3, "OFFBOARD")
                assert ap.mode == "OFFBOARD"
                await _until(lambda: _near_truth(world, 2.0, -2.0, 0.25), 20, "offboard target")
                assert world.vehicle.state.pos_ned[2] == pytest.approx(-4.0, abs=0.3)
                assert math.degrees(world.vehicle.state.rpy[2]) == pytest.approx(45.0, abs=3.0)
                assert await off.is_active()
                await off.stop()                          # MAVSDK switches to HOLD
                await _until(lambda: _mode_is(tel, FlightMode.HOLD), 3, "HOLD after offboard")
                await act.land()
                await _until(lambda: _not(tel.armed), 20, "disarmed after landing")
                st = world.vehicle.state
                assert st.landed and math.hypot(st.pos_ned[0] - 2, st.pos_ned[1] + 2) < 0.5
            assert ap.stats.handler_errors == 0 and ap.stats.malformed == 0
            # the offboard set-points MAVSDK streamed (20 Hz wall = 5 Hz sim at speedup 4)
            assert ap.stats.by_type.get("SET_POSITION_TARGET_LOCAL_NED", 0) > 10
    run_realtime(main(), speedup=SPEEDUP)


async def _home_ok(tel: TelemetryAsync) -> bool:
    try:
        h = await tel.home()
    except Exception:
        return False
    return h is not None and abs(h.latitude_deg) > 1e-3


async def _pos_valid(tel: TelemetryAsync):
    p = await tel.position()
    return p if abs(p.latitude_deg) > 1e-3 else None


async def _alt_near(tel: TelemetryAsync, alt: float, tol: float):
    p = await tel.position()
    return p if abs(p.relative_altitude_m - alt) < tol else None


async def _mode_is(tel: TelemetryAsync, mode: FlightMode) -> bool:
    return await tel.flight_mode() == mode


async def _not(fn) -> bool:
    return not await fn()


async def _ap_mode(ap, name: str) -> bool:
    return ap.mode == name


async def _yaw_near(world: World, deg: float, tol: float) -> bool:
    return abs(math.degrees(world.vehicle.state.rpy[2]) - deg) < tol


async def _near_truth(world: World, n: float, e: float, tol: float) -> bool:
    st = world.vehicle.state
    return math.hypot(st.pos_ned[0] - n, st.pos_ned[1] - e) < tol and \
        math.hypot(st.vel_ned[0], st.vel_ned[1]) < 0.15
