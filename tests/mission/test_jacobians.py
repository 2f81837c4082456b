"""Every analytic Jacobian against central finite differences (hypothesis), on both branches."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.airframe import load_airframe
from mission.cog import system_cog
from mission.jacobians import (
    brush_jacobian,
    cog_jacobian,
    cog_jacobian_eq12,
    passive_jacobian,
    slider_cog_jacobian,
    task_jacobian,
    tip_jacobian,
)
from mission.kinematics import BRANCHES, forward_kinematics, servo_to_link, wrap_angle

AF = load_airframe("paper-bench")
H = 1e-6


def _fd(f, q, angle_rows=()):
    """Central differences of f: (2,) -> (n,), returns (n, 2); ``angle_rows`` are wrapped."""
    cols = []
    for i in range(2):
        dq = np.zeros(2)
        dq[i] = H
        diff = f(q + dq) - f(q - dq)
        for r in angle_rows:
            diff[r] = wrap_angle(diff[r])
        cols.append(diff / (2 * H))
    return np.stack(cols, axis=-1)


def _pose(q1, q2, branch):
    q = np.array([q1, q2])
    fk = forward_kinematics(AF, q, branch)
    # stay away from the singular line q3 = q4, where the Jacobians blow up
    if abs(math.sin(fk.q[2] - fk.q[3])) < 0.05:
        return None
    return q


angles_st = dict(q1=st.floats(-math.pi, math.pi), q2=st.floats(-math.pi, math.pi),
                 branch=st.sampled_from(BRANCHES))


@settings(max_examples=200, deadline=None)
@given(**angles_st)
def test_passive_jacobian_matches_fd(q1, q2, branch):
    q = _pose(q1, q2, branch)
    if q is None:
        return

    def angles(x):
        return forward_kinematics(AF, x, branch).q[2:]

    J = passive_jacobian(AF, q, branch)
    assert J == pytest.approx(_fd(angles, q, (0, 1)), rel=1e-5, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(**angles_st)
def test_tip_and_brush_jacobians_match_fd(q1, q2, branch):
    q = _pose(q1, q2, branch)
    if q is None:
        return

    def tip(x):
        return forward_kinematics(AF, x, branch).tip

    def pose(x):
        fk = forward_kinematics(AF, x, branch)
        return np.array([fk.brush[0], fk.brush[1], fk.psi_n])

    assert tip_jacobian(AF, q, branch) == pytest.approx(_fd(tip, q), rel=1e-5, abs=1e-7)
    Jn = brush_jacobian(AF, q, branch)
    fd = _fd(pose, q, (2,))
    assert Jn == pytest.approx(fd, rel=1e-5, abs=1e-7)


@settings(max_examples=200, deadline=None)
@given(**angles_st, compensator=st.booleans())
def test_cog_jacobian_matches_fd_and_corrected_eq12(q1, q2, branch, compensator):
    q = _pose(q1, q2, branch)
    if q is None:
        return

    def cog(x):
        return system_cog(AF, x, 0.1, branch, compensator)

    J = cog_jacobian(AF, q, branch, compensator)
    assert J == pytest.approx(_fd(cog, q), rel=1e-5, abs=1e-8)
    if compensator:
        assert cog_jacobian_eq12(AF, q, branch) == pytest.approx(J, rel=1e-9, abs=1e-12)


def test_eq12_as_printed_is_wrong_in_the_ways_model_notes_say():
    q = servo_to_link(np.radians([105.0, 115.0]))
    J = cog_jacobian(AF, q)
    no_rot = cog_jacobian_eq12(AF, q, with_brush_rotation=False)
    # dropping the brush-rotation term is a real error, not rounding
    assert np.abs(no_rot - J).max() > 1e-3
    printed = no_rot.copy()
    printed[0, 1] *= -1            # the paper's (x, q2) entry without the leading minus
    assert abs(printed[0, 1] - J[0, 1]) > 1e-2


def test_slider_jacobian_and_task_jacobian():
    def cog_d(d):
        return system_cog(AF, np.array([1.2, 1.1]), d)

    fd = (cog_d(0.1 + H) - cog_d(0.1 - H)) / (2 * H)
    assert slider_cog_jacobian(AF) == pytest.approx(fd, abs=1e-9)
    assert slider_cog_jacobian(AF)[0] == pytest.approx(-0.1 / 1.2853)
    q = np.array([[1.2, 1.1], [1.0, 1.3]])
    T = task_jacobian(AF, q)
    assert T.shape == (2, 5, 3)
    assert T[..., :3, :2] == pytest.approx(brush_jacobian(AF, q))
    assert T[..., 3:, :2] == pytest.approx(cog_jacobian(AF, q))
    assert np.all(T[..., :3, 2] == 0)


def test_jacobians_vectorise():
    rng = np.random.default_rng(0)
    q = rng.uniform(0.5, 2.0, size=(4, 3, 2))
    for f, shape in [(passive_jacobian, (2, 2)), (brush_jacobian, (3, 2)),
                     (cog_jacobian, (2, 2)), (tip_jacobian, (2, 2))]:
        J = f(AF, q)
        assert J.shape == (4, 3, *shape)
        assert J[2, 1] == pytest.approx(f(AF, q[2, 1]))
