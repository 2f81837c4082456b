"""The world (sim_bridge.world): one clock for every part, lockstep vs real time, seeds, GPS error,
EKF readiness, panels from a mission, brush contact in flight, and every fault's effect."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.geodesy import geodetic_to_ned
from mission.kinematics import servo_to_link
from mission.loader import load_mission
from mission.panels import panel_surface_ned
from sim_bridge.clock import run_lockstep, run_realtime
from sim_bridge.contracts import PositionTarget
from sim_bridge.faults import FAULT_KINDS
from sim_bridge.sensors import GPS_FIX_3D, GPS_FIX_RTK_FIXED
from sim_bridge.world import Panel, World

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def af():
    return load_airframe("f550")


def takeoff(world: World, alt: float = 3.0, seconds: float = 8.0) -> None:
    world.advance(world.sensors.ekf_delay_s)
    world.vehicle.set_armed(True)
    world.vehicle.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -alt])))
    world.advance(seconds)


async def scenario(world: World) -> tuple[np.ndarray, float]:
    """Take off, fly a leg, come back: the same coroutine on both clocks. Returns the final
    position and how far the world's clock was behind the loop's at the end (s)."""
    loop = asyncio.get_running_loop()
    task = asyncio.create_task(world.run())
    await asyncio.sleep(3.0)
    world.vehicle.set_armed(True)
    world.vehicle.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -2.0])))
    await asyncio.sleep(3.0)
    world.vehicle.set_target(PositionTarget(pos_ned=np.array([1.0, 0.5, -2.0])))
    await asyncio.sleep(3.0)
    lag = abs(world.t - loop.time())
    task.cancel()
    return world.vehicle.state.pos_ned.copy(), lag


def test_world_time_is_the_loop_clock_under_lockstep(af) -> None:
    async def main():
        world = World(af)
        loop = asyncio.get_running_loop()
        task = asyncio.create_task(world.run())
        seen = []
        for _ in range(5):
            await asyncio.sleep(0.37)
            seen.append((loop.time(), world.t))
        task.cancel()
        return seen, world

    seen, world = run_lockstep(main())
    for t_loop, t_world in seen:
        assert t_world == pytest.approx(t_loop, abs=1e-9)
    assert world.steps == pytest.approx(5 * 0.37 * world.physics_hz, abs=2)


def test_run_until_stops_at_the_given_time(af) -> None:
    async def main():
        world = World(af)
        await world.run(until=1.5)
        return world

    world = run_lockstep(main())
    assert world.t == pytest.approx(1.5, abs=1e-9) and not world.running


def test_lockstep_and_realtime_with_speedup_agree(af) -> None:
    a, lag_a = run_lockstep(scenario(World(af, seed=5)))
    assert lag_a < 1e-9                       # one clock: exact in lockstep
    assert a == pytest.approx([1.0, 0.5, -2.0], abs=0.15)
    # Real time at 5x wall speed. A machine too loaded to keep that pace drops physics steps
    # (by design: World.run) or wakes the scenario late, and then the two runs are not the
    # same physics; such a run is repeated slower (down to real time), and the checks below
    # hold for the run that kept pace, all of them unchanged.
    for speedup in (5.0, 2.0, 1.0):
        world = World(af, seed=5)
        b, lag_b = run_realtime(scenario(world), speedup=speedup)
        if world.late_steps_dropped == 0 and lag_b < 0.25:
            break
    assert world.late_steps_dropped == 0, (speedup, world.late_steps_dropped)
    # in real time the world may be a wake-up behind
    assert lag_b < 0.25, (speedup, lag_b)
    # the same physics; only where set-points fall between physics steps may differ
    assert np.linalg.norm(a - b) < 0.05, speedup


def test_seeds_make_runs_deterministic(af) -> None:
    def run(seed: int) -> tuple[np.ndarray, float]:
        w = World(af, seed=seed, gps_error_m=0.5, turbulence_m_s=0.5)
        takeoff(w, seconds=4.0)
        return w.vehicle.state.pos_ned.copy(), w.sensors.gps().lat_deg

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("err", [0.02, 2.0])
def test_gps_error_setting(af, err: float) -> None:
    w = World(af, gps_error_m=err, seed=11)
    takeoff(w, seconds=3.0)
    gps_err, ekf_err = [], []
    for _ in range(300):
        w.advance(0.1)
        g = w.sensors.gps()
        p = geodetic_to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m, w.origin)
        gps_err.append(p[:2] - w.vehicle.state.pos_ned[:2])
        ekf_err.append(w.sensors.position_error_ned()[:2])
    rms = float(np.sqrt(np.mean(np.sum(np.square(gps_err), axis=1))))
    # a bias with a 60 s correlation over 30 s: one realisation, so a loose band
    assert 0.2 * err < rms < 3 * err
    assert w.sensors.gps().fix_type == (GPS_FIX_RTK_FIXED if err < 0.1 else GPS_FIX_3D)
    assert w.sensors.gps().h_acc_m == err
    # the controller flies on the EKF: the true vehicle sits off the set-point by its error
    off = float(np.linalg.norm(w.vehicle.state.pos_ned[:2]))
    assert off == pytest.approx(float(np.linalg.norm(ekf_err[-1])), abs=0.02 + 0.05 * err)


def test_ekf_readiness_delay(af) -> None:
    w = World(af, ekf_delay_s=5.0)
    w.advance(4.9)
    assert not w.sensors.ekf_position_ok()
    w.advance(0.2)
    assert w.sensors.ekf_position_ok()
    st = w.sensors.estimated_state()
    assert st.pos_ned == pytest.approx(w.vehicle.state.pos_ned, abs=0.2)


def test_estimate_is_the_truth_but_for_position_attitude_and_rates(af) -> None:
    """Every other field of the estimate is the truth's (a field added to VehicleState must be
    carried over by Sensors.estimated_state, which spells the fields out for speed)."""
    import dataclasses

    w = World(af, seed=3)
    takeoff(w, 2.0, 6.0)
    truth, est = w.vehicle.state, w.sensors.estimated_state()
    noisy = {"pos_ned", "vel_ned", "rpy", "omega_body"}
    for f in dataclasses.fields(truth):
        a, b = getattr(truth, f.name), getattr(est, f.name)
        if f.name in noisy:
            assert np.all(np.isfinite(b)) and np.shape(a) == np.shape(b), f.name
        else:
            assert np.array_equal(a, b), f.name
    assert est.pos_ned is not truth.pos_ned and est.vel_ned is not truth.vel_ned


def test_estimate_noise_is_random_gauss_and_the_error_adds_as_numpy(af) -> None:
    """Sensors spells out random.Random.gauss's Box-Muller pairs and the estimate's sums in
    plain floats (the autopilot asks per message): the same draws as six gauss calls, in
    either phase of gauss's spare value, and the same sums as numpy's."""
    import random

    w = World(af, seed=5)
    takeoff(w, 2.0, 3.0)
    s = w.sensors
    a, g = s.att_noise, s.gyro_noise
    for odd in (False, True, False):
        ref = random.Random()
        ref.setstate(s._rng_imu.getstate())
        truth = w.vehicle.state
        e = np.array(s.position_error_ned())
        est = s.estimated_state()
        want = [ref.gauss(0.0, v) for v in (a, a, a, g, g, g)]
        assert list(est.rpy - truth.rpy) == pytest.approx(want[:3], abs=1e-12)
        assert np.array_equal(est.rpy, truth.rpy + np.array(want[:3]))
        assert np.array_equal(est.omega_body, truth.omega_body + np.array(want[3:]))
        assert np.array_equal(est.pos_ned, truth.pos_ned + e)
        assert s._rng_imu.getstate() == ref.getstate()
        if odd:   # leave gauss's spare value pending: the next sample starts with it
            s._rng_imu.gauss(0.0, 1.0)
        w.advance(0.05)


def test_panels_from_a_mission(af) -> None:
    m = load_mission(EXAMPLES / "rooftop-3.yaml")
    w = World.from_mission(m)
    assert w.origin == tuple(m.origin)
    assert [p.id for p in w.panels] == [p.id for p in m.panels]
    for wp, mp in zip(w.panels, m.panels):
        # a point on our surface is engineer D's surface point
        ours = wp.surface_point(0.3, 0.2)
        theirs = panel_surface_ned(mp.corner_ned_m, mp.azimuth_rad, mp.tilt_rad, 0.3, 0.2)
        assert ours == pytest.approx(theirs, abs=1e-9)
        x, y, h = wp.local(theirs)
        assert (x, y, h) == pytest.approx((0.3, 0.2, 0.0), abs=1e-9)
    # another home: the corners are re-expressed about it
    lat, lon, alt = m.origin
    w2 = World.from_mission(m, origin=(lat + 1e-5, lon, alt))
    assert w2.panels[0].corner_ned[0] == pytest.approx(w.panels[0].corner_ned[0] - 1.1, abs=0.01)
    with pytest.raises(ValueError, match="tilt"):
        Panel("bad", (0, 0, 0), 0.0, math.radians(95), 1.0, 1.0)


def test_brush_touches_a_panel_in_flight(af) -> None:
    w = World(af, gps_error_m=0.005, seed=2)
    takeoff(w, alt=2.0, seconds=8.0)
    b = np.array(w.arm.brush_ned)
    pan = Panel("P", corner_ned=(0, 0, 0), azimuth_rad=math.pi, tilt_rad=0.0, width_m=1.0,
                length_m=1.0)
    corner = b - pan.surface_point(0.5, 0.5, -0.01)  # the surface 1 cm above the brush
    w.add_panel(Panel("P", corner_ned=tuple(corner), azimuth_rad=math.pi, tilt_rad=0.0,
                      width_m=1.0, length_m=1.0))
    w.arm.brush_duty = 1.0
    fz = []
    for _ in range(200):
        w.step()
        fz.append(w.arm.contact_force_ned[2])
    assert w.arm.in_contact or max(-f for f in fz) > 0.4
    assert min(fz) < -0.4  # the panel pushes up on the brush (the holder's preload is 0.5 N)
    cp = w.arm.contact_path("P")
    assert cp["t"].size > 0 and np.all(np.abs(cp["x_s"] - 0.5) < 0.1)
    assert w.arm.coverage("P") > 0.0
    # the vehicle feels it: pushed up from where it hovered
    assert w.vehicle.state.pos_ned[2] < -2.0 + 0.05


# ---- faults ------------------------------------------------------------------------------------
def test_link_loss_and_mode_change_are_published_for_the_autopilot(af) -> None:
    w = World(af)
    w.advance(1.0)
    seen = []
    w.faults.subscribe(seen.append)
    w.faults.link_loss(2.0)
    assert w.faults.link_down()
    w.advance(2.1)
    assert not w.faults.link_down()
    assert w.faults.take_mode_change() is None
    w.faults.pilot_mode_change("loiter")
    assert w.faults.take_mode_change() == "LOITER"
    assert w.faults.take_mode_change() is None
    assert [e.kind for e in seen] == ["link_loss", "pilot_mode_change"]
    assert seen[0].t == pytest.approx(1.0)
    with pytest.raises(ValueError, match="duration"):
        w.faults.link_loss(0)


def test_low_battery(af) -> None:
    w = World(af)
    takeoff(w, seconds=3.0)
    v0 = w.vehicle.state.battery_v
    w.faults.low_battery(0.1)
    w.advance(0.5)
    st = w.vehicle.state
    assert st.battery_remaining < 0.11
    assert st.battery_v < v0 - 1.0


def test_gps_glitch_moves_the_vehicle_the_other_way(af) -> None:
    w = World(af, gps_error_m=0.01, seed=1)
    takeoff(w, seconds=6.0)
    p0 = w.vehicle.state.pos_ned.copy()
    lat0 = w.sensors.gps().lat_deg
    w.faults.gps_glitch(5.0, duration_s=8.0)
    w.advance(0.2)
    g = w.sensors.gps()
    assert geodetic_to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m, w.origin)[0] == pytest.approx(
        geodetic_to_ned(lat0, g.lon_deg, g.alt_amsl_m, w.origin)[0] + 5.0, abs=0.2)
    w.advance(7.0)
    assert w.vehicle.state.pos_ned[0] == pytest.approx(p0[0] - 5.0, abs=0.5)
    w.advance(10.0)  # glitch over: back on station
    assert w.vehicle.state.pos_ned[0] == pytest.approx(p0[0], abs=0.1)


def test_wind_gust_displaces_the_vehicle(af) -> None:
    w = World(af)
    takeoff(w, seconds=6.0)
    e0 = w.vehicle.state.pos_ned[1]
    w.faults.wind_gust((0.0, 10.0, 0.0), duration_s=2.0)
    peak = 0.0
    for _ in range(800):
        w.step()
        peak = max(peak, w.vehicle.state.pos_ned[1] - e0)
    assert peak > 0.1


def test_plant_faults_act_on_the_plant(af) -> None:
    w = World(af)
    s = w.arm.slider
    w.faults.slider_jam()
    s.duty = 1.0
    d0 = s.d
    w.advance(0.5)
    assert s.d == d0
    w.faults.slider_jam(active=False)
    w.advance(0.5)
    assert s.d > d0
    w.faults.encoder_dropout()
    c = s.counts()
    w.advance(0.5)
    assert s.counts() == c
    w.faults.limit_switch_stuck("end")
    assert s.at_end()
    w.faults.servo_stall("q1")
    assert w.arm.servos[0].stalled
    with pytest.raises(ValueError):
        w.faults.servo_stall(3)
    with pytest.raises(ValueError):
        w.faults.limit_switch_stuck("middle")
    counts = w.faults.counts()
    assert set(counts) == set(FAULT_KINDS)
    assert counts["slider_jam"] == 1 and counts["servo_stall"] == 1


def test_arm_motion_shifts_the_motor_imbalance_by_the_cog_of_eq1(af) -> None:
    """Couple A's CoG (1) to the flight controller: after the arm moves, the rotors hold the
    moment of the new composite CoG (static moment balance about the hexacopter centre)."""
    from mission.cog import cog_in_body

    w = World(af, gps_error_m=0.005, seed=9)
    takeoff(w, alt=3.0, seconds=8.0)
    q_new = servo_to_link(np.radians([125.0, 100.0]))
    for s, q in zip(w.arm.servos, q_new):
        s.command(float(q))
    w.advance(15.0)
    v = w.vehicle
    f = np.array(v.rotor_thrusts)
    x = np.array([p[0] for p in v.rotor_positions])
    p = cog_in_body(af, np.array(w.arm.q_a), w.arm.d_c)
    r_x = af.m_T * p[0] / v.mass  # composite CoG ahead of the hexacopter centre
    assert w.arm.q_a == pytest.approx(tuple(q_new), abs=1e-6)
    assert float(x @ f) == pytest.approx(r_x * v.mass * 9.80665, rel=0.03)
    assert abs(v.state.rpy[1]) < math.radians(0.5)
