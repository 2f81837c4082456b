"""Press control on the holder's compression (issue 17), closed through the simulator's arm
plant: the real contact model (bristles in series with the f550's 100 mm spring holder) and
the simulated travel sensor, the base moved along the normal by the controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.press import PressController, PressError
from hardware.interfaces import HolderSample
from sim_bridge.world import Panel
from tests.helpers.holder_rig import LEVEL as level
from tests.helpers.holder_rig import holder_rig


@pytest.mark.parametrize("panel_error_m", [0.0, 0.03, -0.03])
def test_holder_held_in_the_middle_half_against_a_misplaced_panel_and_a_wandering_vehicle(
        panel_error_m):
    hw, sa, clock = holder_rig()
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


class _MidTravel:
    """A holder that reads mid travel: the press loop's shift stays 0 (the tests below are
    about the arm's correction, not the press)."""

    travel_m = 0.1

    def read(self) -> HolderSample:
        return HolderSample(0.0, 0.05, 1.0)


def _arm_with_offset(offset_along_m: float, press_panels: set[str]):
    """An ArmController on the f550 whose vehicle is measured ``offset_along_m`` ahead of its
    station along the stroke, a press loop on ``press_panels``, the context on panel P."""
    from companion.contracts import ArmContext, Phase, Station
    from companion.laws import make_law
    from companion.loops import ArmController
    from companion.press import PressLoop
    from mission.kinematics import inverse_kinematics
    from sim_bridge.sim_hw import standalone_sim_hardware
    from tests.helpers.port_fakes import OffsetVehicle

    hw = standalone_sim_hardware()
    af = hw.holder.standalone.arm.af
    target = np.array([5.0, 3.0, -1.0])
    arm = ArmController(af, hw, OffsetVehicle(np.array([offset_along_m, 0.0, 0.0])),
                        law=make_law("static", af))
    arm.press = PressLoop(_MidTravel(), lambda pid: 0.05, press_panels)
    arm.set_context(ArmContext(Phase.CLEAN, "P", "1/1", True))
    ik = inverse_kinematics(af, np.array([0.45, 0.20]))
    q_plan = np.asarray(ik.q[int(np.argmax(ik.ok)), :2], float)
    arm.set_station(Station(target, 0.0, math.radians(20), q_plan))
    arm.vehicle.sp = target.copy()    # on the station's set-point, measured bias off it
    return arm, hw, q_plan


def test_a_correction_over_the_joint_bound_is_held_at_the_bound():
    """A measured error asking more than max_joint_correction: the arm goes as far as the
    bound allows, on a press-controlled (scanned) panel and on any other (it used to drop the
    whole correction: the holder then left mid travel over 30-90 % of the tiny flight's
    strokes, and unscanned panels and the reference flight hit the same cliff)."""
    for panels in ({"P"}, set()):
        arm, hw, q_plan = _arm_with_offset(0.07, panels)
        for _ in range(600):    # 12 s at 50 Hz: the along-track low-pass has settled
            q = arm._pose_corrected(q_plan, True)
        big = float(np.max(np.abs(q - q_plan)))
        assert big == pytest.approx(arm.max_joint_correction, abs=2e-3), (panels, big)
        hw.close()
    # the premise: this error asks more than the bound
    arm, hw, q_plan = _arm_with_offset(0.07, {"P"})
    arm.max_joint_correction = 10.0
    for _ in range(600):
        q = arm._pose_corrected(q_plan, True)
    assert float(np.max(np.abs(q - q_plan))) > 0.17
    hw.close()


def test_the_arm_settles_onto_the_corrected_start_of_a_press_controlled_stroke():
    """With the station set and the arm holding (the settle before a stroke), a
    press-controlled panel's start point is held against the measured error; the holder's
    figures count only the stroke itself; an unscanned panel's hold is left alone."""
    for panels, moves in (({"P"}, True), (set(), False)):
        arm, hw, q_plan = _arm_with_offset(0.03, panels)
        arm.q_cmd = q_plan.copy()
        for k in range(300):
            arm._servo_targets(k * 0.02, True)
        moved = float(np.max(np.abs(arm.q_cmd - q_plan)))
        assert (moved > 0.02) == moves, moved
        arm.press.end_stroke()
        assert arm.press.strokes == []     # the settle is not the stroke
        hw.close()
