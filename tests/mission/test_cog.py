"""CoG (eq 1) with its static/dynamic split, and the static slider law (2) with saturation (4)."""

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.cog import (
    COMPONENTS,
    cog_in_body,
    cog_shift_x,
    cog_split,
    component_cogs,
    hexacopter_centre,
    saturate_slider,
    slider_limits,
    static_law,
    static_slider_setpoint,
    system_cog,
    total_mass,
)
from mission.errors import KinematicsError
from mission.kinematics import forward_kinematics, servo_to_link

AF = load_airframe("paper-bench")
Q0 = servo_to_link(np.radians([105.0, 115.0]))


def test_total_mass_is_table2_sum():
    assert total_mass(AF) == pytest.approx(1.2853, abs=1e-9)
    assert total_mass(AF, compensator=False) == pytest.approx(1.2853 - 0.36, abs=1e-9)
    assert total_mass(load_airframe("f550")) == pytest.approx(1.6853, abs=1e-9)


def test_component_positions_follow_eq1():
    m, p, names = component_cogs(AF, Q0, 0.075)
    assert names == COMPONENTS and p.shape == (10, 2)
    fk = forward_kinematics(AF, Q0)
    J = AF.joint_positions
    P = dict(zip(names, p))
    assert P["base"] == pytest.approx([0, 0])
    assert P["servo1"] == pytest.approx(J[0]) and P["servo2"] == pytest.approx(J[1])
    q1, q2, q3, q4 = fk.q
    assert P["link1"] == pytest.approx(J[0] + 0.1 * np.array([math.cos(q1), math.sin(q1)]))
    assert P["link3"] == pytest.approx(
        J[0] + 0.2 * np.array([math.cos(q1), math.sin(q1)])
        + 0.175 * np.array([math.cos(q3), math.sin(q3)]))
    assert P["link4"] == pytest.approx(
        J[1] + 0.25 * np.array([math.cos(q2), math.sin(q2)])
        + 0.175 * np.array([math.cos(q4), math.sin(q4)]))
    psi = q4 + AF.alpha_n
    assert P["brush"] == pytest.approx(fk.tip + AF.brush.d_n_m / 2 * np.array(
        [math.cos(psi), math.sin(psi)]))
    # p_c = p_M1 + (-d_x - d_c, h_c)
    assert P["counterweight"] == pytest.approx(J[0] + [-AF.slider.d_x_m - 0.075, AF.slider.h_c_m])
    # eq 1: the mass-weighted mean
    assert system_cog(AF, Q0, 0.075) == pytest.approx((m[:, None] * p).sum(0) / m.sum())


def test_static_dynamic_split_sums_to_body_cog():
    q = np.stack([Q0, Q0 + 0.1, Q0 - [0.2, 0.1]])
    p_S, p_D = cog_split(AF, q, np.array([0.05, 0.1, 0.2]))
    assert p_S.shape == (2,) and p_D.shape == (3, 2)
    assert p_S + p_D == pytest.approx(cog_in_body(AF, q, np.array([0.05, 0.1, 0.2])))
    # the static part does not move with q or d_c
    p_S2, _ = cog_split(AF, Q0 + 0.3, 0.3)
    assert p_S2 == pytest.approx(p_S)
    assert cog_in_body(AF, Q0, 0.1) == pytest.approx(system_cog(AF, Q0, 0.1)
                                                     - hexacopter_centre(AF))


def test_static_law_zeroes_the_cog_shift_where_unsaturated():
    af = load_airframe("f550")     # the 0.5 kg battery balances the arm within the rail
    rng = np.random.default_rng(3)
    q = Q0 + rng.uniform(-0.3, 0.3, size=(200, 2))
    d_star = static_slider_setpoint(af, q)
    d = static_law(af, q)
    lo, hi = slider_limits(af)
    inside = (d_star > lo) & (d_star < hi)
    assert inside.sum() > 50
    assert np.abs(cog_shift_x(af, q[inside], d[inside])).max() < 1e-12
    # where saturated, the shift is what the clamped slider leaves
    assert np.all(d[~inside] == np.clip(d_star[~inside], lo, hi))
    # a custom reference: the CoG is held there
    d_ref = static_slider_setpoint(af, Q0, reference_x=-0.04)
    assert system_cog(af, Q0, d_ref)[0] == pytest.approx(-0.04, abs=1e-12)


def test_saturation_third_interval_corrected():
    lo, hi = slider_limits(AF)
    assert (lo, hi) == pytest.approx((0.02275, 0.37725))
    d = saturate_slider(AF, np.array([-1.0, 0.0, lo, 0.1, hi, 0.30, 0.39, 5.0]))
    # paper's (4) as printed would map every d* > L_c/2 (e.g. 0.1) to L_s - L_c/2
    assert d == pytest.approx([lo, lo, lo, 0.1, hi, 0.30, hi, hi])


def test_slider_moves_cog_backwards_by_mc_over_mT():
    dp = system_cog(AF, Q0, 0.2) - system_cog(AF, Q0, 0.1)
    assert dp == pytest.approx([-0.1 * 0.1 / 1.2853, 0.0])


def test_fast_grid_path_matches_component_sum():
    from mission.cog import moment_without_counterweight, setpoint_and_shift

    rng = np.random.default_rng(5)
    q = rng.uniform(-math.pi, math.pi, size=(300, 2))
    for af in (AF, load_airframe("f550")):
        fk = forward_kinematics(af, q)
        m, p, names = component_cogs(af, q, 0.0)
        keep = [n != "counterweight" for n in names]
        M = np.einsum("k,...kd->...d", m[keep], p[..., keep, :])
        assert moment_without_counterweight(af, fk) == pytest.approx(M, abs=1e-14)
        d_c, shift = setpoint_and_shift(af, fk)
        assert d_c == pytest.approx(static_law(af, q), abs=1e-14)
        assert shift == pytest.approx(cog_shift_x(af, q, d_c), abs=1e-14)
        d_none, bare = setpoint_and_shift(af, fk, compensator=False)
        assert np.all(np.isnan(d_none))
        assert bare == pytest.approx(cog_shift_x(af, q, 0.0, compensator=False), abs=1e-14)


def test_static_setpoint_of_one_pose_is_the_batch_path():
    """static_slider_setpoint of one pose (the static law's per-tick call, per-airframe arrays
    kept) equals the batch path to rounding, for references other than x_M and airframes
    changed between calls; a pose that does not assemble gives NaN, a non-finite one raises."""
    rng = np.random.default_rng(11)
    q = rng.uniform(-math.pi, math.pi, size=(60, 2))
    heavy = AF.model_copy(update={"slider": AF.slider.model_copy(update={"m_c_kg": 0.4})})
    for af in (AF, heavy, AF):
        for ref in (None, 0.01):
            batch = static_slider_setpoint(af, q, reference_x=ref)
            for i in range(len(q)):
                one = static_slider_setpoint(af, q[i], reference_x=ref)
                assert np.ndim(one) == 0
                assert np.allclose(one, batch[i], rtol=0, atol=1e-14, equal_nan=True)
    with pytest.raises(KinematicsError):
        static_slider_setpoint(AF, np.array([math.nan, 0.3]))


def test_single_pose_path_is_the_batch_path():
    """component_cogs of one pose (plain floats, what the supervisor asks every tick) and of a
    few poses (the dynamic law's) equals the batch path to rounding, with and without the
    compensator, NaN where the arm cannot close."""
    rng = np.random.default_rng(4)
    q = rng.uniform(-math.pi, math.pi, size=(40, 2))
    d = rng.uniform(0.0, 0.2, size=40)
    short = AF.model_copy(update={"arm": AF.arm.model_copy(update={"L3_m": 0.2, "L4_m": 0.2})})
    for af in (AF, short):
        for comp in (True, False):
            m, batch, names = component_cogs(af, q, d, compensator=comp)
            _, few, _ = component_cogs(af, q[:5], 0.1, compensator=comp)   # small-batch path
            _, ref, _ = component_cogs(af, q[:5], np.full(5, 0.1), compensator=comp)
            assert few.shape == ref.shape
            assert np.allclose(few, ref, rtol=0, atol=1e-14, equal_nan=True)
            for i in range(len(q)):
                m1, one, n1 = component_cogs(af, q[i], float(d[i]), compensator=comp)
                assert n1 == names and np.array_equal(m1, m) and one.shape == batch[i].shape
                assert np.allclose(one, batch[i], rtol=0, atol=1e-14, equal_nan=True)
    assert np.isnan(component_cogs(short, q, d)[1]).any()
