"""The simulated hardware backend (sim_bridge.sim_hw) driving the plant through hardware.interfaces,
in lockstep time, with the faults acting through it."""

from __future__ import annotations

import asyncio
import math

import pytest

from hardware.interfaces import (
    Brush,
    DeviceFault,
    HardwareError,
    HomingError,
    Imu,
    JointServo,
    Slider,
    closing_all,
)
from mission.airframe import load_airframe
from sim_bridge.clock import run_lockstep
from sim_bridge.sim_hw import sim_hardware, standalone_sim_hardware
from sim_bridge.world import World


@pytest.fixture(scope="module")
def af():
    return load_airframe("f550")


def in_world(coro_fn, **world_kw):
    """Run ``coro_fn(world, hw)`` in lockstep with the world stepping underneath."""

    async def main():
        world = World(**world_kw)
        hw = sim_hardware(world)
        task = asyncio.create_task(world.run())
        try:
            return await coro_fn(world, hw)
        finally:
            task.cancel()

    return run_lockstep(main())


def test_devices_satisfy_the_interfaces(af) -> None:
    world = World(af)
    hw = sim_hardware(world)
    assert all(isinstance(s, JointServo) for s in hw.servos)
    assert isinstance(hw.slider, Slider) and isinstance(hw.brush, Brush)
    assert isinstance(hw.imu, Imu)
    sa = standalone_sim_hardware(af, clock=lambda: 0.0)
    assert isinstance(sa.slider, Slider) and sa.imu is None


def test_homing_zeroes_at_the_start_switch_and_backs_off(af) -> None:
    async def body(world, hw):
        st = hw.slider.status()
        assert not st.homed
        t0 = asyncio.get_running_loop().time()
        await hw.slider.home(timeout_s=30)
        dt = asyncio.get_running_loop().time() - t0
        return hw.slider.status(), world.arm.slider.d, dt

    st, d_true, dt = in_world(body)
    s = af.slider
    assert st.homed and not st.at_start and st.duty == 0.0
    # the encoder reads the true position to a count or two
    assert st.position_m == pytest.approx(d_true, abs=3 * s.metres_per_count)
    assert st.position_m == pytest.approx(s.d_c_min_m + 0.005, abs=0.0005)
    # from 75 mm to the start at 60 % duty of a ~13 mm/s motor takes seconds, not hours
    assert 3.0 < dt < 15.0


def test_limit_switch_stops_the_driven_slider(af) -> None:
    async def body(world, hw):
        hw.slider.drive(1.0)
        await asyncio.sleep(40.0)
        st_end, d_end = hw.slider.status(), world.arm.slider.d
        hw.slider.drive(1.0)  # into the pressed switch: refused
        d_refused = hw.slider.status().duty
        hw.slider.drive(-1.0)
        await asyncio.sleep(1.0)
        return st_end, d_refused, hw.slider.status(), d_end

    st_end, refused, st_back, d = in_world(body, d_c0=0.35)
    assert st_end.at_end and st_end.duty == 0.0
    # cut within a physics step of the switch (13 mm/s · 2.5 ms) plus the coast of the ~4 ms
    # mechanical time constant: a tenth of a millimetre, far short of the hard stop 2 mm on
    assert af.slider.d_c_max_m <= d < af.slider.d_c_max_m + 3e-4
    assert refused == 0.0
    assert not st_back.at_end and st_back.duty == -1.0


def test_encoder_counts_scale_to_metres(af) -> None:
    async def body(world, hw):
        hw.slider.drive(0.8)
        s0, d0 = hw.slider.status(), world.arm.slider.d
        await asyncio.sleep(3.0)
        s1, d1 = hw.slider.status(), world.arm.slider.d
        hw.slider.drive(0.0)
        return s0, d0, s1, d1

    s0, d0, s1, d1 = in_world(body)
    mpc = af.slider.metres_per_count
    assert (s1.counts - s0.counts) * mpc == pytest.approx(d1 - d0, abs=mpc)
    assert s1.position_m - s0.position_m == pytest.approx(d1 - d0, abs=mpc)
    assert d1 - d0 > 0.02  # it moved: positive duty, d_c up


def test_prehomed_slider_reads_the_true_position(af) -> None:
    world = World(af, d_c0=0.12)
    hw = sim_hardware(world, prehomed=True)
    st = hw.slider.status()
    assert st.homed
    assert st.position_m == pytest.approx(0.12, abs=af.slider.metres_per_count)


def test_servo_rate_limit_and_plant_following(af) -> None:
    async def body(world, hw):
        s = hw.servos[0]
        assert math.isnan(s.commanded_angle())
        q0 = world.arm.servos[0].q
        s.set_angle(q0)
        s.set_speed_limit(1.0)
        for _ in range(50):
            await asyncio.sleep(0.01)
            s.set_angle(q0 + 1.0)
        cmd = s.commanded_angle()
        await asyncio.sleep(0.3)
        return q0, cmd, world.arm.servos[0].q, s.set_angle(10.0)

    q0, cmd, q_plant, clamped = in_world(body)
    assert cmd - q0 == pytest.approx(0.5, abs=0.011)
    assert q_plant == pytest.approx(cmd, abs=1e-3)
    assert clamped < math.pi + 1e-9  # clamped into the joint range, and rate limited
    with pytest.raises(HardwareError, match="speed limit"):
        sim_hardware(World(af)).servos[0].set_speed_limit(0.0)


def test_imu_and_brush(af) -> None:
    async def body(world, hw):
        await asyncio.sleep(0.5)
        s = hw.imu.read()
        hw.brush.set_duty(0.7)
        await asyncio.sleep(0.1)
        return s, world.vehicle.state.rpy.copy(), hw.brush.duty(), world.arm.electrical_power_w

    s, rpy, duty, p = in_world(body)
    assert s.t == pytest.approx(0.5, abs=0.003)
    assert s.pitch == pytest.approx(rpy[1], abs=0.01)
    assert duty == 0.7
    assert p == pytest.approx(2 * af.servo.power_w + 0.7 * af.brush.motor_power_w)


def test_close_leaves_the_machine_safe(af) -> None:
    world = World(af)
    hw = sim_hardware(world)
    with closing_all(hw):
        hw.brush.set_duty(1.0)
        hw.slider.drive(0.5)
    assert world.arm.brush_duty == 0.0 and world.arm.slider.duty == 0.0
    hw.close()  # twice is fine
    with pytest.raises(HardwareError):
        hw.slider.drive(0.3)
    with pytest.raises(HardwareError):
        hw.servos[0].set_angle(1.0)


# ---- faults act through the backend ------------------------------------------------------
def test_slider_jam_trips_the_stall_detector(af) -> None:
    async def body(world, hw):
        world.faults.slider_jam()
        hw.slider.drive(0.8)
        d0 = world.arm.slider.d
        await asyncio.sleep(0.6)
        hw.slider.status()
        with pytest.raises(DeviceFault, match="stall"):
            hw.slider.drive(0.8)
        return d0, world.arm.slider.d, hw.slider.status().duty

    d0, d1, duty = in_world(body)
    assert d1 == d0 and duty == 0.0


def test_encoder_dropout_freezes_counts_and_trips_the_stall_detector(af) -> None:
    async def body(world, hw):
        hw.slider.drive(0.8)
        await asyncio.sleep(0.5)
        world.faults.encoder_dropout()
        c0, d0 = hw.slider.status().counts, world.arm.slider.d
        await asyncio.sleep(0.3)
        c1, d1 = hw.slider.status().counts, world.arm.slider.d
        await asyncio.sleep(0.3)
        st = hw.slider.status()
        return c0, c1, d0, d1, st, hw.slider.fault

    c0, c1, d0, d1, st, fault = in_world(body)
    assert c1 == c0 and d1 > d0 + 0.002  # it moved, the encoder did not see it
    assert fault is not None and fault.kind == "stall" and st.duty == 0.0


def test_stuck_limit_switch(af) -> None:
    async def body(world, hw):
        world.faults.limit_switch_stuck("start")
        st = hw.slider.status()
        hw.slider.drive(-0.8)
        refused = hw.slider.status().duty
        world.faults.limit_switch_stuck("start", active=False)
        world.faults.limit_switch_stuck("end", pressed=False)
        hw.slider.drive(1.0)
        await asyncio.sleep(40.0)
        return st, refused, world.arm.slider.d

    st, refused, d = in_world(body, d_c0=0.3)
    assert st.at_start and refused == 0.0
    # a switch that never closes lets the counterweight hit the hard stop
    assert d == pytest.approx(af.slider.d_c_max_m + 0.002)


def test_homing_times_out_with_a_dead_start_switch(af) -> None:
    async def body(world, hw):
        world.faults.limit_switch_stuck("start", pressed=False)
        with pytest.raises(HomingError):
            await hw.slider.home(timeout_s=10.0)
        return hw.slider.status().duty

    assert in_world(body) == 0.0


def test_servo_stall(af) -> None:
    async def body(world, hw):
        s = hw.servos[1]
        q0 = world.arm.servos[1].q
        s.set_speed_limit(5.0)
        world.faults.servo_stall(2)
        for _ in range(30):
            s.set_angle(q0 - 0.5)
            await asyncio.sleep(0.01)
        return q0, s.commanded_angle(), world.arm.servos[1].q, world.arm.q_a

    q0, cmd, q, _ = in_world(body)
    assert cmd == pytest.approx(q0 - 0.5) and q == q0


def test_standalone_backend_runs_on_the_loop_clock(af) -> None:
    async def main():
        hw = standalone_sim_hardware(af)
        sa = hw.slider.standalone
        await hw.slider.home(timeout_s=30)
        st = hw.slider.status()
        hw.servos[0].set_angle(sa.arm.servos[0].q)
        hw.servos[0].set_angle(sa.arm.servos[0].q + 0.3)
        await asyncio.sleep(1.0)
        hw.servos[0].set_angle(sa.arm.servos[0].q + 0.3)
        await asyncio.sleep(1.0)
        hw.slider.status()
        sa.set_attitude(0.0, math.radians(5.0))
        sa.faults.slider_jam()
        hw.slider.drive(0.9)
        d0 = sa.arm.slider.d
        await asyncio.sleep(0.2)
        hw.slider.status()
        return st, sa.arm.t, asyncio.get_running_loop().time(), d0, sa.arm.slider.d

    st, t_arm, t_loop, d0, d1 = run_lockstep(main())
    assert st.homed and st.position_m == pytest.approx(af.slider.d_c_min_m + 0.005, abs=5e-4)
    assert t_arm == pytest.approx(t_loop, abs=0.003)
    assert d1 == d0
