"""mission.frames: known rotations, round trips (hypothesis), the panel frame F_S, and the places
that used to write the same rotation themselves now agreeing with it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission import frames as F

ANG = st.floats(-math.pi, math.pi, allow_nan=False)
PITCH = st.floats(-1.5, 1.5, allow_nan=False)      # away from gimbal lock (±π/2)
TILT = st.floats(0.0, 1.4, allow_nan=False)


def _same_angles(got, want, tol=1e-9):
    """Equal as angles (π and −π are one angle)."""
    d = np.angle(np.exp(1j * (np.asarray(got, float) - np.asarray(want, float))))
    assert np.abs(d).max() < tol, (got, want)


def test_elementary_rotations_of_a_quarter_turn():
    ex, ey, ez = np.eye(3)
    np.testing.assert_allclose(F.rot_z(math.pi / 2) @ ex, ey, atol=1e-15)
    np.testing.assert_allclose(F.rot_x(math.pi / 2) @ ey, ez, atol=1e-15)
    np.testing.assert_allclose(F.rot_y(math.pi / 2) @ ez, ex, atol=1e-15)


def test_body_to_ned_known_attitudes():
    # yaw 90°: forward points east, right points south
    R = F.body_to_ned(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(R @ [0, 1, 0], [-1, 0, 0], atol=1e-15)
    # pitch 30° nose up: forward climbs (NED z negative) by sin 30°
    R = F.body_to_ned(0.0, math.radians(30), 0.0)
    np.testing.assert_allclose(R @ [1, 0, 0], [math.cos(math.radians(30)), 0, -0.5], atol=1e-15)
    # roll 90° right wing down: body right points down
    np.testing.assert_allclose(F.body_to_ned(math.pi / 2, 0, 0) @ [0, 1, 0], [0, 0, 1],
                               atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(ANG, PITCH, ANG)
def test_body_to_ned_is_rz_ry_rx_and_a_rotation(r, p, y):
    R = F.body_to_ned(r, p, y)
    np.testing.assert_allclose(R, F.rot_z(y) @ F.rot_y(p) @ F.rot_x(r), atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(ANG, PITCH, ANG)
def test_euler_matrix_quaternion_round_trips(r, p, y):
    R = F.body_to_ned(r, p, y)
    _same_angles(F.euler_from_matrix(R), (r, p, y))
    q = F.euler_to_quaternion(r, p, y)
    assert math.isclose(sum(v * v for v in q), 1.0, abs_tol=1e-12)
    np.testing.assert_allclose(F.quaternion_to_matrix(np.array(q)), R, atol=1e-12)
    _same_angles(F.quaternion_to_euler(*q), (r, p, y))
    # an unnormalised quaternion is the same rotation
    _same_angles(F.quaternion_to_euler(*(3.0 * v for v in q)), (r, p, y))


def test_quaternion_that_is_no_rotation_is_refused():
    for q in ((0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0)):
        with pytest.raises(F.FramesError, match="not a rotation quaternion"):
            F.quaternion_to_euler(*q)


def test_vectorised_forms_broadcast():
    yaw = np.linspace(-3, 3, 7)
    R = F.body_to_ned(0.1, 0.2, yaw)
    assert R.shape == (7, 3, 3)
    np.testing.assert_allclose(R[3], F.body_to_ned(0.1, 0.2, yaw[3]))
    np.testing.assert_allclose(F.heading_vector(yaw), R[:, :, 0] * [1, 1, 0]
                               / np.cos(0.2), atol=1e-12)
    v = np.array([[1.0, 2.0]] * 7)
    np.testing.assert_allclose(F.body_xy_to_ned(v, yaw),
                               np.einsum("nij,nj->ni", F.rot_z(yaw)[:, :2, :2], v), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(ANG, st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5))
def test_cross_track_is_the_body_y_component(yaw, n, e, d):
    err = np.array([n, e, d])
    body = F.body_to_ned(0.0, 0.0, yaw).T @ err
    assert float(F.cross_track(err, yaw)) == pytest.approx(body[1], abs=1e-12)


def test_enu_to_ned():
    np.testing.assert_array_equal(F.ENU_TO_NED @ [1, 2, 3], [2, 1, -3])
    np.testing.assert_array_equal(F.ENU_TO_NED @ F.ENU_TO_NED, np.eye(3))


def test_panel_frame_of_a_south_facing_panel():
    # facing south (A = 180°): X_S points east... seen from the front (from the south) the
    # bottom edge runs left (west) to right (east); Y_S up-slope is north; Z_S is up
    ax = F.panel_axes_ned(math.pi)
    np.testing.assert_allclose(ax, [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-15)
    a = math.radians(20)
    s = F.panel_surface_axes_ned(math.pi, a)
    np.testing.assert_allclose(s[1], [math.cos(a), 0, -math.sin(a)], atol=1e-15)  # up-slope
    np.testing.assert_allclose(s[2], [-math.sin(a), 0, -math.cos(a)], atol=1e-15)  # outward
    assert float(F.yaw_over_panel(math.pi)) == pytest.approx(0.0)   # facing north, up-slope


@settings(max_examples=200, deadline=None)
@given(ANG, TILT)
def test_panel_surface_axes_are_right_handed_and_agree_with_the_inward_normal(az, tilt):
    s = F.panel_surface_axes_ned(az, tilt)
    np.testing.assert_allclose(s @ s.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(s) == pytest.approx(1.0, abs=1e-12)
    # the normal leans toward the down-slope side and points up (NED z < 0)
    assert s[2, 2] == pytest.approx(-math.cos(tilt), abs=1e-12)
    yaw = float(F.yaw_over_panel(az))
    np.testing.assert_allclose(F.panel_inward_normal(yaw, tilt), -s[2], atol=1e-12)
    # the vehicle faces up the slope: its heading is the up-slope direction's horizontal part
    up = s[1]
    if tilt < 1.4:
        np.testing.assert_allclose(F.heading_vector(yaw), up * [1, 1, 0] / math.cos(tilt),
                                   atol=1e-9)


@given(st.floats(-20, 20, allow_nan=False))
def test_wrap_pi(a):
    w = float(F.wrap_pi(a))
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


# ---- the simulator's hot physics step keeps its rotations inlined (plain floats, for speed);
# ---- these tests hold that inlined form to mission.frames

def _flying_plant():
    from mission.airframe import load_airframe
    from sim_bridge.contracts import PositionTarget
    from sim_bridge.vehicle import Hexacopter

    v = Hexacopter(load_airframe())
    v.set_payload((0.0, 0.0, 0.05))
    v.retune()
    v.place((0.0, 0.0, -5.0), yaw=0.7, airborne=True)
    v.set_target(PositionTarget(pos_ned=np.array([4.0, -3.0, -7.0]), yaw=-2.0))
    return v


def test_sim_plant_place_writes_rz_of_the_yaw():
    v = _flying_plant()
    v.place((1.0, 2.0, -3.0), yaw=1.1, airborne=True)
    np.testing.assert_allclose(np.reshape(v.rotation, (3, 3)), F.body_to_ned(0, 0, 1.1),
                               atol=1e-15)


def test_sim_plant_attitude_agrees_with_frames():
    v = _flying_plant()
    seen = 0
    for k in range(1600):      # 4 s at 400 Hz: accelerating, leaning, turning
        v.step(1 / 400)
        if k % 200 == 199:
            R = np.reshape(v.rotation, (3, 3))
            st = v.state
            # the inlined ZYX Euler of the plant's R (VehicleState.rpy) is frames' inverse
            np.testing.assert_allclose(st.rpy, F.euler_from_matrix(R), atol=1e-12)
            np.testing.assert_allclose(F.body_to_ned(*st.rpy), R, atol=1e-9)
            assert abs(float(st.rpy[0])) + abs(float(st.rpy[1])) > 1e-3   # really leaning
            seen += 1
    assert seen == 8


@settings(max_examples=50, deadline=None)
@given(ANG, PITCH, ANG)
def test_arm_plant_base_attitude_is_body_to_ned(r, p, y):
    from mission.airframe import load_airframe
    from sim_bridge.arm_plant import ArmPlant

    arm = _ARM.setdefault("arm", ArmPlant(load_airframe()))
    arm.set_attitude(r, p, y)
    np.testing.assert_allclose(np.reshape(arm.base_pose[1], (3, 3)), F.body_to_ned(r, p, y),
                               atol=1e-15)


_ARM: dict = {}
