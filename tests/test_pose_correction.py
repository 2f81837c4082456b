"""The arm's pose correction (companion/pose_correction.py): with the vehicle 5 cm / 5 deg off
its planned pose, the corrected q_a puts the brush point (FK) back on the planned point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.pose_correction import brush_point_ned, corrected_qa
from mission.airframe import load_airframe
from mission.kinematics import servo_to_link


@pytest.fixture(scope="module")
def af():
    return load_airframe()


def _q_ref():
    # a brushing pose: reaching forward and down (servo angles of section VI's range)
    return np.asarray(servo_to_link(np.radians([80.0, 100.0])), float)


@pytest.mark.parametrize("dpos, drpy", [
    ((0.05, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.05), (0.0, 0.0, 0.0)),
    ((-0.03, 0.0, 0.04), (0.0, math.radians(-5.0), 0.0)),
    ((0.0, 0.0, 0.0), (0.0, math.radians(5.0), 0.0)),
    ((0.035, 0.0, -0.035), (0.0, math.radians(-5.0), 0.0)),
])
def test_brush_lands_on_the_planned_point(af, dpos, drpy):
    yaw = math.radians(30.0)
    q_ref = _q_ref()
    hover = np.array([3.0, -2.0, -4.0])
    target = brush_point_ned(af, q_ref, hover, (0.0, 0.0, yaw))
    pos = hover + np.array([math.cos(yaw) * dpos[0], math.sin(yaw) * dpos[0], dpos[2]])
    rpy = (drpy[0], drpy[1], yaw + drpy[2])
    # open loop the brush misses by centimetres ...
    miss = np.linalg.norm(brush_point_ned(af, q_ref, pos, rpy) - target)
    assert miss > 0.02
    pc = corrected_qa(af, target, pos, rpy, q_ref, max_shift_m=0.15)
    assert pc.ok, pc.reason
    # ... corrected it lands within 1 mm, on the plan's IK branch, near the planned angles
    got = brush_point_ned(af, pc.q_a, pos, rpy)
    assert np.linalg.norm(got - target) < 1e-3
    assert np.max(np.abs(pc.q_a - q_ref)) < math.radians(35.0)


def test_lateral_error_is_reported_not_corrected(af):
    q_ref = _q_ref()
    hover = np.zeros(3)
    target = brush_point_ned(af, q_ref, hover, (0.0, 0.0, 0.0))
    pc = corrected_qa(af, target, hover + np.array([0.0, 0.03, 0.0]), (0.0, 0.0, 0.0), q_ref)
    assert pc.ok
    assert pc.lateral_m == pytest.approx(-0.03, abs=1e-9)
    assert np.allclose(pc.q_a, q_ref, atol=1e-9)


def test_implausible_correction_falls_back_to_the_plan(af):
    q_ref = _q_ref()
    hover = np.zeros(3)
    target = brush_point_ned(af, q_ref, hover, (0.0, 0.0, 0.0))
    pc = corrected_qa(af, target, hover + np.array([0.0, 0.0, 0.12]), (0.0, 0.0, 0.0), q_ref)
    assert not pc.ok and "cm" in pc.reason
    assert np.array_equal(pc.q_a, q_ref)
