"""The simulated autopilot flown by a real pymavlink client over loopback UDP/TCP, in lockstep time.

Every test runs the full plant (sim_bridge.world.World) and the autopilot on the virtual-time loop;
the client is a plain ``mavutil.mavlink_connection`` polled from the same loop, so seconds of
flight take milliseconds and rates can be counted exactly.
"""

from __future__ import annotations

import asyncio
import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from helpers.sim import (
    POS_ONLY,
    POS_YAW,
    VEL_ONLY,
    VEL_YAWRATE,
    Client,
    airborne,
    hb_where,
    run,
    session,
    wait_ekf,
)
from sim_bridge.autopilot import ARDUCOPTER_MODES, PX4_MODES, px4_custom_mode
from sim_bridge.server import parse_endpoint, start_sim
from sim_bridge.world import World


# ---------------------------------------------------------------------------------------------
def test_heartbeat_identity_rate_and_nothing_streamed_unasked():
    async def main():
        async with session() as (_sim, cl):
            loop = asyncio.get_running_loop()
            hb = await cl.recv("HEARTBEAT", 2)
            assert hb is not None
            assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
            assert hb.type == M.MAV_TYPE_HEXAROTOR
            assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert hb.custom_mode == 0        # STABILIZE at boot
            assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.system_status == M.MAV_STATE_STANDBY
            assert hb.get_header().mlen and cl.c.WIRE_PROTOCOL_VERSION == "2.0"
            t0 = loop.time()
            await asyncio.sleep(8.0)
            cl.pump()
            types = {m.get_type() for t, m in cl.log if t >= t0}
            # HOME_POSITION / GPS_GLOBAL_ORIGIN are sent once when the EKF sets its origin
            assert types <= {"HEARTBEAT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"}, types
            assert 7 <= cl.count("HEARTBEAT", t0, t0 + 8.0) <= 9
    run(main())


def test_message_intervals_rates_and_content():
    async def main():
        async with session() as (sim, cl):
            loop = asyncio.get_running_loop()
            await wait_ekf(cl)
            await cl.interval(M.MAVLINK_MSG_ID_ATTITUDE, 20)
            await cl.interval(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
            for mid in (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                        M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                        M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
                await cl.interval(mid, 2)
            t0 = loop.time()
            await asyncio.sleep(4.0)
            assert 78 <= cl.count("ATTITUDE", t0, t0 + 4) <= 82
            assert 19 <= cl.count("GLOBAL_POSITION_INT", t0, t0 + 4) <= 21
            for name in ("SYS_STATUS", "BATTERY_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE",
                         "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "SERVO_OUTPUT_RAW",
                         "LOCAL_POSITION_NED"):
                assert 7 <= cl.count(name, t0, t0 + 4) <= 9, name
            st = sim.world.vehicle.state
            bat = cl.latest("BATTERY_STATUS")
            assert bat.voltages[0] == pytest.approx(st.battery_v * 1000, abs=30)
            assert bat.voltages[1] == 65535
            sys_status = cl.latest("SYS_STATUS")
            assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
            assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
            gps = cl.latest("GPS_RAW_INT")
            assert gps.fix_type == M.GPS_FIX_TYPE_RTK_FIXED     # 2 cm error: RTK grade
            lat0, lon0, _alt0 = sim.world.origin
            origin = cl.latest("GPS_GLOBAL_ORIGIN")
            assert (origin.latitude, origin.longitude) == (round(lat0 * 1e7), round(lon0 * 1e7))
            gpi = cl.latest("GLOBAL_POSITION_INT")
            assert gpi.lat == pytest.approx(lat0 * 1e7, abs=20)     # within ~2 m
            assert abs(gpi.relative_alt) < 100                      # mm
            assert cl.latest("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
            assert cl.latest("SERVO_OUTPUT_RAW").servo1_raw == 1000  # disarmed: PWM min
            # -1 switches a message off again
            ack = await cl.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            t1 = loop.time() + 0.1
            await asyncio.sleep(2.0)
            assert cl.count("ATTITUDE", t1, t1 + 1.9) == 0
            # a message the autopilot cannot stream
            ack = await cl.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31000, 1e5)
            assert ack.result == M.MAV_RESULT_FAILED
    run(main())


def test_request_message_autopilot_version_and_legacy_data_stream():
    async def main():
        async with session() as (sim, cl):
            loop = asyncio.get_running_loop()
            ack = await cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            av = await cl.recv("AUTOPILOT_VERSION", 1, since=loop.time() - 1)
            assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            assert av.flight_sw_version >> 24 == 4                   # ArduCopter 4.x
            # before the EKF has an origin HOME_POSITION is not sent, but the request is acked
            ack = await cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            assert await cl.recv("HOME_POSITION", 0.5) is None
            # legacy stream request: POSITION group at 4 Hz on this link
            cl.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 1)
            await wait_ekf(cl)
            t0 = loop.time()
            await asyncio.sleep(3.0)
            assert 11 <= cl.count("GLOBAL_POSITION_INT", t0, t0 + 3) <= 13
            assert 11 <= cl.count("LOCAL_POSITION_NED", t0, t0 + 3) <= 13
            assert sim.autopilot.params["SR0_POSITION"] == 4     # kept in the port's SRn_
            ack = await cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
            home = await cl.recv("HOME_POSITION", 1, since=loop.time() - 1)
            assert home is not None and home.latitude == pytest.approx(
                sim.world.origin[0] * 1e7, abs=20)
    run(main())


def test_arm_takeoff_fly_to_position_and_land():
    async def main():
        async with session() as (sim, cl):
            loop = asyncio.get_running_loop()
            await cl.interval(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5)
            await airborne(cl, 5.0)
            hb = await hb_where(cl, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            assert hb.custom_mode == 4 and hb.system_status == M.MAV_STATE_ACTIVE
            assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
            assert cl.latest("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
            # position + yaw set-point (as MAVSDK offboard sends them)
            cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_YAW,
                                                      10.0, 5.0, -5.0, 0, 0, 0, 0, 0, 0,
                                                      math.pi / 2, 0)
            m = await cl.recv("LOCAL_POSITION_NED", 20,
                              lambda m: math.hypot(m.x - 10, m.y - 5) < 0.2 and
                              math.hypot(m.vx, m.vy) < 0.1)
            assert m is not None and abs(m.z + 5) < 0.3
            att = await cl.recv("ATTITUDE", 5, lambda a: abs(a.yaw - math.pi / 2) < 0.05)
            assert att is not None
            ack = await cl.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            hb = await hb_where(cl, lambda m: m.custom_mode == 9, 2)
            assert hb is not None
            assert await cl.recv("EXTENDED_SYS_STATE", 2, lambda m: m.landed_state ==
                                 M.MAV_LANDED_STATE_LANDING) is not None
            hb = await hb_where(cl, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 20)
            assert hb is not None, "LAND should disarm on touchdown"
            st = sim.world.vehicle.state
            assert st.landed and math.hypot(st.pos_ned[0] - 10, st.pos_ned[1] - 5) < 0.5
            assert any("Disarming" in t for _, _, t in sim.autopilot.statustexts)
            assert loop.time() < 60
    run(main())


def test_prearm_checks_takeoff_refused_without_position_and_auto_disarm():
    async def main():
        async with session(params={"BATT_ARM_VOLT": 30.0}, ekf_delay_s=20.0) as (sim, cl):
            loop = asyncio.get_running_loop()
            # GUIDED needs a position: refused, with the reason as STATUSTEXT
            t = loop.time()
            ack = await cl.mode(4)
            assert ack.result == M.MAV_RESULT_FAILED
            txt = await cl.recv("STATUSTEXT", 1, lambda m: "requires position" in m.text,
                                since=t)
            assert txt is not None
            # battery below BATT_ARM_VOLT: arming refused with its pre-arm reason
            t = loop.time()
            ack = await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == M.MAV_RESULT_FAILED
            txt = await cl.recv("STATUSTEXT", 1, lambda m: m.text.startswith("PreArm:"), since=t)
            assert "below minimum arming voltage" in txt.text
            assert txt.severity == M.MAV_SEVERITY_CRITICAL
            # with the check relaxed, STABILIZE arms before the EKF has a position ...
            cl.mav.param_set_send(1, 1, b"BATT_ARM_VOLT", 0.0, M.MAV_PARAM_TYPE_REAL32)
            assert await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "BATT_ARM_VOLT")
            ack = await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            t_arm = loop.time()
            # ... but cannot take off there
            ack = await cl.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
            assert ack.result == M.MAV_RESULT_FAILED
            # and disarms itself DISARM_DELAY (10 s) after arming on the ground
            hb = await hb_where(cl, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 13)
            assert hb is not None
            assert 10.0 <= loop.time() - t_arm <= 11.1
            assert not sim.world.vehicle.state.armed
    run(main())


def test_type_mask_velocity_timeout_yaw_ignore_and_body_frame():
    async def main():
        async with session() as (_sim, cl):
            loop = asyncio.get_running_loop()
            await airborne(cl, 4.0)
            # velocity only: the x=100 position must be ignored; 1 m/s north
            t0 = loop.time()
            while loop.time() - t0 < 2.0:
                cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED,
                                                          VEL_ONLY, 100, 0, -4, 1.0, 0, 0,
                                                          0, 0, 0, 0, 0)
                await asyncio.sleep(0.1)
            m = cl.latest("LOCAL_POSITION_NED")
            assert m.vx == pytest.approx(1.0, abs=0.15) and abs(m.vy) < 0.1
            t_last = loop.time()
            # still moving 2 s after the last command, stopped once GUID_TIMEOUT (3 s) passed
            m2 = await cl.recv("LOCAL_POSITION_NED", 3, since=t_last + 2.0)
            assert m2.vx > 0.8
            m3 = await cl.recv("LOCAL_POSITION_NED", 5, since=t_last + 5.5)
            assert abs(m3.vx) < 0.1
            x_stop = m3.x
            m4 = await cl.recv("LOCAL_POSITION_NED", 5, since=t_last + 8.0)
            assert abs(m4.x - x_stop) < 0.2 and m4.x < 20
            # a short move with yaw ignored keeps the heading; with yaw given it turns
            yaw0 = cl.latest("ATTITUDE").yaw
            cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY,
                                                      m4.x + 1.0, m4.y, -4, 0, 0, 0, 0, 0, 0,
                                                      1.5, 0)
            await asyncio.sleep(4.0)
            assert abs(cl.latest("ATTITUDE").yaw - yaw0) < 0.05
            assert cl.latest("LOCAL_POSITION_NED").x == pytest.approx(m4.x + 1.0, abs=0.15)
            p = cl.latest("LOCAL_POSITION_NED")
            cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_YAW,
                                                      p.x, p.y, -4, 0, 0, 0, 0, 0, 0,
                                                      math.pi / 2, 0)
            assert await cl.recv("ATTITUDE", 6, lambda a: abs(a.yaw - math.pi / 2) < 0.05)
            # BODY_OFFSET_NED: 3 m "forward" while facing east moves the vehicle east
            await asyncio.sleep(3.0)
            p = await cl.recv("LOCAL_POSITION_NED", 5, lambda m: math.hypot(m.vx, m.vy) < 0.03)
            cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_BODY_OFFSET_NED,
                                                      POS_ONLY, 3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
            m = await cl.recv("LOCAL_POSITION_NED", 10,
                              lambda m: abs(m.y - (p.y + 3.0)) < 0.15 and abs(m.vy) < 0.1)
            assert m is not None and abs(m.x - p.x) < 0.3
            # yaw rate with zero velocity turns in place
            yaw1 = cl.latest("ATTITUDE").yaw
            for _ in range(10):
                cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED,
                                                          VEL_YAWRATE, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                                                          0, 0.5)
                await asyncio.sleep(0.1)
            await asyncio.sleep(0.3)
            assert 0.25 < cl.latest("ATTITUDE").yaw - yaw1 < 0.8
    run(main())


def test_global_int_setpoint_and_reposition_int_and_long():
    async def main():
        async with session(params={"RTL_ALT": 800, "RTL_LOIT_TIME": 1000}) as (sim, cl):
            ap = sim.autopilot
            await airborne(cl, 4.0)
            await cl.interval(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10)
            # SET_POSITION_TARGET_GLOBAL_INT, relative altitude
            lat, lon, _ = ap.ned_to_global([8.0, -6.0, 0.0])
            cl.mav.set_position_target_global_int_send(
                0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS_ONLY, round(lat * 1e7),
                round(lon * 1e7), 6.0, 0, 0, 0, 0, 0, 0, 0, 0)
            m = await cl.recv("LOCAL_POSITION_NED", 20, lambda m: math.hypot(m.x - 8, m.y + 6)
                              < 0.2 and abs(m.z + 6) < 0.2 and math.hypot(m.vx, m.vy) < 0.1)
            assert m is not None
            # DO_REPOSITION as COMMAND_INT, frame GLOBAL (AMSL), as MAVSDK sends it
            lat, lon, alt = ap.ned_to_global([-5.0, 4.0, -3.0])
            ack = await cl.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL, -1, 1, 0,
                                       math.nan, round(lat * 1e7), round(lon * 1e7), alt)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            m = await cl.recv("LOCAL_POSITION_NED", 25, lambda m: math.hypot(m.x + 5, m.y - 4)
                              < 0.2 and abs(m.z + 3) < 0.2 and math.hypot(m.vx, m.vy) < 0.1)
            assert m is not None
            # as COMMAND_LONG: lat/lon in degrees, altitude relative to home
            lat, lon, _ = ap.ned_to_global([2.0, 2.0, 0.0])
            ack = await cl.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 5.0)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            m = await cl.recv("LOCAL_POSITION_NED", 25, lambda m: math.hypot(m.x - 2, m.y - 2)
                              < 0.3 and abs(m.z + 5) < 0.2)
            assert m is not None
            # RTL: climbs to RTL_ALT (set to 8 m), flies home, lands and disarms
            ack = await cl.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            assert await cl.recv("LOCAL_POSITION_NED", 20, lambda m: m.z < -7.7) is not None
            hb = await hb_where(cl, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 60)
            assert hb is not None and hb.custom_mode == 6
            home = ap.home_ned
            st = sim.world.vehicle.state
            assert math.hypot(st.pos_ned[0] - home[0], st.pos_ned[1] - home[1]) < 1.0
    run(main())


def test_do_change_speed_limits_the_guided_move():
    async def main():
        async with session() as (_sim, cl):
            await airborne(cl, 4.0)
            ack = await cl.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            p0 = cl.latest("LOCAL_POSITION_NED")
            cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY,
                                                      p0.x + 12.0, p0.y, -4, 0, 0, 0, 0, 0, 0,
                                                      0, 0)
            t0 = asyncio.get_running_loop().time()
            m = await cl.recv("LOCAL_POSITION_NED", 20, lambda m: abs(m.x - p0.x - 12) < 0.2)
            assert m is not None
            speeds = [math.hypot(x.vx, x.vy) for t, x in cl.log
                      if t > t0 and x.get_type() == "LOCAL_POSITION_NED"]
            assert 1.8 < max(speeds) < 2.25          # WPNAV_SPEED (5 m/s) overridden
            assert (await cl.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, math.nan)).result == \
                M.MAV_RESULT_FAILED
    run(main())


def test_parameter_protocol():
    async def main():
        async with session() as (sim, cl):
            n = len(sim.autopilot.params)
            assert n > 100
            cl.mav.param_request_list_send(1, 1)
            await asyncio.sleep(2.0)
            cl.pump()
            values = [m for _, m in cl.log if m.get_type() == "PARAM_VALUE"]
            assert len(values) == n
            assert sorted(v.param_index for v in values) == list(range(n))
            assert all(v.param_count == n for v in values)
            by_name = {v.param_id: v for v in values}
            assert by_name["FRAME_CLASS"].param_value == 2          # hexa
            assert by_name["DISARM_DELAY"].param_value == 10
            assert by_name["WPNAV_SPEED"].param_type == M.MAV_PARAM_TYPE_REAL32
            assert by_name["SR0_POSITION"].param_value == 0         # nothing streams by default
            # read by name and by index
            cl.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
            v = await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "RTL_ALT")
            assert v.param_value == 1500 and v.param_type == M.MAV_PARAM_TYPE_INT32
            cl.mav.param_request_read_send(1, 1, b"", v.param_index)
            v2 = await cl.recv("PARAM_VALUE", 1, lambda m: m.param_index == v.param_index)
            assert v2.param_id == "RTL_ALT"
            # set persists for the run
            cl.mav.param_set_send(1, 1, b"RTL_ALT", 2500, M.MAV_PARAM_TYPE_INT32)
            v = await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "RTL_ALT")
            assert v.param_value == 2500
            await asyncio.sleep(1.0)
            cl.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
            v = await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "RTL_ALT")
            assert v.param_value == 2500 and sim.autopilot.params["RTL_ALT"] == 2500
            # unknown names get no reply at all (read and set), NaN values are ignored
            cl.mav.param_request_read_send(1, 1, b"MAV1_POSITION", -1)
            cl.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
            cl.mav.param_set_send(1, 1, b"WPNAV_SPEED", math.nan, M.MAV_PARAM_TYPE_REAL32)
            assert await cl.recv("PARAM_VALUE", 1.5) is None
            assert sim.autopilot.params["WPNAV_SPEED"] == 500
            # a stream-rate parameter takes effect on its link (SR0 = first link)
            cl.mav.param_set_send(1, 1, b"SR0_EXTRA1", 4, M.MAV_PARAM_TYPE_INT16)
            await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "SR0_EXTRA1")
            t0 = asyncio.get_running_loop().time() + 0.5
            await asyncio.sleep(3.5)
            assert 11 <= cl.count("ATTITUDE", t0, t0 + 3) <= 13
    run(main())


def test_px4_parameters_are_bytewise_encoded():
    async def main():
        async with session("px4") as (sim, cl):
            cl.mav.param_request_read_send(1, 1, b"MAV_TYPE", -1)
            v = await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "MAV_TYPE")
            import struct
            assert v.param_type == M.MAV_PARAM_TYPE_INT32
            assert struct.unpack("<i", struct.pack("<f", v.param_value))[0] == 13
            raw = struct.unpack("<f", struct.pack("<i", 3))[0]
            cl.mav.param_set_send(1, 1, b"NAV_DLL_ACT", raw, M.MAV_PARAM_TYPE_INT32)
            await cl.recv("PARAM_VALUE", 1, lambda m: m.param_id == "NAV_DLL_ACT")
            assert sim.autopilot.params["NAV_DLL_ACT"] == 3
    run(main())


def test_mission_protocol_empty_mission():
    async def main():
        async with session() as (sim, cl):
            await wait_ekf(cl)
            cl.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
            cnt = await cl.recv("MISSION_COUNT", 1)
            assert cnt.count == 1                       # ArduPilot: item 0 is home
            assert (cnt.target_system, cnt.target_component) == (255, 190)
            cl.mav.mission_request_int_send(1, 1, 0, M.MAV_MISSION_TYPE_MISSION)
            item = await cl.recv("MISSION_ITEM_INT", 1)
            assert item.seq == 0 and item.command == M.MAV_CMD_NAV_WAYPOINT
            assert item.x == pytest.approx(sim.world.origin[0] * 1e7, abs=20)
            cl.mav.mission_request_int_send(1, 1, 3, M.MAV_MISSION_TYPE_MISSION)
            ack = await cl.recv("MISSION_ACK", 1)
            assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
            for mt in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
                cl.mav.mission_request_list_send(1, 1, mt)
                cnt = await cl.recv("MISSION_COUNT", 1, lambda m, mt=mt: m.mission_type == mt)
                assert cnt.count == 0
            cl.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
            assert (await cl.recv("MISSION_ACK", 1)).type == M.MAV_MISSION_ACCEPTED
            cl.mav.mission_count_send(1, 1, 0, M.MAV_MISSION_TYPE_FENCE)
            assert (await cl.recv("MISSION_ACK", 1)).type == M.MAV_MISSION_ACCEPTED
            # AUTO with no mission is refused
            assert (await cl.mode(3)).result == M.MAV_RESULT_FAILED
    run(main())


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
def test_mode_encodings_in_heartbeat(flavor):
    async def main():
        async with session(flavor) as (_sim, cl):
            await wait_ekf(cl)
            hb = await hb_where(cl, lambda m: True)
            if flavor == "arducopter":
                assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
                for name in ("ALT_HOLD", "LOITER", "POSHOLD", "BRAKE", "GUIDED", "LAND",
                             "RTL", "STABILIZE"):
                    num = ARDUCOPTER_MODES[name][0]
                    ack = await cl.mode(num)
                    assert ack.result == M.MAV_RESULT_ACCEPTED, name
                    hb = await hb_where(cl, lambda m, n=num: m.custom_mode == n, 2)
                    assert hb is not None, name
                    guided_flag = bool(hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED)
                    assert guided_flag == (name in ("LOITER", "POSHOLD", "BRAKE", "GUIDED",
                                                    "RTL")), name
                assert (await cl.mode(99)).result == M.MAV_RESULT_FAILED
                # legacy SET_MODE message, acked with the message id as ArduPilot does
                t = asyncio.get_running_loop().time()
                cl.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)
                ack = await cl.recv("COMMAND_ACK", 1, lambda m: m.command == 11, since=t)
                assert ack.result == M.MAV_RESULT_ACCEPTED
                assert await hb_where(cl, lambda m: m.custom_mode == 5, 2) is not None
            else:
                assert hb.autopilot == M.MAV_AUTOPILOT_PX4
                assert hb.custom_mode == px4_custom_mode(4, 3)       # HOLD at boot
                for name in ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "HOLD", "LAND"):
                    (main_m, sub), _, _ = PX4_MODES[name]
                    ack = await cl.mode(main_m, sub)
                    assert ack.result == M.MAV_RESULT_ACCEPTED, name
                    cm = (main_m << 16) | (sub << 24)
                    assert await hb_where(cl, lambda m, c=cm: m.custom_mode == c, 2), name
                # OFFBOARD without a set-point stream is refused
                ack = await cl.mode(6, 0)
                assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    run(main())


def test_command_ack_addressing_unknown_commands_and_wrong_targets():
    async def main():
        async with session() as (sim, cl):
            ack = await cl.command(31000, 1, 2, 3)
            assert ack.result == M.MAV_RESULT_UNSUPPORTED
            assert ack.get_srcSystem() == 1 and ack.get_srcComponent() == 1
            assert (ack.target_system, ack.target_component) == (255, 190)
            # broadcast target (0, 0) is for us too
            ack = await cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                   target=(0, 0))
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
            # another system or component: no ack, no effect
            ack = await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(2, 1), timeout=0.6)
            assert ack is None
            ack = await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 191),
                                   timeout=0.6)
            assert ack is None and not sim.autopilot.armed
            assert sim.stats.not_for_us == 2
            # ack latency: well inside the 0.5 s MAVSDK allows
            loop = asyncio.get_running_loop()
            t = loop.time()
            ack = await cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            assert loop.time() - t < 0.05
    run(main())


def test_pilot_mode_change_and_link_loss_gcs_failsafe():
    async def main():
        async with session(params={"FS_GCS_ENABLE": 1}) as (sim, cl):
            loop = asyncio.get_running_loop()
            await airborne(cl, 4.0)
            # the pilot flips to LOITER: visible in the next heartbeat
            sim.world.faults.pilot_mode_change("LOITER")
            hb = await hb_where(cl, lambda m: m.custom_mode == 5, 1.5)
            assert hb is not None and sim.autopilot.mode == "LOITER"
            assert (await cl.mode(4)).result == M.MAV_RESULT_ACCEPTED
            # link loss both ways for 8 s: nothing arrives, our commands are lost
            await cl.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10)
            sim.world.faults.link_loss(8.0)
            await asyncio.sleep(0.1)
            t0 = loop.time()
            ack = await cl.command(M.MAV_CMD_NAV_LAND, timeout=1.0)
            assert ack is None
            await asyncio.sleep(6.0)
            cl.pump()
            assert not [m for t, m in cl.log if t > t0 + 0.05]
            assert sim.stats.dropped_rx > 0 and sim.stats.dropped_tx > 0
            # FS_GCS_TIMEOUT (5 s) without our heartbeat: GCS failsafe -> RTL
            assert sim.autopilot.mode == "RTL"
            hb = await hb_where(cl, lambda m: m.custom_mode == 6, 4)
            assert hb is not None and hb.system_status == M.MAV_STATE_CRITICAL
            txt = [t for _, _, t in sim.autopilot.statustexts]
            assert "GCS Failsafe" in txt
            await asyncio.sleep(2.0)
            assert "GCS Failsafe Cleared" in [t for _, _, t in sim.autopilot.statustexts]
    run(main())


def test_gcs_failsafe_lets_a_pilot_flying_by_hand_continue_and_battery_failsafe_rtl():
    async def main():
        params = {"FS_GCS_ENABLE": 1, "BATT_FS_LOW_ACT": 2}
        async with session(params=params) as (sim, cl):
            ap = sim.autopilot
            loop = asyncio.get_running_loop()
            await airborne(cl, 4.0)
            sim.world.faults.pilot_mode_change("LOITER")
            await asyncio.sleep(0.5)
            sim.world.faults.link_loss(7.0)
            await asyncio.sleep(7.5)
            # FS_OPTIONS 16 (default): GCS failsafe raised, but LOITER continues
            assert "GCS Failsafe" in [t for _, _, t in ap.statustexts]
            assert ap.mode == "LOITER"
            # low battery (resting voltage under BATT_LOW_VOLT) for BATT_LOW_TIMER 10 s -> RTL
            assert (await cl.mode(4)).result == M.MAV_RESULT_ACCEPTED
            t0 = loop.time()
            sim.world.faults.low_battery(0.10)
            txt = await cl.recv("STATUSTEXT", 12, lambda m: m.text.startswith("Battery 1 is low"))
            assert txt is not None and txt.severity == M.MAV_SEVERITY_CRITICAL
            assert 10.0 <= loop.time() - t0 <= 10.6
            assert await hb_where(cl, lambda m: m.custom_mode == 6, 2) is not None
            assert ap.mode == "RTL" and "battery" in ap.failsafe
    run(main())


def test_px4_pilot_mode_change_takes_over_from_offboard():
    async def main():
        async with session("px4") as (sim, cl):
            loop = asyncio.get_running_loop()
            await wait_ekf(cl)
            assert (await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == 0
            nan = math.nan
            await cl.command(M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
            await asyncio.sleep(6.0)

            async def stream() -> None:
                while True:
                    cl.mav.set_position_target_local_ned_send(
                        0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_YAW, 6.0, 0, -2.5, 0, 0, 0, 0, 0,
                        0, 0, 0)
                    await asyncio.sleep(0.05)
            task = asyncio.create_task(stream())
            await asyncio.sleep(0.2)
            assert (await cl.mode(6)).result == M.MAV_RESULT_ACCEPTED
            sim.world.faults.pilot_mode_change("POSITION")
            hb = await hb_where(cl, lambda m: m.custom_mode == px4_custom_mode(3, 0), 1.5)
            assert hb is not None and sim.autopilot.mode == "POSCTL"
            # the set-point stream goes on, but the pilot has it: it holds, short of x = 6 m
            await asyncio.sleep(2.0)
            x1 = float(sim.world.vehicle.state.pos_ned[0])
            await asyncio.sleep(1.0)
            x2 = float(sim.world.vehicle.state.pos_ned[0])
            assert sim.autopilot.mode == "POSCTL"
            assert abs(x2 - x1) < 0.1 and x2 < 2.0
            task.cancel()
            assert loop.time() < 30
    run(main())


def test_px4_takeoff_nan_params_offboard_stream_and_ping():
    async def main():
        async with session("px4", params={"MIS_TAKEOFF_ALT": 3.0}) as (_sim, cl):
            loop = asyncio.get_running_loop()
            await wait_ekf(cl)
            await cl.interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10)
            nan = math.nan
            ack = await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            ack = await cl.command(M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            assert await hb_where(cl, lambda m: m.custom_mode == px4_custom_mode(4, 2), 2)
            m = await cl.recv("LOCAL_POSITION_NED", 15, lambda m: abs(m.z + 3.0) < 0.2)
            assert m is not None
            assert await hb_where(cl, lambda m: m.custom_mode == px4_custom_mode(4, 3), 5)
            # OFFBOARD: refused without a stream, accepted with a 10 Hz one
            assert (await cl.mode(6)).result == M.MAV_RESULT_TEMPORARILY_REJECTED

            async def stream(stop_at: float) -> None:
                while loop.time() < stop_at:
                    cl.mav.set_position_target_local_ned_send(
                        0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_YAW, 4.0, -3.0, -3.0, 0, 0, 0,
                        0, 0, 0, 0, 0)
                    await asyncio.sleep(0.1)
            task = asyncio.create_task(stream(loop.time() + 10.0))
            await asyncio.sleep(0.35)
            assert (await cl.mode(6)).result == M.MAV_RESULT_ACCEPTED
            assert await hb_where(cl, lambda m: m.custom_mode == px4_custom_mode(6, 0), 2)
            m = await cl.recv("LOCAL_POSITION_NED", 10, lambda m: math.hypot(m.x - 4, m.y + 3)
                              < 0.2)
            assert m is not None
            await task                         # the stream stops: COM_OF_LOSS_T (1 s) later HOLD
            t_stop = loop.time()
            hb = await hb_where(cl, lambda m: m.custom_mode == px4_custom_mode(4, 3), 3)
            assert hb is not None and 1.0 <= loop.time() - t_stop <= 2.5
            # PING request (target 0/0) answered to the sender
            t = loop.time()
            cl.mav.ping_send(123456, 7, 0, 0)
            pong = await cl.recv("PING", 1, since=t)
            assert (pong.seq, pong.time_usec) == (7, 123456)
            assert (pong.target_system, pong.target_component) == (255, 190)
    run(main())


def test_tcp_and_udpout_endpoints_each_client_its_own_link():
    async def main():
        world = World(seed=2)
        import socket
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        urls = [f"udpout:127.0.0.1:{port}", "tcpin:127.0.0.1:0", "udpin:127.0.0.1:0"]
        async with start_sim("arducopter", urls, world=world) as sim:
            a = Client(f"udpin:127.0.0.1:{port}")
            tcp = sim.endpoints[1].address
            b = Client(f"tcp:127.0.0.1:{tcp[1]}")
            c = Client(f"udpout:127.0.0.1:{sim.endpoints[2].address[1]}")
            c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            try:
                for cl in (a, b, c):
                    assert await hb_where(cl, lambda m: True, 2) is not None
                await b.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10)
                loop = asyncio.get_running_loop()
                t0 = loop.time()
                await asyncio.sleep(2.0)
                assert 19 <= b.count("ATTITUDE", t0, t0 + 2) <= 21
                assert a.count("ATTITUDE", t0, t0 + 2) == 0       # asked on b's link only
                assert c.count("ATTITUDE", t0, t0 + 2) == 0
                assert len(sim.autopilot.channels) == 3
            finally:
                for cl in (a, b, c):
                    cl.close()
    run(main())


def test_parse_endpoint_errors_name_the_url():
    assert parse_endpoint("udp://127.0.0.1:14550") == ("udpin", "127.0.0.1", 14550)
    for bad, why in (("serial:/dev/tty", "unknown kind"), ("udpout:127.0.0.1:0", "needs"),
                     ("tcpin:localhost:99999", "out of range"), ("udpin:x:y", "not a number"),
                     ("nonsense", "expected")):
        with pytest.raises(ValueError, match=why) as ei:
            parse_endpoint(bad)
        assert bad in str(ei.value)


# ---------------------------------------------------------------------------------------------
# the `panelsweep sim` command, as a user runs it (its own process, scaled real time)
def _cli(*args: str):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "companion", "sim", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _free_udp_port() -> int:
    import socket as so

    s = so.socket(so.AF_INET, so.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _first_heartbeat(port: int, timeout_s: float = 20.0):
    """A pymavlink client on ``udpout:127.0.0.1:port``, heartbeating until the sim answers
    (wall time: the CLI runs in its own process); (client, first HEARTBEAT or None)."""
    import time

    cl = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                    source_component=190)
    hb = None
    t_end = time.monotonic() + timeout_s
    while hb is None and time.monotonic() < t_end:
        cl.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = cl.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    return cl, hb


def test_cli_sim_serves_a_mission_world_to_a_pymavlink_client(tmp_path):
    import time
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "rooftop-3.yaml"
    port = _free_udp_port()
    proc = _cli("--world", str(example), "--speedup", "5", "--duration", "12", "--listen",
                f"udpin:127.0.0.1:{port}", "--param", "SR0_POSITION=2")
    try:
        cl, hb = _first_heartbeat(port)
        t_end = time.monotonic() + 20
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        # --param SR0_POSITION=2 streams GLOBAL_POSITION_INT on the first link; the world's
        # origin is the mission's (rooftop-3: 24.4539 N, 54.3773 E, 12 m)
        gpi = None
        while time.monotonic() < t_end:
            gpi = cl.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
            if gpi is not None and gpi.lat != 0:
                break
        assert gpi is not None and gpi.lat == pytest.approx(24.4539e7, abs=30)
        assert gpi.lon == pytest.approx(54.3773e7, abs=30)
        assert gpi.alt == pytest.approx(12000, abs=200)
        cl.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = cl.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        cl.close()
        _out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "done:" in err and "malformed" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_cli_sim_bad_input_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\norigin: {lat: 999, lon: 0, alt_m: 0}\nairframe: f550\npanels: []\n")
    for args, needle in (((("--world", str(bad))), "bad.yaml"),
                         (("--listen", "serial:/dev/ttyS0"), "serial:/dev/ttyS0"),
                         (("--speedup", "0"), "--speedup"),
                         (("--param", "NOT_A_PARAM=1", "--duration", "1",
                           "--listen", "udpin:127.0.0.1:0"), "NOT_A_PARAM")):
        proc = _cli(*args)
        _out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (args, err)
        assert needle in err and "Traceback" not in err, err


def test_cli_sim_px4_flavor_on_the_issues_udp_form():
    # `panelsweep sim --flavor px4 --listen udp:HOST:PORT` (the issue's own spelling): a bound
    # UDP port that answers the client that sent first, with the PX4 identity and mode encoding
    port = _free_udp_port()
    proc = _cli("--flavor", "px4", "--speedup", "5", "--duration", "6", "--listen",
                f"udp:127.0.0.1:{port}", "--sysid", "7")
    try:
        cl, hb = _first_heartbeat(port)
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert hb.get_srcSystem() == 7 and hb.type == M.MAV_TYPE_HEXAROTOR
        assert hb.custom_mode == px4_custom_mode(4, 3)              # HOLD at boot
        cl.mav.command_long_send(7, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                 M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        ver = cl.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
        assert ver is not None
        cl.close()
        _out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "px4 sysid 7" in err and "done:" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
