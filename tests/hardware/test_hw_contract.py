"""The interface contract of hardware.interfaces, checked on every backend with the same tests:

- ``pi``: the Raspberry Pi drivers on gpiozero mock pins and fake I2C chips, the slider rig
  moving at the paper's 13.4 mm/s no-load speed;
- ``sim``: ``sim_bridge.sim_hw.standalone_sim_hardware`` (engineer B2), the arm plant on its own;
- ``sim-world``: ``sim_bridge.sim_hw.sim_hardware`` on a running ``World`` (plant and sensors
  stepped by the world, IMU included).

Everything runs on the lockstep virtual-time loop, the backends take their time from it.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import Awaitable, Callable

import pytest

pytest.importorskip("gpiozero")
from hardware.config import load_hardware_config
from hardware.factory import open_hardware
from hardware.interfaces import (
    Brush,
    DeviceFault,
    HardwareSet,
    Imu,
    ImuSample,
    JointServo,
    Slider,
    SliderStatus,
    closing_all,
)
from helpers.hw_fakes import (
    Bno055Model,
    FakeI2C,
    Pca9685Model,
    SliderRig,
    mock_factory,
    no_sleep_bno055,
)
from mission.airframe import load_airframe
from sim_bridge.clock import run_lockstep
from sim_bridge.sim_hw import sim_hardware, standalone_sim_hardware
from sim_bridge.world import World

AF = load_airframe("f550")
D_MIN, D_MAX = AF.slider.d_c_min_m, AF.slider.d_c_max_m
V_MAX = AF.slider.max_speed_m_s


# (devices, stop the backend's plant, the backend's clock, inject a plant fault by name)
Opened = tuple[HardwareSet, Callable[[], None], Callable[[], float], Callable[[str], None]]


async def _open_pi() -> Opened:
    loop = asyncio.get_running_loop()
    f = mock_factory()
    cfg = load_hardware_config()
    bno = Bno055Model()
    bno.quat = (math.cos(0.05), 0.0, math.sin(0.05), 0.0)  # 5.7° right wing down
    hw = open_hardware(cfg, AF, "pi", pin_factory=f, i2c=FakeI2C(Pca9685Model(), bno),
                       clock=loop.time)
    rig = SliderRig(f, cfg, AF, AF.slider.d_c_initial_m, v_full=V_MAX)
    task = asyncio.create_task(rig.run(0.002))

    def inject(kind: str) -> None:
        setattr(rig, {"encoder_dropout": "encoder_dead", "slider_jam": "jam"}[kind], True)

    return hw, task.cancel, loop.time, inject


async def _open_sim() -> Opened:
    hw = standalone_sim_hardware(AF)
    faults = hw.slider.standalone.faults  # type: ignore[attr-defined]
    return (hw, lambda: None, asyncio.get_running_loop().time,
            lambda kind: getattr(faults, kind)())


async def _open_sim_world() -> Opened:
    world = World(AF, seed=1)
    task = asyncio.create_task(world.run())
    await asyncio.sleep(0)
    # the world's clock runs in physics batches: rate limits hold on it, not on loop.time()
    return (sim_hardware(world), task.cancel, lambda: world.t,
            lambda kind: getattr(world.faults, kind)())


BACKENDS = {"pi": _open_pi, "sim": _open_sim, "sim-world": _open_sim_world}


@pytest.fixture(params=sorted(BACKENDS))
def backend(request) -> Callable[[Callable[[HardwareSet], Awaitable[None]]], None]:
    """Runs ``body(hw)`` on the lockstep loop with the backend's devices, closing them after."""
    no_sleep_bno055(request.getfixturevalue("monkeypatch"))
    opener = BACKENDS[request.param]

    def run(body):
        async def main():
            hw, stop, clock, inject = await opener()
            CLOCK[0] = clock
            INJECT[0] = inject
            try:
                with closing_all(hw):
                    await body(hw)
            finally:
                stop()

        run_lockstep(main())

    return run


CLOCK: list[Callable[[], float]] = [lambda: 0.0]  # the running backend's clock
INJECT: list[Callable[[str], None]] = [lambda kind: None]  # the running backend's fault hook


async def stream(servo, q: float, seconds: float, dt: float = 0.02) -> list[tuple[float, float]]:
    """Stream set-points for ``seconds``; (backend clock, returned angle) pairs."""
    loop = asyncio.get_running_loop()
    out = []
    end = loop.time() + seconds
    while loop.time() < end:
        q_cmd = servo.set_angle(q)
        out.append((CLOCK[0](), q_cmd))
        await asyncio.sleep(dt)
    return out


async def drive_for(slider, duty: float, seconds: float) -> SliderStatus:
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    while loop.time() < end:
        slider.drive(duty)
        await asyncio.sleep(0.01)
    return slider.status()


def test_devices_satisfy_the_protocols(backend):
    async def body(hw):
        assert len(hw.servos) == 2 and all(isinstance(s, JointServo) for s in hw.servos)
        assert isinstance(hw.slider, Slider) and isinstance(hw.brush, Brush)
        assert hw.imu is None or isinstance(hw.imu, Imu)
        names = [d.name for d in hw.devices()]
        assert all(names) and len(set(names)) == len(names)

    backend(body)


def test_servo_clamped_to_A1_and_rate_limited(backend):
    async def body(hw):
        for i, s in enumerate(hw.servos):
            lo = float(AF.q_min[i])
            hi = lo + AF.q_r
            s.set_speed_limit(math.radians(90))
            await stream(s, math.radians(80), 2.0)
            assert s.commanded_angle() == pytest.approx(math.radians(80))
            s.set_speed_limit(math.radians(45))
            trace = await stream(s, 10.0, 3.0)  # far beyond the range
            qs = [q for _, q in trace]
            assert all(lo - 1e-12 <= q <= hi + 1e-12 for q in qs)
            for (t0, q0), (t1, q1) in itertools.pairwise(trace):
                assert abs(q1 - q0) <= math.radians(45) * (t1 - t0) + 1e-9
            assert qs[-1] == pytest.approx(hi)
            assert s.commanded_angle() == qs[-1]
            trace = await stream(s, -10.0, 5.0)
            assert trace[-1][1] == pytest.approx(lo)

    backend(body)


def test_slider_direction_homing_and_limits(backend):
    async def body(hw):
        sl = hw.slider
        await sl.home(timeout_s=60.0)
        st = sl.status()
        assert st.homed and st.duty == 0.0 and not st.at_start
        assert D_MIN <= st.position_m <= D_MIN + 0.02
        up = await drive_for(sl, 0.6, 2.0)
        assert up.position_m - st.position_m == pytest.approx(0.6 * V_MAX * 2.0, rel=0.35)
        assert up.counts > st.counts and up.duty == pytest.approx(0.6)
        down = await drive_for(sl, -0.6, 1.0)
        assert down.position_m < up.position_m and down.counts < up.counts
        # into the start switch: it stops there and refuses to go further
        end = await drive_for(sl, -1.0, (down.position_m - D_MIN) / V_MAX + 1.5)
        assert end.at_start and end.duty == 0.0
        assert end.position_m == pytest.approx(D_MIN, abs=0.003)
        sl.drive(5.0)
        assert abs(sl.status().duty) <= 1.0
        sl.drive(0.0)

    backend(body)


def test_cancelled_homing_leaves_the_motor_off(backend):
    async def body(hw):
        sl = hw.slider
        task = asyncio.create_task(sl.home(timeout_s=60.0))
        await asyncio.sleep(0.3)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert sl.status().duty == 0.0
        p = sl.status().position_m
        await asyncio.sleep(0.5)
        assert sl.status().position_m == pytest.approx(p, abs=1e-4)

    backend(body)


def test_imu_samples_are_timestamped_on_the_loop_clock(backend):
    async def body(hw):
        if hw.imu is None:
            pytest.skip("backend without IMU")
        await asyncio.sleep(0.5)
        s = hw.imu.read()
        loop = asyncio.get_running_loop()
        assert isinstance(s, ImuSample)
        assert abs(loop.time() - s.t) <= 0.01
        assert all(math.isfinite(v) for v in (s.roll, s.pitch, s.yaw))
        assert all(math.isfinite(v) for v in (s.roll_rate, s.pitch_rate, s.yaw_rate))
        assert isinstance(s.calibrated, bool)
        assert -math.pi <= s.roll <= math.pi and -math.pi / 2 <= s.pitch <= math.pi / 2

    backend(body)


def test_brush_duty_and_clipping(backend):
    async def body(hw):
        b = hw.brush
        b.set_duty(0.4)
        assert b.duty() == pytest.approx(0.4)
        b.set_duty(3.0)
        assert b.duty() == pytest.approx(1.0)
        b.set_duty(-1.0)
        assert b.duty() == 0.0

    backend(body)


def test_close_on_cancellation_is_safe_and_idempotent(backend):
    async def body(hw):
        async def work():
            with closing_all(hw):
                hw.brush.set_duty(0.8)
                for s in hw.servos:
                    s.set_angle(math.radians(85))
                while True:
                    hw.slider.drive(0.7)
                    await asyncio.sleep(0.01)

        task = asyncio.create_task(work())
        await asyncio.sleep(0.5)
        held = [s.commanded_angle() for s in hw.servos]
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert hw.brush.duty() == 0.0
        assert hw.slider.status().duty == 0.0
        assert [s.commanded_angle() for s in hw.servos] == held  # servos hold
        hw.close()  # a second close (closing_all of the fixture makes a third)

    backend(body)


@pytest.mark.parametrize("fault", ["encoder_dropout", "slider_jam"])
def test_driven_slider_without_encoder_counts_is_a_stall_fault(backend, fault):
    # issue 5: "an encoder that stops counting while the motor is driven is reported as a fault"
    async def body(hw):
        sl = hw.slider
        await sl.home(timeout_s=60.0)
        await drive_for(sl, 0.8, 0.5)
        INJECT[0](fault)
        loop = asyncio.get_running_loop()
        end = loop.time() + 3.0
        raised = None
        while loop.time() < end and raised is None:
            try:
                sl.drive(0.8)
            except DeviceFault as exc:
                raised = exc
            await asyncio.sleep(0.01)
        assert raised is not None, "no fault reported"
        assert raised.kind == "stall" and raised.device == sl.name
        assert sl.status().duty == 0.0                       # the motor was cut
        with pytest.raises(DeviceFault):                     # and stays latched
            sl.drive(0.5)
        assert sl.status().duty == 0.0

    backend(body)


def test_close_on_an_exception_is_safe(backend):
    async def body(hw):
        with pytest.raises(RuntimeError, match="boom"), closing_all(hw):
            hw.brush.set_duty(0.8)
            for s in hw.servos:
                s.set_angle(math.radians(85))
            hw.slider.drive(-0.7)
            await asyncio.sleep(0.1)
            raise RuntimeError("boom")
        assert hw.brush.duty() == 0.0 and hw.slider.status().duty == 0.0

    backend(body)

