"""Press control on the holder's compression (issue 17), closed through the simulator's arm
plant: the real contact model (bristles in series with the f550's 100 mm spring holder) and
the simulated travel sensor, the base moved along the normal by the controller."""

from __future__ import annotations

import math

import pytest

from companion.press import PressController, PressError
from hardware.interfaces import HolderSample
from sim_bridge.sim_hw import standalone_sim_hardware
from sim_bridge.world import Panel


class _Clock:
    t = 0.0

    def __call__(self):
        return self.t


def _rig():
    clock = _Clock()
    hw = standalone_sim_hardware(clock=clock)
    sa = hw.holder.standalone
    level = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
    sa.arm.base_pose = ((0.0, 0.0, -1.0), level)
    sa.sync()
    clock.t = 0.5
    sa.sync()
    b = sa.arm.brush_ned
    # a level panel exactly at the brush point (the plan's surface), big enough
    sa.arm.add_panel(Panel("P", (b[0] - 1.0, b[1] - 1.0, b[2]), math.pi, 0.0, 2.0, 2.0))
    return hw, sa, clock, level


@pytest.mark.parametrize("panel_error_m", [0.0, 0.03, -0.03])
def test_holder_held_in_the_middle_half_against_a_misplaced_panel_and_a_wandering_vehicle(
        panel_error_m):
    hw, sa, clock, level = _rig()
    af = sa.arm.af
    ctl = PressController(travel_m=hw.holder.travel_m, initial_offset_m=af.brush.nominal_press_m)
    p = sa.arm.panels[0]
    # the panel is panel_error_m higher (+) or lower than planned
    sa.arm.panels[0] = Panel(p.id, (p.corner_ned[0], p.corner_ned[1],
                                    p.corner_ned[2] - panel_error_m),
                             p.azimuth_rad, p.tilt_rad, p.width_m, p.length_m)
    dt, inside, n = 0.02, 0, 0
    for k in range(1500):                     # 30 s at 50 Hz
        t = 0.5 + k * dt
        wander = 0.01 * math.sin(2 * math.pi * t / 7.0)   # the vehicle's height, ±1 cm
        clock.t = t
        s = hw.holder.read()
        off = ctl.update(s, dt)
        sa.arm.base_pose = ((0.0, 0.0, -1.0 + off + wander), level)
        if t > 5.0:                           # after the first contact settles
            n += 1
            inside += ctl.in_middle_half(s)
    assert inside / n >= 0.95, inside / n     # issue 17: >= 95 % of the stroke
    # (measured without control, kp = ki = 0: 100 %, 41 % and 32 % for 0, +3 and -3 cm)
    assert abs(hw.holder.read().compression_m - ctl.target_m) < 0.015


def test_no_contact_or_a_broken_sensor_freezes_the_offset():
    ctl = PressController(travel_m=0.1, initial_offset_m=0.05, lost_after_s=0.2)
    for _ in range(20):                       # 0.4 s of no contact: pushes in, then stops
        ctl.update(HolderSample(0.0, 0.0, 0.0), 0.02)
    frozen = ctl.offset_m
    assert frozen > 0.05
    for _ in range(50):
        assert ctl.update(HolderSample(0.0, 0.0, 0.0), 0.02) == frozen
    assert ctl.update(HolderSample(0.0, 0.09, 1.4, valid=False), 0.02) == frozen
    # the rate limit: 5 cm/s
    ctl2 = PressController(travel_m=0.1, initial_offset_m=0.05)
    ctl2.update(HolderSample(0.0, 0.1, 1.5), 0.02)
    assert ctl2.offset_m == pytest.approx(0.05 - 0.001)


def test_settings_are_checked():
    with pytest.raises(PressError):
        PressController(travel_m=0.0)
    with pytest.raises(PressError):
        PressController(travel_m=0.1, target_m=0.2)
