"""companion.vehicle.Autopilot against the simulated autopilot of sim_bridge (both flavours).

Everything runs in lockstep virtual time (sim_bridge.clock.run_lockstep): the simulator and the
companion talk over loopback UDP inside one loop, so a whole flight takes a second or two.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pymap3d
import pytest

from companion.link import LinkState, mavlink2
from companion.vehicle import (
    ArmingError,
    Flavor,
    ModeChangeError,
    NotInControlError,
    ParamError,
    TakeoffError,
    VehicleError,
    VehicleNotReady,
    canonical_mode,
    decode_mode,
    encode_mode,
)
from helpers.facade import FLAVORS, Flight, lockstep, now


# ------------------------------------------------------------------------------------------
# pure parts: mode encodings
# ------------------------------------------------------------------------------------------
def test_mode_encodings_match_the_firmware_tables():
    assert encode_mode("arducopter", "GUIDED") == (1.0, 4.0, 0.0)
    assert encode_mode("arducopter", "land", armed=True) == (129.0, 9.0, 0.0)
    assert encode_mode("px4", "OFFBOARD", armed=True) == (129.0, 6.0, 0.0)  # as MAVSDK
    assert encode_mode("px4", "HOLD") == (1.0, 4.0, 3.0)
    assert decode_mode("arducopter", 1, 17) == "BRAKE"
    assert decode_mode("px4", 1, (4 << 16) | (5 << 24)) == "AUTO.RTL"
    assert decode_mode("px4", 1, 6 << 16) == "OFFBOARD"
    assert decode_mode("px4", 1, 0xAB << 16) == f"MODE_{0xAB << 16}"
    assert decode_mode("arducopter", 0, 4) == "MODE_4"  # no custom-mode flag: not a Copter mode
    assert canonical_mode(Flavor.PX4, "rtl") == "AUTO.RTL"
    assert canonical_mode(Flavor.ARDUCOPTER, "hold") == "LOITER"
    with pytest.raises(VehicleError, match="unknown px4 mode 'SPORT'"):
        canonical_mode("px4", "SPORT")


# ------------------------------------------------------------------------------------------
# connection, intervals, telemetry
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("flavor", FLAVORS)
def test_connect_requests_intervals_and_converts_telemetry(flavor):
    @lockstep
    async def body():
        async with Flight(flavor) as f:
            await asyncio.sleep(2.0)
            # like real ArduCopter on a companion port: nothing streamed until asked
            assert "ATTITUDE" not in f.link.messages
            assert "LOCAL_POSITION_NED" not in f.link.messages
            ap = await f.start(ready=False)
            assert ap.flavor is Flavor(flavor)
            assert set(ap.interval_results.values()) == {"ok"}
            assert ("EKF_STATUS_REPORT" in ap.interval_results) == (flavor == "arducopter")
            with f.link.subscribe("ATTITUDE", maxsize=500) as sub:
                await asyncio.sleep(1.0)
                n_att = sub.qsize()
            assert 48 <= n_att <= 52  # the requested 50 Hz
            await ap.wait_ready(60)
            await asyncio.sleep(0.5)
            tm, truth, origin = ap.telemetry, f.truth, f.sim.world.origin
            # local NED and attitude agree with the simulator's truth (EKF/GPS error ~ cm)
            assert np.allclose(tm.local_position.pos_ned, truth.pos_ned, atol=0.15)
            assert tm.attitude.yaw == pytest.approx(truth.rpy[2], abs=0.02)
            assert tm.attitude.pitch == pytest.approx(truth.rpy[1], abs=0.02)
            # GLOBAL_POSITION_INT (degE7, mm) -> deg, m: consistent with the local position
            lat, lon, alt = pymap3d.ned2geodetic(*tm.local_position.pos_ned, *origin)
            gp = tm.global_position
            assert gp.lat_deg == pytest.approx(lat, abs=2e-6)
            assert gp.lon_deg == pytest.approx(lon, abs=2e-6)
            assert gp.alt_amsl_m == pytest.approx(alt, abs=0.05)
            assert tm.gps.fix_type >= 3 and tm.gps.satellites > 5
            assert tm.home is not None and tm.home.lat_deg == pytest.approx(origin[0], abs=1e-5)
            assert tm.battery.voltage_v == pytest.approx(truth.battery_v, abs=0.1)
            assert 0.9 <= tm.battery.remaining <= 1.0
            assert tm.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
            assert tm.motor_outputs() is not None
            r = ap.readiness()
            assert r.ok and ("ekf_position" in r.checks) == (flavor == "arducopter")
    body()


@lockstep
async def test_wait_ready_times_out_naming_the_missing_checks():
    async with Flight("arducopter") as f:
        ap = await f.start(ready=False)
        assert now() < 2.5  # the simulated EKF needs ~3 s for an absolute position
        with pytest.raises(VehicleNotReady) as ei:
            await ap.wait_ready(0.5)
        assert "ekf_position" in ei.value.missing
        assert "attitude" not in ei.value.missing
        r = await ap.wait_ready(30)
        assert r.ok


# ------------------------------------------------------------------------------------------
# arming
# ------------------------------------------------------------------------------------------
@lockstep
async def test_px4_arm_retries_until_the_estimator_is_ready():
    said = []
    async with Flight("px4", notify=lambda text, sev: said.append((sev, text))) as f:
        ap = await f.start(ready=False)
        assert ap.mode == "AUTO.LOITER" and not ap.readiness().ok
        t0 = now()
        await ap.arm(timeout=20)
        assert ap.armed and f.sim.autopilot.armed
        assert now() - t0 > 1.0  # refused first, armed after a retry
        assert said and all(sev == mavlink2.MAV_SEVERITY_WARNING for sev, _ in said)
        assert any("No valid global position" in text for _, text in said)


@lockstep
async def test_arducopter_arming_error_carries_the_prearm_reasons():
    async with Flight("arducopter") as f:
        ap = await f.start()
        await ap.set_mode("LAND")  # not an armable mode
        with pytest.raises(ArmingError) as ei:
            await ap.arm(timeout=3.0)
        assert "Arm: Mode not armable" in ei.value.reasons
        assert "Mode not armable" in str(ei.value)
        assert not ap.armed and not f.sim.autopilot.armed


# ------------------------------------------------------------------------------------------
# modes
# ------------------------------------------------------------------------------------------
@lockstep
async def test_set_mode_confirmed_from_heartbeat_not_ack():
    async with Flight("arducopter") as f:
        ap = await f.start()
        await ap.set_mode("GUIDED")
        assert ap.mode == "GUIDED" and f.sim.autopilot.mode == "GUIDED"
        with pytest.raises(ModeChangeError, match="AUTO refused"):
            await ap.set_mode("AUTO")  # no mission: the firmware refuses it
        # the RC mode switch overrides GUIDED right after the ACK (before the next heartbeat)
        await ap.set_mode("LOITER")
        faults = f.sim.world.faults

        def flip(m):
            if m.command == mavlink2.MAV_CMD_DO_SET_MODE and m.result == 0:
                faults.pilot_mode_change("LOITER")
            return False
        with f.link.subscribe("COMMAND_ACK", flip):
            with pytest.raises(ModeChangeError, match="still shows LOITER"):
                await ap.set_mode("GUIDED", timeout=2.5)
        assert ap.mode == "LOITER"


@pytest.mark.parametrize("flavor", FLAVORS)
def test_pilot_takeover_is_seen_within_one_heartbeat(flavor):
    @lockstep
    async def body():
        async with Flight(flavor) as f:
            ap = await f.fly_to_hover()
            assert ap.in_control and ap.mode == ap.control_mode
            events = ap.subscribe_state()
            seen = []
            ap.on_state_change(seen.append)
            t0 = now()
            # the pilot's RC mode switch (PX4 calls it Hold)
            f.sim.world.faults.pilot_mode_change("LOITER" if flavor == "arducopter" else "HOLD")
            ev = await events.get(2.0)
            assert ev.t - t0 <= 1.0 + 0.05  # one heartbeat period
            assert ev.mode_before == ap.control_mode
            assert ev.mode == ("LOITER" if flavor == "arducopter" else "AUTO.LOITER")
            assert not ev.in_control and not ev.requested and ev.armed
            assert seen == [ev] and not ap.in_control
            # the companion stops streaming set-points and refuses to fly
            n = ap.setpoints_sent
            await asyncio.sleep(1.0)
            assert ap.setpoints_sent == n
            with pytest.raises(NotInControlError, match="LOITER"):
                await ap.goto_local_ned(ap.position_ned() + np.array([1.0, 0, 0]), 0.0, timeout=5)
            with pytest.raises(NotInControlError):
                ap.hold()
            # the pilot hands back: announced as in control again
            f.sim.world.faults.pilot_mode_change("GUIDED" if flavor == "arducopter"
                                                 else "POSCTL")
            ev = await events.get(2.0)
            if flavor == "arducopter":
                assert ev.in_control and ap.in_control
            else:  # PX4 only enters OFFBOARD on request (with a live stream)
                assert ev.mode == "POSCTL"
                await ap.take_control()
                assert ap.in_control
    body()


# ------------------------------------------------------------------------------------------
# a whole flight per flavour
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("flavor", FLAVORS)
def test_takeoff_goto_hold_land(flavor):
    @lockstep
    async def body():
        async with Flight(flavor) as f:
            ap = await f.start()
            with pytest.raises(NotInControlError):
                ap.set_position_target([0, 0, -3], 0.0)
            await ap.takeoff(3.0, timeout=60)
            home_z = ap.telemetry.home.pos_ned[2]
            assert home_z - f.truth.pos_ned[2] == pytest.approx(3.0, abs=0.4)
            assert ap.armed
            await ap.take_control()
            assert ap.mode == {"arducopter": "GUIDED", "px4": "OFFBOARD"}[flavor]
            target = np.array([6.0, -2.0, home_z - 4.0])
            await ap.goto_local_ned(target, yaw=0.6, tolerance_m=0.2, timeout=60)
            assert np.linalg.norm(f.truth.pos_ned - target) < 0.35
            await asyncio.sleep(2.0)  # let the yaw settle
            assert f.truth.rpy[2] == pytest.approx(0.6, abs=0.05)
            # the set-point stream: PX4 > 2 Hz (20 Hz default); ArduCopter a slow refresh
            n0 = ap.setpoints_sent
            await asyncio.sleep(5.0)
            rate = (ap.setpoints_sent - n0) / 5.0
            assert rate == pytest.approx(20.0 if flavor == "px4" else 4.0, abs=0.5)
            assert ap.in_control  # PX4 did not fall out of OFFBOARD
            ap.hold()
            p_hold = ap.position_ned()
            await asyncio.sleep(3.0)
            assert np.linalg.norm(f.truth.pos_ned - p_hold) < 0.3
            await ap.land()
            assert ap.mode == ("LAND" if flavor == "arducopter" else "AUTO.LAND")
            await ap.wait_landed(60)
            assert not ap.armed and not f.sim.autopilot.armed
            assert np.linalg.norm(f.truth.pos_ned[:2] - target[:2]) < 0.5  # landed there
            # everything the companion sent was well-formed and understood by the autopilot
            assert f.link.stats.bad_data == 0
            st = f.sim.stats
            assert st.malformed == st.truncated == st.unknown == st.handler_errors == 0
            assert st.unhandled == 0  # every message we send means something to it
    body()


@pytest.mark.parametrize("flavor", FLAVORS)
def test_rtl_returns_home_and_lands(flavor):
    @lockstep
    async def body():
        async with Flight(flavor) as f:
            ap = await f.fly_to_hover()
            home = ap.telemetry.home.pos_ned
            await ap.goto_local_ned(home + np.array([8.0, 4.0, -3.0]), 0.0, timeout=60,
                                    tolerance_m=0.3)
            await ap.rtl()
            assert ap.mode in ("RTL", "AUTO.RTL")
            assert not ap.in_control
            await ap.wait_landed(120)
            assert np.linalg.norm(f.truth.pos_ned[:2] - home[:2]) < 1.0
    body()


@lockstep
async def test_takeoff_errors():
    async with Flight("arducopter") as f:
        ap = await f.start()
        with pytest.raises(TakeoffError, match="> 0"):
            await ap.takeoff(0.0)
        with pytest.raises(VehicleError, match="finite"):
            await ap.goto_local_ned([0, 0, math.nan], 0.0)


# ------------------------------------------------------------------------------------------
# link loss
# ------------------------------------------------------------------------------------------
@lockstep
async def test_link_loss_then_intervals_are_requested_again():
    async with Flight("arducopter") as f:
        ap = await f.start()
        events = f.link.subscribe_link_events()
        rounds = ap.interval_rounds
        f.sim.world.faults.link_loss(6.0)
        ev = await events.get(5.0)
        assert ev.state is LinkState.LOST and not ap.readiness().checks["link"]
        ev = await events.get(10.0)
        assert ev.state is LinkState.REGAINED
        await asyncio.sleep(1.0)
        assert ap.interval_rounds == rounds + 1
        with f.link.subscribe("ATTITUDE", maxsize=200) as sub:
            await asyncio.sleep(1.0)
            assert sub.qsize() >= 45


@lockstep
async def test_chunked_statustext_from_the_autopilot_is_reassembled():
    from companion.telemetry import chunk_statustext
    async with Flight("arducopter") as f:
        ap = await f.start(ready=False)
        text = ("PreArm: Compass not calibrated; PreArm: Gyros inconsistent by 5 deg/s; "
                "PreArm: Hardware safety switch")
        chunks = chunk_statustext(text)
        assert len(chunks) == 3
        for i, c in enumerate(chunks):  # as ArduPilot 4.x sends long texts (id, chunk_seq)
            f.sim.autopilot._broadcast(mavlink2.MAVLink_statustext_message(
                mavlink2.MAV_SEVERITY_CRITICAL, c, 7, i))
        f.sim.autopilot.statustext(mavlink2.MAV_SEVERITY_INFO, "short one")
        await asyncio.sleep(0.1)
        texts = [s.text for s in ap.statustexts]
        assert text in texts and "short one" in texts
        assert not any(t == chunks[0].decode() for t in texts)  # no partial text leaked


@lockstep
async def test_target_property_and_close_stops_streaming():
    async with Flight("px4") as f:
        ap = await f.start()
        await ap.takeoff(3.0, timeout=60)
        # the hold is where the vehicle was when the companion took control (the take-off is
        # "reached" within 0.3 m while still climbing, and GUIDED-like shaping overshoots it,
        # so the position after take_control is not the reference)
        p0 = ap.position_ned()
        await ap.take_control()
        pos, yaw, vel = ap.target
        assert np.allclose(pos, p0, atol=0.1) and vel is None
        assert yaw == pytest.approx(ap.yaw(), abs=0.05)
        await ap.close()
        n = ap.setpoints_sent
        await asyncio.sleep(1.0)
        assert ap.setpoints_sent == n and ap.target is None
        # without the stream PX4 leaves OFFBOARD by its own failsafe (COM_OF_LOSS_T)
        await asyncio.sleep(2.0)
        assert f.sim.autopilot.mode != "OFFBOARD"


# ------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("flavor", "real", "integer"), [
    ("arducopter", "WPNAV_SPEED", "DISARM_DELAY"),     # float; INT8, C-cast on the wire
    ("px4", "MPC_XY_CRUISE", "NAV_DLL_ACT"),           # float; INT32, bytewise on the wire
])
def test_params_read_and_write_in_the_flavours_encoding(flavor, real, integer):
    @lockstep
    async def main():
        async with Flight(flavor) as f:
            ap = await f.start(ready=False)
            store = f.sim.autopilot.params
            assert await ap.get_param(real) == pytest.approx(store.get(real), rel=1e-6)
            assert await ap.get_param(integer) == store.get(integer)
            assert await ap.set_param(integer, 3) == 3.0
            assert store.get(integer) == 3.0           # the autopilot holds it, not just echoes
            assert await ap.set_param(real, 4.25) == pytest.approx(4.25)
            assert store.get(real) == pytest.approx(4.25)
            with pytest.raises(ParamError, match="NO_SUCH_PARAM: no PARAM_VALUE"):
                await ap.get_param("NO_SUCH_PARAM", timeout=0.3, retries=1)
            with pytest.raises(ParamError, match="1 to 16 characters"):
                await ap.get_param("A_NAME_LONGER_THAN_16")
    main()
