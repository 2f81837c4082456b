"""Five-bar FK (eqs 5-8) and IK (eqs 9-10 corrected): conventions, round trips, bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.airframe import load_airframe
from mission.errors import KinematicsError, UnreachableError
from mission.kinematics import (
    BRANCHES,
    IK_CONFIGS,
    PAPER_BRANCH,
    PAPER_CONFIG,
    brush_effective_link,
    brush_position,
    forward_kinematics,
    inverse_kinematics,
    inverse_kinematics_pose,
    link_to_servo,
    passive_angles,
    servo_to_link,
    solve_ik,
    wrap_angle,
)

AF = load_airframe("paper-bench")
SECTION_VI_SERVO_DEG = [(105, 115), (109, 96), (118, 117), (123, 96), (139, 96)]


def _link(servo_deg):
    return servo_to_link(np.radians(servo_deg))


def test_servo_link_conversion():
    assert servo_to_link(math.radians(90)) == pytest.approx(math.pi / 2)
    assert link_to_servo(servo_to_link(0.3)) == pytest.approx(0.3)
    assert np.degrees(_link((105, 115))) == pytest.approx([75, 65])


def test_initial_configuration_brush_point():
    # section VI: q_a = (105, 115)° servo -> p_n^M = (45.05, 5.37) cm, printed as (x, -z)
    p = brush_position(AF, _link((105, 115)))
    assert p[0] * 100 == pytest.approx(45.05, abs=0.05)
    assert -p[1] * 100 == pytest.approx(5.37, abs=0.05)
    # MODEL-NOTES typo 15: the norm is 45.37 cm, not 33.94
    assert np.hypot(*p) * 100 == pytest.approx(45.37, abs=0.01)


def test_paper_branch_sign_and_both_branches_close():
    q = _link((105, 115))
    for branch in BRANCHES:
        fk = forward_kinematics(AF, q, branch)
        assert fk.ok
        assert np.sign(math.sin(fk.q[2] - fk.q[3])) == branch
        L = AF.link_lengths
        # both chains reach the same tip (loop equation (6)/(9))
        t1 = fk.elbows[0] + L[2] * np.array([math.cos(fk.q[2]), math.sin(fk.q[2])])
        t2 = fk.elbows[1] + L[3] * np.array([math.cos(fk.q[3]), math.sin(fk.q[3])])
        assert t1 == pytest.approx(fk.tip, abs=1e-12)
        assert t2 == pytest.approx(fk.tip, abs=1e-12)
        # brush rigid on link 4
        assert fk.psi_n == pytest.approx(fk.q[3] + AF.alpha_n)
        assert np.hypot(*(fk.brush - fk.tip)) == pytest.approx(AF.brush.d_n_m)
        assert fk.brush_cog == pytest.approx((fk.brush + fk.tip) / 2)


def test_paper_poses_use_the_paper_configuration():
    for servo in SECTION_VI_SERVO_DEG:
        q = _link(servo)
        fk = forward_kinematics(AF, q)
        ik = inverse_kinematics(AF, fk.brush)
        assert ik.ok[PAPER_CONFIG] and ik.branch[PAPER_CONFIG] == PAPER_BRANCH
        assert wrap_angle(ik.q[PAPER_CONFIG] - fk.q) == pytest.approx(np.zeros(4), abs=1e-9)
        assert solve_ik(AF, fk.brush) == pytest.approx(ik.q[PAPER_CONFIG])


def test_fk_vectorised_matches_pointwise_and_flags_unassembled():
    rng = np.random.default_rng(1)
    q = rng.uniform(-math.pi, math.pi, size=(7, 5, 2))
    fk = forward_kinematics(AF, q)
    assert fk.q.shape == (7, 5, 4) and fk.brush.shape == (7, 5, 2) and fk.ok.shape == (7, 5)
    for idx in np.ndindex(7, 5):
        one = forward_kinematics(AF, q[idx])
        assert bool(one.ok) == bool(fk.ok[idx])
        if one.ok:
            assert one.brush == pytest.approx(fk.brush[idx], abs=1e-15)
    # Table 2 always closes (R + L1 + L2 < L3 + L4); short distal links do not
    short = AF.model_copy(update={"arm": AF.arm.model_copy(update={"L3_m": 0.2, "L4_m": 0.2})})
    # the single-pose path (plain floats) is the batch path to rounding, every field, both
    # branches, and NaN where the chains do not close
    for af in (AF, short):
        for branch in (1, -1):
            batch = forward_kinematics(af, q, branch)
            few = forward_kinematics(af, q[0], branch)          # (5, 2): the small-batch path
            for name in ("q", "elbows", "tip", "brush", "brush_cog", "psi_n", "ok"):
                a, b = getattr(few, name), getattr(batch, name)[0]
                assert a.shape == b.shape and a.dtype == b.dtype, name
                assert np.allclose(a, b, rtol=0, atol=1e-14, equal_nan=True), name
            for idx in np.ndindex(7, 5):
                one = forward_kinematics(af, q[idx], branch)
                assert bool(one.ok) == bool(batch.ok[idx]) and one.branch == branch
                for name in ("q", "elbows", "tip", "brush", "brush_cog", "psi_n"):
                    a, b = np.asarray(getattr(one, name)), getattr(batch, name)[idx]
                    assert a.shape == b.shape, name
                    assert np.array_equal(np.isnan(a), np.isnan(b)), name
                    assert np.allclose(a, b, rtol=0, atol=1e-14, equal_nan=True), name
    qp, ok = passive_angles(short, np.array([[math.pi, 0.0], [math.pi / 2, math.pi / 2]]))
    assert list(ok) == [False, True]
    assert np.all(np.isnan(qp[0])) and np.all(np.isfinite(qp[1]))


@settings(max_examples=300, deadline=None)
@given(q1=st.floats(-math.pi, math.pi), q2=st.floats(-math.pi, math.pi),
       branch=st.sampled_from(BRANCHES), preset=st.sampled_from(["paper-bench", "f550"]))
def test_fk_ik_round_trip_every_branch(q1, q2, branch, preset):
    af = load_airframe(preset)
    q = np.array([q1, q2])
    fk = forward_kinematics(af, q, branch)
    if not fk.ok:
        return
    s34 = math.sin(fk.q[2] - fk.q[3])
    if abs(s34) < 1e-6:
        return  # on the singular line the two branches coincide: round trip is ill-conditioned
    ik = inverse_kinematics(af, fk.brush)
    err = np.abs(wrap_angle(ik.q - fk.q)).max(axis=-1)
    err[~ik.ok] = np.inf
    k = int(np.argmin(err))
    assert err[k] < 1e-9, (err, ik.reason)
    assert ik.branch[k] == branch
    # every configuration IK returns really reaches the point, on the branch it says
    for j in np.flatnonzero(ik.ok):
        again = forward_kinematics(af, ik.q[j, :2], int(ik.branch[j]))
        assert again.ok
        assert np.abs(again.brush - fk.brush).max() < 1e-9
        assert np.abs(wrap_angle(again.q - ik.q[j])).max() < 1e-9


@settings(max_examples=150, deadline=None)
@given(q1=st.floats(-math.pi, math.pi), q2=st.floats(-math.pi, math.pi),
       branch=st.sampled_from(BRANCHES), psi_offset=st.floats(-0.5, 0.5))
def test_pose_ik_realises_psi_through_alpha(q1, q2, branch, psi_offset):
    fk = forward_kinematics(AF, np.array([q1, q2]), branch)
    if not fk.ok or abs(math.sin(fk.q[2] - fk.q[3])) < 1e-6:
        return
    psi = fk.psi_n + psi_offset          # ask for a brush angle the rigid brush does not have
    tip = fk.brush - AF.brush.d_n_m * np.array([math.cos(psi), math.sin(psi)])
    sol = inverse_kinematics_pose(AF, fk.brush, psi)
    for j in np.flatnonzero(sol.ok):
        again = forward_kinematics(AF, sol.q[j, :2], int(sol.branch[j]))
        assert np.abs(again.tip - tip).max() < 1e-9
        assert wrap_angle(again.q[3] + sol.alpha_n[j] - psi) == pytest.approx(0, abs=1e-9)
    if psi_offset == 0:  # the rigid brush's own alpha_n is one of the solutions
        ok = sol.ok & (np.abs(wrap_angle(sol.alpha_n - AF.alpha_n)) < 1e-9)
        assert ok.any()


def test_ik_reports_unreachable_with_reason_not_nan_soup():
    far = np.array([[2.0, 0.0], [0.0, 0.0], [0.45, -0.05]])
    ik = inverse_kinematics(AF, far)
    assert ik.ok.shape == (3, 4) and ik.q.shape == (3, 4, 4)
    assert not ik.ok[0].any()
    assert all("out of reach of chain 2" in r for r in ik.reason[0])
    assert ik.ok[2].any()
    assert all(r == "" for r in ik.reason[2][ik.ok[2]])
    assert np.all(ik.branch[~ik.ok] == 0)
    L_e, _ = brush_effective_link(AF)
    assert f"{(AF.arm.L2_m + L_e) * 1000:.1f} mm" in ik.reason[0][0]
    with pytest.raises(UnreachableError, match="out of reach"):
        solve_ik(AF, np.array([2.0, 0.0]))
    assert len(IK_CONFIGS) == 4


def test_bad_input_is_a_kinematics_error():
    with pytest.raises(KinematicsError, match="shape"):
        forward_kinematics(AF, np.zeros(3))
    with pytest.raises(KinematicsError, match="finite"):
        forward_kinematics(AF, np.array([np.nan, 0.0]))
    with pytest.raises(KinematicsError, match="branch"):
        forward_kinematics(AF, np.zeros(2), branch=0)
    with pytest.raises(KinematicsError, match="one point"):
        solve_ik(AF, np.zeros((2, 2)))


def test_ik_chain1_reason_when_only_the_tip_is_out_of_reach():
    ik = inverse_kinematics(AF, np.array([0.52, -0.46]))
    bad = [k for k in range(4) if "chain 1" in ik.reason[k]]
    assert bad and all(not ik.ok[k] and np.all(np.isnan(ik.q[k])) for k in bad)
    assert "> 550.0 mm" in ik.reason[bad[0]]        # L1 + L3
    # the reasons of a grid are strings everywhere, '' exactly where ok
    g = np.stack(np.meshgrid(np.linspace(-0.8, 0.8, 21), np.linspace(-0.8, 0.8, 21)), -1)
    grid = inverse_kinematics(AF, g)
    assert np.array_equal(grid.reason == "", grid.ok)
    assert np.array_equal(np.isfinite(grid.q).all(axis=-1), grid.ok)


def test_ik_without_reasons_is_the_same_solution():
    """``reasons=False`` (the planner's W_c grid and brush lines) skips only the strings: q, ok
    and branch are the full path's, bit for bit, on a grid with reachable, too-close and
    out-of-reach points."""
    g = np.stack(np.meshgrid(np.linspace(-0.8, 1.0, 37), np.linspace(-0.6, 1.0, 33)), -1)
    full, fast = inverse_kinematics(AF, g), inverse_kinematics(AF, g, reasons=False)
    assert fast.reason is None
    assert np.array_equal(full.q, fast.q, equal_nan=True)
    assert np.array_equal(full.ok, fast.ok) and np.array_equal(full.branch, fast.branch)
    assert full.ok.any() and not full.ok.all()
    assert any("too close" in r for r in full.reason.flat)
    assert any("out of reach" in r for r in full.reason.flat)


def test_ik_single_point_path_is_the_batch_path():
    """One brush point (the plain-float path the control loop uses) gives the batch path's
    configurations to rounding, the same ok, branch labels and reasons: reachable, one chain
    out of reach, the other chain out of reach, too close, and a grid across the workspace."""
    xs, zs = np.meshgrid(np.linspace(-0.1, 0.7, 17), np.linspace(-0.7, 0.2, 19), indexing="ij")
    pts = np.concatenate([np.stack([xs, zs], axis=-1).reshape(-1, 2),
                          [[2.0, 0.0], [0.0, 0.0], [0.45, -0.05], [0.52, -0.46]]])
    batch = inverse_kinematics(AF, pts)
    assert batch.ok.any() and not batch.ok.all()
    kinds = set()
    for i, p in enumerate(pts):
        one = inverse_kinematics(AF, p)
        assert one.q.shape == (4, 4) and one.ok.shape == (4,)
        assert np.array_equal(one.ok, batch.ok[i])
        assert np.array_equal(one.branch, batch.branch[i])
        assert np.array_equal(np.isnan(one.q), np.isnan(batch.q[i]))
        fin = np.isfinite(one.q)
        assert np.allclose(wrap_angle(one.q[fin] - batch.q[i][fin]), 0.0, atol=1e-12)
        assert [str(r) for r in one.reason] == [str(r) for r in batch.reason[i]]
        kinds |= {str(r).split(" for ")[0] + (" chain 1" if "chain 1" in str(r) else "")
                  for r in one.reason if r}
    assert len(kinds) >= 3, kinds   # out of reach (both chains) and too close were exercised


def test_stroke_direction_is_the_sign_of_the_brush_points_x_travel():
    """The two strokes of the one-panel test mission (their first and last planned q_a): the
    brush goes 17 cm forward along the first, back along the second; a stroke across (no x
    travel) has none."""
    from mission.airframe import load_airframe
    from mission.kinematics import brush_position, stroke_direction

    f550 = load_airframe("f550")
    a, b = np.array([1.994, 2.103]), np.array([1.014, 1.126])
    assert brush_position(f550, b)[0] - brush_position(f550, a)[0] == pytest.approx(0.17,
                                                                                    abs=0.01)
    assert stroke_direction(f550, a, b) == 1
    assert stroke_direction(f550, b, a) == -1
    assert stroke_direction(f550, a, a) == 0
    assert stroke_direction(f550, a, b, min_travel_m=0.2) == 0
