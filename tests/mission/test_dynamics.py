"""Reduced-order pitch/slider model (22)-(24), dynamic law (25), outer loop (26)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mission import cog
from mission import dynamics as D
from mission.airframe import load_airframe
from mission.errors import KinematicsError
from mission.kinematics import servo_to_link

BENCH = load_airframe("paper-bench")
FLIGHT = load_airframe("f550")
POSES = [(105, 115), (109, 96), (118, 117), (123, 96), (139, 96)]


def _q(servo):
    return servo_to_link(np.radians(servo))


# ---- (26): gains by pole placement --------------------------------------------------------
@pytest.mark.parametrize("omega", [0.3, 1.0, 1.5, 4.0])
def test_outer_loop_gains_place_a_triple_pole(omega):
    k1, k2, k3 = D.outer_loop_gains(omega)
    assert (k1, k2, k3) == pytest.approx((3 * omega ** 2, 3 * omega, -omega ** 3))
    A = D.closed_loop_matrix(k1, k2, k3)
    # characteristic polynomial s³ + k2 s² + k1 s − k3 = (s + ω)³
    assert np.poly(A) == pytest.approx([1, 3 * omega, 3 * omega ** 2, omega ** 3], rel=1e-9)
    eig = np.linalg.eigvals(A)
    assert np.all(eig.real < 0)
    # a triple root is found to ~eps^(1/3) relative
    assert np.allclose(eig, -omega, atol=1e-4 * omega)


def test_outer_loop_gains_reject_bad_omega():
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(KinematicsError, match="omega"):
            D.outer_loop_gains(bad)


# ---- (25) reduces to (2) -------------------------------------------------------------------
@pytest.mark.parametrize("af", [BENCH, FLIGHT], ids=["paper-bench", "f550"])
@pytest.mark.parametrize("pivot", [(0.0, 0.0), (0.11, 0.02), (-0.03, -0.05)])
def test_dynamic_law_reduces_to_static_law_at_level_rest(af, pivot):
    for servo in POSES:
        q = _q(servo)
        u = D.dynamic_law(af, q, 0.0, 0.0, 0.0, pivot=pivot)
        # static law (2) with the CoG reference above the pivot (x_M + pivot_x in F_M)
        d_star = cog.static_slider_setpoint(af, q, reference_x=af.base.x_M_m + pivot[0])
        assert u == pytest.approx(float(d_star), abs=1e-9)
        # and the default pivot is the paper's flight reference p̄_d = −p_M^B (x_M; the
        # bench airframe's own static law holds its initial pose's CoG instead)
        if pivot == (0.0, 0.0):
            assert u == pytest.approx(float(cog.static_slider_setpoint(
                af, q, reference_x=af.base.x_M_m)), abs=1e-9)


def test_dynamic_law_differs_from_static_when_tilted_or_moving():
    q = _q((109, 96))
    rest = D.dynamic_law(FLIGHT, q, 0.0, 0.0, 0.0)
    assert abs(D.dynamic_law(FLIGHT, q, math.radians(3), 0.0, 0.0) - rest) > 1e-3
    moving = D.dynamic_law(FLIGHT, q, 0.0, 0.0, 0.0, q_a_dot=[0.3, -0.2], q_a_ddot=[2.0, 1.0])
    arm = D.arm_terms(FLIGHT, q, [0.3, -0.2], [2.0, 1.0])
    # at θ = 0 the arm's motion enters through Q1/(m_c g) only (θ̇ = 0)
    assert moving - rest == pytest.approx(float(arm.Q1) / (FLIGHT.slider.m_c_kg * D.GRAVITY))


def test_dynamic_law_linearises_eq_24_to_the_double_integrator():
    """With d_c = u of (25), (24) reads θ̈ = v exactly, for any state, arm motion and v_c."""
    rng = np.random.default_rng(1)
    for af in (BENCH, FLIGHT):
        pivot = (0.02, 0.01)
        model = D.ReducedModel.from_airframe(af, pivot=pivot)
        for _ in range(20):
            q = _q(np.array(POSES[rng.integers(len(POSES))]) + rng.uniform(-2, 2, 2))
            qd, qdd = rng.uniform(-0.5, 0.5, 2), rng.uniform(-3, 3, 2)
            th, thd = rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5)
            v, v_c = rng.uniform(-2, 2), rng.uniform(-0.013, 0.013)
            d_in = rng.uniform(0.05, 0.35)  # J_yy evaluated where the slider is
            arm = D.arm_terms(af, q, qd, qdd, pivot=pivot)
            u = D.dynamic_law(af, q, th, thd, v, v_c=v_c, arm=arm, model=model,
                              d_c_inertia=d_in)
            # J_yy uses d_in; evaluate (24) there (the law's one approximation: J at d_in)
            J_u = model.J_fix + model.I_pc + float(arm.S2) + model.m_c * (
                (model.X0 - d_in) ** 2 + model.z_c ** 2)
            J_d = model.J_fix + model.I_pc + float(arm.S2) + model.m_c * (
                (model.X0 - u) ** 2 + model.z_c ** 2)
            acc = D.pitch_acceleration_24(model, arm, th, thd, u, v_c)
            assert acc * J_d == pytest.approx(v * J_u, abs=1e-9)


def test_dynamic_law_at_rest_puts_the_gravity_torque_to_zero_at_any_tilt():
    model = D.ReducedModel.from_airframe(FLIGHT)
    for th in np.radians([-20, -5, 0, 7, 15]):
        q = _q((118, 117))
        arm = D.arm_terms(FLIGHT, q)
        u = D.dynamic_law(FLIGHT, q, float(th), 0.0, 0.0, model=model, arm=arm)
        assert float(D.gravity_torque(model, arm, th, u)) == pytest.approx(0.0, abs=1e-12)


def test_dynamic_law_is_nan_where_singular():
    assert math.isnan(D.dynamic_law(FLIGHT, _q((105, 115)), math.radians(95), 0.0, 0.0))


# ---- the model (22)-(23) -------------------------------------------------------------------
def test_arm_terms_are_time_derivatives_of_the_arm_momenta():
    """Q2 = d/dt Σ m|p|² and Q1 = d/dt H with H = Σ m (z ẋ − x ż) − Σ I q̇_k, along a path."""
    af, pivot = BENCH, (0.1, 0.0)
    qa, qb = _q((105, 115)), _q((139, 96))
    T = 2.0

    def path(t):  # smooth quintic-free path: q(t) = qa + (qb − qa) sin²(π t / 2T)
        s = np.sin(np.pi * t / (2 * T)) ** 2
        sd = np.pi / (2 * T) * np.sin(np.pi * t / T)
        sdd = (np.pi / (2 * T)) * (np.pi / T) * np.cos(np.pi * t / T)
        dq = qb - qa
        return qa + s[..., None] * dq, sd[..., None] * dq, sdd[..., None] * dq

    t = np.linspace(0.3, 1.7, 8)
    q, qd, qdd = path(t)
    arm = D.arm_terms(af, q, qd, qdd, pivot=pivot)
    h = 1e-5

    def momenta(tt):
        qq, qqd, _ = path(tt)
        a0 = D.arm_terms(af, qq, qqd, None, pivot=pivot)
        # H from positions by a fine time difference of the path itself
        m, p, names = cog.component_cogs(af, np.stack([path(tt - h)[0], path(tt + h)[0]]), 0.0)
        keep = np.array([n != "counterweight" for n in names])
        p = p[..., keep, :] - cog.hexacopter_centre(af) - np.asarray(pivot)
        mid = 0.5 * (p[0] + p[1])
        vel = (p[1] - p[0]) / (2 * h)
        from mission.kinematics import forward_kinematics
        qf = forward_kinematics(af, np.stack([path(tt - h)[0], path(tt + h)[0]])).q
        rate = (qf[1] - qf[0]) / (2 * h)
        rate = np.concatenate([rate, rate[..., 3:4]], axis=-1)
        L_ang = mid[..., 1] * vel[..., 0] - mid[..., 0] * vel[..., 1]
        H = (np.einsum("k,...k->...", m[keep], L_ang)
             - np.einsum("k,...k->...", D.rod_inertias(af), rate))
        return a0.S2, H

    dt = 1e-3
    S2p, Hp = momenta(t + dt)
    S2m, Hm = momenta(t - dt)
    assert arm.Q2 == pytest.approx((S2p - S2m) / (2 * dt), rel=1e-4, abs=1e-7)
    assert arm.Q1 == pytest.approx((Hp - Hm) / (2 * dt), rel=1e-3, abs=1e-6)


def test_scalar_and_vector_accelerations_agree():
    rng = np.random.default_rng(3)
    model = D.ReducedModel.from_airframe(BENCH, pivot=(0.11, 0.0), fixed_inertia=0.015,
                                         pivot_damping=0.02)
    q = _q((123, 96))
    arm = D.arm_terms(BENCH, q, [0.02, -0.01], [0.1, 0.2], pivot=model.pivot)
    for _ in range(10):
        st = rng.uniform([-0.3, -1, 0.03, -0.013, -0.5], [0.3, 1, 0.37, 0.013, 0.5])
        a_v = D.accelerations(model, arm, *st[:4], st[4], 0.001)
        a_s = D.accelerations_scalar(model, float(arm.Mx), float(arm.Mz), float(arm.S2),
                                     float(arm.Q1), float(arm.Q2), *st[:4], st[4], 0.001)
        assert np.allclose(a_v, a_s, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("coupling", [None, 1.5e-5])
def test_undamped_model_conserves_energy(coupling):
    """(22)-(23) without damping, friction and motor come from one Lagrangian: T + V is
    constant while the bench swings and the counterweight rolls on the tilted rail."""
    model = D.ReducedModel.from_airframe(BENCH, pivot=(0.11, 0.0), fixed_inertia=0.015,
                                         coupling_inertia=coupling)
    model = replace(model, b_c=0.0, mu_f=0.0, b_pivot=0.0)
    arm = D.arm_terms(BENCH, _q((118, 117)), pivot=model.pivot)
    Mx, Mz, S2 = float(arm.Mx), float(arm.Mz), float(arm.S2)

    def energy(th, thd, d, dd):
        xc = model.X0 - d
        J = model.J_fix + model.I_pc + S2 + model.m_c * (xc ** 2 + model.z_c ** 2)
        b = model.I_pc / model.r_p - model.m_c * model.z_c
        m_eff = model.m_c + model.I_p / model.r_p ** 2
        T = 0.5 * J * thd ** 2 + b * thd * dd + 0.5 * m_eff * dd ** 2
        V = D.GRAVITY * ((Mx + model.m_c * xc) * math.sin(th)
                         - (Mz + model.m_c * model.z_c) * math.cos(th))
        return T + V

    def f(y):
        a, b = D.accelerations_scalar(model, Mx, Mz, S2, 0.0, 0.0, y[0], y[1], y[2], y[3], 0.0)
        return np.array([y[1], a, y[3], b])

    y = np.array([0.2, 0.0, 0.2, 0.01])
    e0 = energy(*y)
    dt = 1e-3
    moved = 0.0
    for _ in range(3000):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        moved = max(moved, abs(y[2] - 0.2))
    assert moved > 1e-3  # the counterweight really rolled
    assert energy(*y) == pytest.approx(e0, abs=1e-7)


def test_motor_reproduces_the_torque_speed_line_of_section_II_F():
    """Steady current of L di/dt = −R i − K_e ḋ/r_p + V gives τ_m = 980 − 49 ω_m (mN·m, rpm)."""
    model = D.ReducedModel.from_airframe(BENCH)
    for rpm in (0.0, 5.0, 10.0, 19.36, 20.0):
        w = rpm * 2 * math.pi / 60
        i = D.motor_current_step(model, 0.0, model.V_supply, w * model.r_p, dt=1.0)
        assert 1000 * model.K_t * i == pytest.approx(980 - 49 * rpm, abs=1e-6)
    # the electrical transient has the L/R time constant
    i_inf = model.V_supply / model.R_m
    tau = model.L_m / model.R_m
    i = D.motor_current_step(model, 0.0, model.V_supply, 0.0, dt=tau)
    assert i == pytest.approx(i_inf * (1 - math.exp(-1)), rel=1e-12)


def test_equilibrium_pitch_is_the_stable_hanging_angle():
    model = D.ReducedModel.from_airframe(BENCH, pivot=(0.0, 0.0), fixed_inertia=0.015)
    arm = D.arm_terms(BENCH, _q((105, 115)))
    th = float(D.equilibrium_pitch(model, arm, 0.075))
    assert float(D.gravity_torque(model, arm, th, 0.075)) == pytest.approx(0.0, abs=1e-12)
    # restoring: a little more nose-up gives a nose-down torque
    assert float(D.gravity_torque(model, arm, th + 1e-3, 0.075)) < 0
    # hung at the hexacopter centre with 100 g at 7.5 cm the bench would hang nose down
    assert th < math.radians(-30)


def test_arm_terms_of_one_pose_are_the_batch_path():
    """The single-pose arm terms (plain floats, what the dynamic law asks every tick) equal the
    batch path to rounding, at rest, moving and accelerating, about any pivot."""
    rng = np.random.default_rng(5)
    for af in (FLIGHT, BENCH):
        for _ in range(20):
            q = _q(rng.uniform((95, 105), (130, 125)))
            qd, qdd = rng.normal(0, 0.5, 2), rng.normal(0, 3.0, 2)
            pivot = tuple(rng.uniform(-0.1, 0.1, 2))
            one = D.arm_terms(af, q, qd, qdd, pivot=pivot)
            batch = D.arm_terms(af, q[None], qd[None], qdd[None], pivot=pivot)
            for name in ("Mx", "Mz", "S2", "Q1", "Q2"):
                a, b = getattr(one, name), getattr(batch, name)[0]
                assert np.shape(a) == () and a == pytest.approx(b, rel=1e-9, abs=1e-12), name
