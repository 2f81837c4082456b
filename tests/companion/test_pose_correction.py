"""The arm's pose correction (companion/pose_correction.py): with the vehicle 5 cm / 5 deg off
its planned pose, the corrected q_a puts the brush point (FK) back on the planned point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.pose_correction import brush_point_ned, corrected_qa
from mission.airframe import load_airframe
from mission.cog import hexacopter_centre
from mission.frames import body_to_ned
from mission.kinematics import forward_kinematics, inverse_kinematics, servo_to_link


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


def _numpy_reference(af, p_target, pos, rpy, q_ref, max_shift_m=0.08):
    """corrected_qa written with mission's numpy functions (the rotation matrix, batch FK, IK and
    angle(exp(j·))): what the plain-float version must compute."""
    hc = hexacopter_centre(af)
    b_B = body_to_ned(*rpy).T @ (p_target - pos)
    p_M = np.array([b_B[0] + hc[0], b_B[2] + hc[1]])
    shift = p_M - forward_kinematics(af, q_ref[None, :]).brush[0]
    if np.hypot(*shift) > max_shift_m:
        return None, shift, b_B[1]
    ik = inverse_kinematics(af, p_M[None, :])
    cand = [k for k in range(4) if ik.ok[0, k] and ik.branch[0, k] == 1]
    if not cand:
        return None, shift, b_B[1]
    qs = np.array([ik.q[0, k, :2] for k in cand])
    w = np.angle(np.exp(1j * (qs - q_ref)))
    return q_ref + w[int(np.argmin(np.abs(w).max(axis=1)))], shift, b_B[1]


def test_plain_float_correction_matches_the_numpy_formulas(af):
    rng = np.random.default_rng(7)
    for _ in range(300):
        q = np.asarray(servo_to_link(np.radians(rng.uniform(40.0, 130.0, 2))), float)
        hover, yaw = rng.normal(0.0, 2.0, 3), rng.uniform(-math.pi, math.pi)
        target = brush_point_ned(af, q, hover, (0.0, 0.0, yaw))
        pos = hover + rng.normal(0.0, 0.03, 3)
        rpy = (rng.normal(0.0, 0.05), rng.normal(0.0, 0.05), yaw + rng.normal(0.0, 0.05))
        want_q, want_shift, want_lat = _numpy_reference(af, target, pos, rpy, q)
        pc = corrected_qa(af, target, pos, rpy, q)
        assert pc.ok == (want_q is not None)
        if want_q is not None:
            np.testing.assert_allclose(pc.q_a, want_q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pc.shift_m, want_shift, rtol=0, atol=1e-12)
        assert pc.lateral_m == pytest.approx(want_lat, abs=1e-12)
        # the planned point from FK's batch path and the numpy rotation
        p = forward_kinematics(af, q[None, :]).brush[0] - hexacopter_centre(af)
        want = hover + body_to_ned(0.0, 0.0, yaw) @ np.array([p[0], 0.0, p[1]])
        np.testing.assert_allclose(target, want, rtol=0, atol=1e-12)
