"""The autopilot's attitude target: streamed by the simulated autopilot like the real firmwares,
read by the companion's facade, equal to the sim vehicle's attitude-controller target.

ArduCopter: NAV_CONTROLLER_OUTPUT (nav_roll / nav_pitch / nav_bearing in deg =
AC_AttitudeControl's target), in the EXTENDED_STATUS stream group and on
SET_MESSAGE_INTERVAL; ATTITUDE_TARGET (quaternion) on request too. PX4: ATTITUDE_TARGET
(vehicle_attitude_setpoint); NAV_CONTROLLER_OUTPUT is fixed-wing only there (refused here).
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from companion.vehicle import quaternion_to_euler
from helpers.facade import Flight, lockstep
from helpers.sim import M, airborne, run, session, wait_ekf
from sim_bridge.autopilot import euler_to_quaternion

# a message is built from the target of the vehicle's latest physics step and arrives within a
# few ms: it must equal (to float32 precision) one of the targets of the last WINDOW_S seconds
WINDOW_S = 0.03
F32_DEG = 1e-4


def test_quaternion_round_trip():
    rng = np.random.default_rng(3)
    for r, p, y in rng.uniform([-1.0, -1.4, -3.1], [1.0, 1.4, 3.1], size=(200, 3)):
        q = euler_to_quaternion(r, p, y)
        assert math.isclose(sum(v * v for v in q), 1.0, abs_tol=1e-12)
        assert np.allclose(quaternion_to_euler(*q), (r, p, y), atol=1e-9)
    # scaled quaternions are normalised; a zero one is refused
    assert np.allclose(quaternion_to_euler(2.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        quaternion_to_euler(0.0, 0.0, 0.0, 0.0)


class TargetHistory:
    """World hook: the vehicle's attitude-controller target (rad) at every physics step."""

    def __init__(self, world) -> None:
        self.t: list[float] = []
        self.tgt: list[tuple[float, float, float]] = []
        world.on_step(self._step)

    def _step(self, w) -> None:
        self.t.append(w.t)
        self.tgt.append(tuple(w.vehicle.att_target))

    def nearest(self, t: float, value: float, axis: int, window_s: float = WINDOW_S) -> float:
        """Smallest |value - target[axis]| (deg) over the targets of (t - window_s, t]."""
        t_arr = np.asarray(self.t)
        sel = (t_arr > t - window_s) & (t_arr <= t + 1e-6)
        vals = np.degrees(np.asarray(self.tgt)[sel, axis])
        return float(np.min(np.abs(vals - value)))


async def _sample(cl, sim, mtype: str, seconds: float) -> list[tuple[object, float]]:
    """(message, world time at arrival) for ``seconds``."""
    out = []
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    while loop.time() < end:
        m = await cl.recv(mtype, 1.0)
        assert m is not None, f"{mtype} stopped"
        out.append((m, sim.world.t))
    return out


def test_arducopter_streams_nav_controller_output_equal_to_the_controller_target():
    async def main():
        async with session() as (sim, cl):
            # nothing unasked
            await asyncio.sleep(1.5)
            assert cl.latest("NAV_CONTROLLER_OUTPUT") is None
            await airborne(cl, 4.0)
            hist = TargetHistory(sim.world)
            await cl.interval(M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, 25)
            # reposition 4 m north-east: the controller leans, so the target is not trivially 0
            cl.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 2552,
                                                      3.0, 2.5, -4.0, 0, 0, 0, 0, 0, 0, 0.4, 0)
            rows = await _sample(cl, sim, "NAV_CONTROLLER_OUTPUT", 4.0)
            assert 90 <= len(rows) <= 110  # 25 Hz
            nav_p = np.array([m.nav_pitch for m, _ in rows])
            nav_r = np.array([m.nav_roll for m, _ in rows])
            assert np.max(np.abs(nav_p)) > 3.0 and np.max(np.abs(nav_r)) > 2.0
            for m, t in rows:
                assert hist.nearest(t, m.nav_pitch, 1) < F32_DEG
                assert hist.nearest(t, m.nav_roll, 0) < F32_DEG
            # nav_bearing = the yaw target rounded to whole deg (0..360)
            last = rows[-1][0]
            yaw_t = math.degrees(hist.tgt[-1][2]) % 360
            assert abs((last.nav_bearing - yaw_t + 180) % 360 - 180) <= 1.0
            assert last.nav_bearing == pytest.approx(math.degrees(0.4), abs=1.0)
            assert 0 <= last.wp_dist <= 6
            # the legacy stream group carries it too (STREAM_EXTENDED_STATUS on ArduPilot)
            cl.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                     M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, 0, 0, 0, 0, 0, 0)
            await asyncio.sleep(0.5)
            cl.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTENDED_STATUS, 4, 1)
            t0 = asyncio.get_running_loop().time()
            await asyncio.sleep(3.0)
            assert 10 <= cl.count("NAV_CONTROLLER_OUTPUT", t0 + 0.5, t0 + 3.0) <= 12
    run(main())


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
def test_attitude_target_quaternion_on_request(flavor):
    async def main():
        async with session(flavor) as (sim, cl):
            await (wait_ekf(cl) if flavor == "arducopter" else asyncio.sleep(2.0))
            hist = TargetHistory(sim.world)
            await cl.interval(M.MAVLINK_MSG_ID_ATTITUDE_TARGET, 20)
            rows = await _sample(cl, sim, "ATTITUDE_TARGET", 2.0)
            assert 35 <= len(rows) <= 45
            for m, t in rows:
                e = np.degrees(quaternion_to_euler(*m.q))
                for axis in range(3):
                    assert hist.nearest(t, e[axis], axis) < F32_DEG
                # no body-rate target in this plant: flagged, not sent as zeros of data
                assert m.type_mask & 0b111 == 0b111 and not m.type_mask & 128
            ack = await cl.command(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                   M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, 1e5)
            if flavor == "px4":  # fixed-wing only on PX4
                assert ack.result == M.MAV_RESULT_DENIED
            else:
                assert ack.result == M.MAV_RESULT_ACCEPTED
    run(main())


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
def test_facade_attitude_target_matches_the_controller_target(flavor):
    @lockstep
    async def body():
        async with Flight(flavor) as f:
            ap = await f.fly_to_hover(3.0)
            hist = TargetHistory(f.sim.world)
            await asyncio.sleep(0.1)
            src = {"arducopter": "NAV_CONTROLLER_OUTPUT", "px4": "ATTITUDE_TARGET"}[flavor]
            assert ap.interval_results[src] == "ok"
            other = {"arducopter": "ATTITUDE_TARGET", "px4": "NAV_CONTROLLER_OUTPUT"}[flavor]
            assert other not in ap.interval_results  # asked of the right flavour only
            p = ap.position_ned()
            ap.set_position_target(p + np.array([3.0, -2.0, 0.0]), 0.3)
            loop = asyncio.get_running_loop()
            err, tgt_p = [], []
            # world time = loop time - offset (lockstep: constant to within one physics step)
            offset = loop.time() - f.sim.world.t
            end = loop.time() + 5.0
            while loop.time() < end:
                await asyncio.sleep(0.02)
                at = ap.attitude_target()
                assert at is not None
                roll_t, pitch_t, t = at
                assert loop.time() - t <= 0.2
                # the facade's value is one the controller had during the last 50 Hz period
                tw = t - offset
                err.append((hist.nearest(tw, math.degrees(roll_t), 0, 0.04),
                            hist.nearest(tw, math.degrees(pitch_t), 1, 0.04)))
                tgt_p.append(pitch_t)
            assert ap.telemetry.attitude_target.source == src
            assert np.max(np.array(err)) < 1e-3  # deg: the wire's float32 / float deg
            assert np.max(np.abs(np.degrees(tgt_p))) > 2.0  # a real lean, not zeros
            # stale -> None: switch the stream off, the last value ages out
            await ap.link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                       [M.MAVLINK_MSG_ID_ATTITUDE_TARGET if flavor == "px4"
                                        else M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, -1],
                                       timeout=1.0)
            await asyncio.sleep(0.5)
            assert ap.attitude_target() is None
            assert ap.attitude_target(max_age_s=10.0) is not None
    body()
