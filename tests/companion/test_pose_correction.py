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


def test_panel_inward_normal_points_into_the_slope_the_vehicle_faces():
    from companion.pose_correction import panel_inward_normal

    # facing north (yaw 0) a panel rising to the north: into it is north and down
    n = panel_inward_normal(0.0, math.radians(20))
    assert n == pytest.approx([math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))])
    assert np.linalg.norm(n) == pytest.approx(1.0)
    # facing east a flat panel: straight down
    assert panel_inward_normal(math.pi / 2, 0.0) == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    e = panel_inward_normal(math.pi / 2, math.radians(30))
    assert e == pytest.approx([0.0, 0.5, math.cos(math.radians(30))], abs=1e-12)


def test_cross_track_error_is_the_body_y_component():
    from companion.pose_correction import cross_track_error

    assert cross_track_error(np.array([0.3, 0.02, -0.5]), 0.0) == pytest.approx(0.02)
    assert cross_track_error(np.array([0.02, 0.3, 0.1]), math.pi / 2) == pytest.approx(-0.02)
    yaw = math.radians(20)
    along = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    across = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    assert cross_track_error(0.1 * along + 0.01 * across, yaw) == pytest.approx(0.01)
