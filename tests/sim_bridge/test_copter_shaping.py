"""GUIDED's target shaping (AP_Math control.cpp as AC_PosControl uses it), in
``sim_bridge.copter_control``: the shaped path obeys its jerk, acceleration and velocity limits,
reaches a fixed target (with the small overshoot ArduPilot's shaping has), locks onto a moving
one, and stops advancing along a saturated direction."""

from __future__ import annotations

import math

import pytest

from sim_bridge.copter_control import (
    shape_pos_vel_accel,
    shape_pos_vel_accel_xy,
    update_pos_vel_accel_xy,
)

DT = 0.01          # the simulated outer loop's 100 Hz
JERK, ACCEL = 5.0, 2.5


def _run_xy(target, vel_in=(0.0, 0.0), seconds=12.0, vel_max=5.0):
    pos, vel, acc = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    tgt = list(target)
    hist = []
    for _ in range(round(seconds / DT)):
        update_pos_vel_accel_xy(pos, vel, acc, DT)
        shape_pos_vel_accel_xy(tgt, vel_in, (0.0, 0.0), pos, vel, acc, vel_max, ACCEL, JERK, DT)
        # GUIDED advances its own copy of the target with the target's velocity
        tgt[0] += vel_in[0] * DT
        tgt[1] += vel_in[1] * DT
        hist.append((tuple(pos), tuple(vel), tuple(acc), tuple(tgt)))
    return hist


@pytest.mark.parametrize("target,vel_max", [((2.0, 0.0), 5.0), ((3.0, -4.0), 5.0),
                                            ((30.0, 0.0), 3.0), ((0.003, 0.0), 5.0),
                                            ((0.3, 0.0), 5.0)])
def test_a_position_step_is_shaped_within_its_limits_and_arrives(
        target, vel_max) -> None:
    hist = _run_xy(target, seconds=40.0, vel_max=vel_max)
    prev = (0.0, 0.0)
    dist = math.hypot(*target)
    ux, uy = target[0] / dist, target[1] / dist
    for pos, vel, acc, _ in hist:
        da = math.hypot(acc[0] - prev[0], acc[1] - prev[1])
        assert da <= JERK * DT * (1 + 1e-9)
        assert math.hypot(*acc) <= ACCEL * (1 + 1e-9)
        assert math.hypot(*vel) <= vel_max * (1 + 1e-6) + ACCEL * DT
        # ArduPilot's shaping overshoots a step a little: near the target it is a second-order
        # loop (KPv = J/2A, KPa = J/A, i.e. damping 1/sqrt 2) behind the jerk limit; measured
        # 0.13 mm / 1.3 / 8.3 / 14.9 / 16.6 cm for steps of 3 mm / 0.3 / 2 / 5 / 30 m
        assert pos[0] * ux + pos[1] * uy <= dist + min(0.2, 0.1 * dist)
        prev = acc
    pos, vel, acc, _ = hist[-1]
    assert math.hypot(pos[0] - target[0], pos[1] - target[1]) < 1e-3
    assert math.hypot(*vel) < 1e-3
    assert math.hypot(*acc) < 1e-2
    if dist > 20:
        assert max(math.hypot(*h[1]) for h in hist) == pytest.approx(vel_max, rel=0.02)


def test_a_creeping_target_is_followed_with_its_velocity_and_no_acceleration() -> None:
    """A stroke's set-point creeping at 1.5 cm/s from a standing start: the path locks onto it
    (position within 1 mm, velocity within 0.1 mm/s, acceleration near zero)."""
    hist = _run_xy((0.0, 0.0), vel_in=(0.015, 0.0), seconds=15.0)
    pos, vel, acc, tgt = hist[-1]
    assert abs(pos[0] - tgt[0]) < 1e-3 and abs(pos[1]) < 1e-9
    assert vel[0] == pytest.approx(0.015, abs=1e-4)
    assert abs(acc[0]) < 1e-3


def test_the_vertical_shaping_obeys_its_limits_and_arrives() -> None:
    pos = vel = acc = 0.0
    prev = 0.0
    for _ in range(round(20.0 / DT)):
        pos += vel * DT + acc * 0.5 * DT * DT
        vel += acc * DT
        acc = shape_pos_vel_accel(-3.0, 0.0, 0.0, pos, vel, acc, 1.5, ACCEL, JERK, DT)
        assert abs(acc - prev) <= JERK * DT * (1 + 1e-9)
        assert abs(acc) <= ACCEL * (1 + 1e-9)
        assert abs(vel) <= 1.5 + ACCEL * DT
        assert pos >= -3.0 - 0.2    # overshoot as in the horizontal case
        prev = acc
    assert pos == pytest.approx(-3.0, abs=1e-3)
    assert abs(vel) < 1e-3


def test_the_path_does_not_advance_along_a_saturated_direction() -> None:
    """AC_PosControl's limit vector: when the lean-angle limit clipped the output along +x and
    the controller's errors point along +x too, the desired path holds still along it."""
    pos, vel = [0.0, 0.0], [1.0, 0.0]
    update_pos_vel_accel_xy(pos, vel, (1.0, 0.0), DT, limit=(3.0, 0.0),
                            pos_error=(0.5, 0.0), vel_error=(0.2, 0.0))
    assert pos == [0.0, 0.0] and vel == [1.0, 0.0]
    # errors the other way: the path moves on
    update_pos_vel_accel_xy(pos, vel, (1.0, 0.0), DT, limit=(3.0, 0.0),
                            pos_error=(-0.5, 0.0), vel_error=(-0.2, 0.0))
    assert pos[0] == pytest.approx(1.0 * DT + 0.5 * DT * DT)
    assert vel[0] == pytest.approx(1.0 + DT)
