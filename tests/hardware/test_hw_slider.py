"""The slider driver on gpiozero mock pins (real gpiozero pin logic): encoder direction and
scaling, switch debouncing, limit-switch cut-off, homing, the stall detector and safe close on
cancellation. Async tests run on the lockstep virtual-time loop (sim_bridge.clock)."""

from __future__ import annotations

import asyncio
import math

import pytest

pytest.importorskip("gpiozero")
from hardware.interfaces import DeviceFault, HardwareError, HomingError, Slider
from hardware.pi.slider import PiSlider, quadrature_delta
from helpers.hw_fakes import SliderRig, mock_factory, test_airframe, test_config
from mission.airframe import load_airframe
from sim_bridge.clock import run_lockstep


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def make(cfg=None, af=None, clock=None, pos=0.10):
    f = mock_factory()
    cfg = cfg or test_config()
    af = af or test_airframe()
    sl = PiSlider(cfg.slider, af, pin_factory=f, clock=clock or Clock())
    rig = SliderRig(f, cfg, af, pos)
    rig.step(0.0)
    return sl, rig, f, cfg


def motor_duty(f, cfg) -> float:
    s = cfg.slider
    if s.driver == "pwm_dir":
        mag = float(f.pin(s.pwm_pin).state)
        return -mag if f.pin(s.dir_pin).state else mag
    return float(f.pin(s.in1_pin).state) - float(f.pin(s.in2_pin).state)


# ---- encoder --------------------------------------------------------------------------------

def test_encoder_direction_and_scaling_paper_pulley():
    """One output revolution = 2π r_p = 2π · 6.4 mm = 40.21 mm of counterweight travel (II-F)."""
    af = load_airframe("f550")  # 1800 counts/rev
    sl, rig, _f, _ = make(af=af)
    assert isinstance(sl, Slider)
    p0 = sl.status().position_m
    rig.emit(af.slider.encoder_counts_per_rev)  # A leads B: d_c grows
    st = sl.status()
    assert st.counts == 1800
    assert st.position_m - p0 == pytest.approx(2 * math.pi * 0.0064, rel=1e-12)
    rig.emit(-900)  # B leads A: back half a turn
    assert sl.status().counts == 900
    assert sl.encoder_errors == 0
    sl.close()


def test_encoder_inverted_by_config():
    sl, rig, _, _ = make(cfg=test_config(invert_encoder=True))
    rig.emit(40)
    assert sl.status().counts == -40
    sl.close()


def test_quadrature_delta_table():
    assert [quadrature_delta(s, (s + 1) % 4) for s in range(4)] == [1, 1, 1, 1]
    assert [quadrature_delta(s, (s - 1) % 4) for s in range(4)] == [-1, -1, -1, -1]
    assert quadrature_delta(0, 2) is None and quadrature_delta(3, 3) == 0


# ---- switches -------------------------------------------------------------------------------

def test_switch_debounce():
    clk = Clock()
    sl, _rig, f, cfg = make(clock=clk)
    pin = f.pin(cfg.slider.start_switch_pin)
    assert not sl.status().at_start
    for _ in range(5):  # contact chatter, all within 1 ms
        pin.drive_low()
        clk.t += 0.0001
        pin.drive_high()
        clk.t += 0.0001
    pin.drive_low()
    clk.t += 0.004  # 4 ms < 5 ms debounce
    assert not sl.status().at_start
    clk.t += 0.0011
    assert sl.status().at_start
    pin.drive_high()  # a 2 ms bounce open is ignored
    clk.t += 0.002
    pin.drive_low()
    clk.t += 0.004
    assert sl.status().at_start
    pin.drive_high()
    clk.t += 0.006
    assert not sl.status().at_start
    sl.close()


def test_limit_switch_blocks_motion_into_it_and_cuts_the_motor_at_once():
    clk = Clock()
    sl, _rig, f, cfg = make(clock=clk)
    end = f.pin(cfg.slider.end_switch_pin)
    sl.drive(0.7)
    assert motor_duty(f, cfg) == pytest.approx(0.7)
    end.drive_low()  # the pin callback alone must stop it
    assert motor_duty(f, cfg) == 0.0
    clk.t += 0.01
    sl.drive(0.7)
    assert motor_duty(f, cfg) == 0.0 and sl.status().at_end
    sl.drive(-0.4)  # away from the switch is allowed
    assert motor_duty(f, cfg) == pytest.approx(-0.4)
    sl.close()


def test_two_pwm_driver_and_inverted_motor():
    cfg = test_config(driver="two_pwm", in1_pin=22, in2_pin=23, invert_motor=True)
    sl, _rig, f, _ = make(cfg=cfg)
    sl.drive(0.5)  # inverted: IN2 carries it
    assert float(f.pin(22).state) == 0.0 and float(f.pin(23).state) == pytest.approx(0.5)
    sl.drive(-0.3)
    assert float(f.pin(22).state) == pytest.approx(0.3)
    assert sl.status().duty == pytest.approx(-0.3)
    sl.close()


# ---- homing ---------------------------------------------------------------------------------

def run(coro):
    return run_lockstep(coro)


async def _homed(cfg, af, pos, reverse=False):
    loop = asyncio.get_running_loop()
    f = mock_factory()
    sl = PiSlider(cfg.slider, af, pin_factory=f, clock=loop.time)
    rig = SliderRig(f, cfg, af, pos)
    rig.reverse_wiring = reverse
    rig.step(0.0)
    task = asyncio.create_task(rig.run())
    try:
        t0 = loop.time()
        await sl.home(timeout_s=10.0)
        return sl, rig, f, loop.time() - t0
    finally:
        task.cancel()


def test_homing_zeroes_at_start_stop_and_backs_off():
    cfg, af = test_config(), test_airframe()

    async def main():
        sl, rig, f, dt = await _homed(cfg, af, 0.15)
        st = sl.status()
        assert st.homed and not st.at_start and st.duty == 0.0
        assert motor_duty(f, cfg) == 0.0
        lo = af.slider.d_c_min_m
        assert st.position_m == pytest.approx(lo + cfg.slider.homing_backoff_m,
                                              abs=2 * af.slider.metres_per_count)
        # the encoder now tells the true position (zero at the switch, to a count)
        assert st.position_m == pytest.approx(rig.pos, abs=2 * af.slider.metres_per_count)
        # 127 mm at 0.6 · 0.3 m/s plus 5 mm back: about 0.73 s
        assert dt == pytest.approx((0.15 - lo) / 0.18 + 0.005 / 0.18, rel=0.1)
        sl.close()

    run(main())


def test_homing_with_a_motor_wired_backwards_and_configured_so():
    cfg, af = test_config(invert_motor=True), test_airframe()

    async def main():
        sl, rig, _, _ = await _homed(cfg, af, 0.08, reverse=True)
        assert sl.status().homed
        assert rig.pos == pytest.approx(af.slider.d_c_min_m + 0.005, abs=0.001)
        sl.close()

    run(main())


def test_homing_when_starting_on_the_switch():
    cfg, af = test_config(), test_airframe()

    async def main():
        sl, _rig, _, _ = await _homed(cfg, af, af.slider.d_c_min_m - 0.0005)
        assert sl.status().homed and not sl.status().at_start
        sl.close()

    run(main())


def test_homing_timeout_leaves_motor_off():
    cfg, af = test_config(), test_airframe()

    async def main():
        loop = asyncio.get_running_loop()
        f = mock_factory()
        sl = PiSlider(cfg.slider, af, pin_factory=f, clock=loop.time)
        rig = SliderRig(f, cfg, af, 0.3)
        task = asyncio.create_task(rig.run())
        with pytest.raises(HomingError, match="homing timeout") as ei:
            await sl.home(timeout_s=0.2)
        task.cancel()
        assert ei.value.device == "slider"
        assert motor_duty(f, cfg) == 0.0 and not sl.status().homed
        sl.close()

    run(main())


def test_homing_with_a_jammed_belt_reports_the_stall():
    cfg, af = test_config(stall_timeout_ms=100), test_airframe()

    async def main():
        loop = asyncio.get_running_loop()
        f = mock_factory()
        sl = PiSlider(cfg.slider, af, pin_factory=f, clock=loop.time)
        rig = SliderRig(f, cfg, af, 0.2)
        rig.jam = True
        task = asyncio.create_task(rig.run())
        t0 = loop.time()
        with pytest.raises(HomingError, match="stalled"):
            await sl.home(timeout_s=10.0)
        assert loop.time() - t0 == pytest.approx(0.1, abs=0.01)
        task.cancel()
        assert motor_duty(f, cfg) == 0.0
        sl.close()

    run(main())


async def _homing_under_way(cfg, af):
    """A slider 0.3 m out, its rig running and home() 0.1 s into driving towards the start."""
    loop = asyncio.get_running_loop()
    f = mock_factory()
    sl = PiSlider(cfg.slider, af, pin_factory=f, clock=loop.time)
    rig = SliderRig(f, cfg, af, 0.3)
    rtask = asyncio.create_task(rig.run())
    home = asyncio.create_task(sl.home(timeout_s=10.0))
    await asyncio.sleep(0.1)
    assert motor_duty(f, cfg) < 0  # it was driving towards the start
    return f, sl, rig, rtask, home


def test_cancelled_homing_leaves_motor_off():
    cfg, af = test_config(), test_airframe()

    async def main():
        f, sl, rig, rtask, home = await _homing_under_way(cfg, af)
        home.cancel()
        with pytest.raises(asyncio.CancelledError):
            await home
        assert motor_duty(f, cfg) == 0.0
        p = rig.pos
        await asyncio.sleep(0.1)
        assert rig.pos == p  # and stays stopped
        rtask.cancel()
        sl.close()

    run(main())


# ---- stall detector -------------------------------------------------------------------------

def test_stall_detector_latches_cuts_motor_and_raises():
    clk = Clock()
    cfg = test_config(stall_timeout_ms=300)
    sl, rig, f, _ = make(cfg=cfg, clock=clk)
    rig.jam = True
    sl.drive(0.5)
    for _ in range(14):  # 280 ms of a control loop at 50 Hz: not yet
        clk.t += 0.02
        rig.step(0.02)
        sl.drive(0.5)
    assert sl.fault is None and motor_duty(f, cfg) == pytest.approx(0.5)
    clk.t += 0.03
    st = sl.status()
    assert sl.fault is not None and sl.fault.kind == "stall"
    assert st.duty == 0.0 and motor_duty(f, cfg) == 0.0
    with pytest.raises(DeviceFault, match="stall"):
        sl.drive(0.5)
    sl.drive(0.0)  # stopping is always allowed
    sl.clear_fault()
    rig.jam = False
    sl.drive(0.5)
    assert motor_duty(f, cfg) == pytest.approx(0.5)
    sl.close()


def test_moving_slider_and_low_duty_are_not_stalls():
    clk = Clock()
    cfg = test_config(stall_timeout_ms=100)
    sl, rig, _f, _ = make(cfg=cfg, clock=clk, pos=0.05)
    sl.drive(0.5)
    for _ in range(100):  # 1 s of motion with counts arriving
        clk.t += 0.01
        rig.step(0.01)
        sl.drive(0.5)
    assert sl.fault is None and rig.pos > 0.15
    rig.jam = True
    sl.drive(0.1)  # below stall_min_duty the gear motor may legitimately stand still
    for _ in range(50):
        clk.t += 0.01
        sl.drive(0.1)
    assert sl.fault is None
    sl.close()


def test_dead_encoder_is_a_stall_too():
    clk = Clock()
    sl, rig, f, cfg = make(cfg=test_config(stall_timeout_ms=100), clock=clk)
    rig.encoder_dead = True
    sl.drive(-0.8)
    for _ in range(15):
        clk.t += 0.01
        rig.step(0.01)
    sl.status()
    assert sl.fault is not None and motor_duty(f, cfg) == 0.0
    sl.close()


# ---- close ----------------------------------------------------------------------------------

def test_close_motor_off_pins_released_idempotent():
    sl, _rig, f, cfg = make()
    sl.drive(0.6)
    sl.close()
    sl.close()
    assert f.pin(cfg.slider.pwm_pin).state == 0
    assert f.pin(cfg.slider.pwm_pin).function == "input"  # released
    with pytest.raises(HardwareError, match="after close"):
        sl.drive(0.1)
    # the pins are free again
    again = PiSlider(cfg.slider, test_airframe(), pin_factory=f, clock=Clock())
    again.close()


def test_failed_open_releases_what_it_took():
    f = mock_factory()
    cfg = test_config()
    from gpiozero import DigitalInputDevice

    blocker = DigitalInputDevice(cfg.slider.end_switch_pin, pin_factory=f)
    with pytest.raises(HardwareError, match="cannot open its pins"):
        PiSlider(cfg.slider, test_airframe(), pin_factory=f, clock=Clock())
    blocker.close()
    sl = PiSlider(cfg.slider, test_airframe(), pin_factory=f, clock=Clock())  # nothing leaked
    sl.close()


def test_close_while_homing_stops_the_homing_and_the_motor():
    cfg, af = test_config(), test_airframe()

    async def main():
        _f, sl, rig, rtask, home = await _homing_under_way(cfg, af)
        sl.close()
        with pytest.raises(HomingError, match="closed while homing"):
            await home
        p = rig.pos
        await asyncio.sleep(0.2)
        assert rig.pos == p  # the loop did not drive the motor again after close()
        rtask.cancel()

    run(main())
