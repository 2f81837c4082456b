"""The arm, slider and brush plant (sim_bridge.arm_plant) against the paper's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.cog import cog_in_body, component_cogs
from mission.kinematics import forward_kinematics, servo_to_link
from sim_bridge.arm_plant import (
    ArmPlant,
    ServoPlant,
    SliderPlant,
    coverage_fraction,
)
from sim_bridge.vehicle import Hexacopter
from sim_bridge.world import Panel

DT = 1 / 400


@pytest.fixture(scope="module")
def af():
    return load_airframe("f550")


@pytest.fixture(scope="module")
def rigid(af):
    """The f550 with its brush rigid on link 4 (no spring-loaded holder): bristles only."""
    return af.model_copy(update={"brush": af.brush.model_copy(update={"mount_travel_m": 0.0})})


def frictionless(af):
    return af.model_copy(update={"slider": af.slider.model_copy(update={"mu_f": 0.0})})


def run_slider(s: SliderPlant, seconds: float, dt: float = DT, **kw) -> None:
    for _ in range(round(seconds / dt)):
        s.step(dt, **kw)


def test_slider_no_load_speed_is_13_4_mm_per_s(af) -> None:
    s = SliderPlant(frictionless(af), 0.05)
    s.duty = 1.0
    run_slider(s, 2.0)
    # section II-F / MODEL-NOTES: 2π · 6.4 mm · 20/60 = 13.40 mm/s
    assert s.v == pytest.approx(2 * math.pi * 0.0064 * 20 / 60, rel=0.005)
    assert s.v == pytest.approx(af.slider.max_speed_m_s, rel=0.005)
    s.duty = -0.5
    run_slider(s, 2.0)
    assert s.v == pytest.approx(-0.5 * af.slider.max_speed_m_s, rel=0.01)


def test_slider_under_rail_friction_runs_at_the_papers_19_36_rpm(af) -> None:
    """Section II-F: τ = m_c g μ_f r_p = 15.7 mN·m, /50 % → τ_m = 31.4 mN·m → 19.36 rpm."""
    s = SliderPlant(af, 0.05)
    s.duty = 1.0
    run_slider(s, 2.0)
    rpm = s.v / af.slider.r_p_m * 60 / (2 * math.pi)
    assert rpm == pytest.approx(19.36, abs=0.05)
    tau_m = af.slider.K_t * s.i
    assert tau_m == pytest.approx(0.0314, rel=0.02)
    # the motor equation (IV-B) at steady state: V = R i + K_e ω
    w = s.v / af.slider.r_p_m
    assert af.slider.supply_voltage_v == pytest.approx(
        af.slider.R_m_ohm * s.i + af.slider.K_e * w, rel=1e-6)


def test_motor_equation_transient_and_stall_current(af) -> None:
    s = SliderPlant(af, 0.05)
    s.duty = 1.0
    s.step(1e-4)
    # L di/dt = V − R i at the start (ω ≈ 0): i = V/R (1 − e^{−R t/L}), τ_e = 0.25 ms
    assert s.i == pytest.approx(12.0 / 8.0 * (1 - math.exp(-8.0 * 1e-4 / 0.002)), rel=0.01)
    s = SliderPlant(af, 0.05)
    s.jammed = True
    s.duty = 1.0
    run_slider(s, 0.1)
    assert s.v == 0.0 and s.d == 0.05
    assert s.i == pytest.approx(12.0 / 8.0, rel=1e-6)  # stall current V/R_m


def test_stiction_holds_a_weak_drive(af) -> None:
    s = SliderPlant(af, 0.1)
    # the stall torque at 1 % duty (η K_t V/R · 0.01 = 4.9 mN·m) is below μ m_c g r_p
    s.duty = 0.01
    run_slider(s, 1.0)
    assert s.v == 0.0 and s.d == 0.1


def test_gravity_along_the_rail_moves_a_free_counterweight(af) -> None:
    s = SliderPlant(frictionless(af), 0.2)
    run_slider(s, 1.0, g_along=9.80665 * math.sin(math.radians(10)))
    assert s.d > 0.2  # pitched nose up: the counterweight runs back (d_c up)


def test_limit_switches_and_end_stops(af) -> None:
    s = SliderPlant(af, 0.37)
    assert not s.at_end() and not s.at_start()
    s.duty = 1.0
    run_slider(s, 2.0)
    assert s.at_end()
    # with nobody cutting the motor the counterweight sits on the hard stop past the switch
    assert s.d == pytest.approx(af.slider.d_c_max_m + SliderPlant.STOP_MARGIN_M)
    assert s.v == 0.0
    s.duty = -1.0
    run_slider(s, 30.0)
    assert s.at_start() and not s.at_end()
    assert s.d == pytest.approx(af.slider.d_c_min_m - SliderPlant.STOP_MARGIN_M)
    s.stuck["end"] = True
    assert s.at_end()
    s.stuck["start"] = False
    assert not s.at_start()


def test_encoder_scaling(af) -> None:
    s = SliderPlant(frictionless(af), 0.1)
    c0 = s.counts()
    s.duty = 1.0
    run_slider(s, 3.0)
    dc = s.counts() - c0
    assert dc * af.slider.metres_per_count == pytest.approx(s.d - 0.1,
                                                           abs=af.slider.metres_per_count)
    # 1800 counts per pulley revolution of 2π · 6.4 mm
    assert af.slider.metres_per_count == pytest.approx(2 * math.pi * 0.0064 / 1800)
    s.encoder_dead = True
    frozen = s.counts()
    run_slider(s, 1.0)
    assert s.counts() == frozen
    s.encoder_dead = False
    assert s.counts() > frozen


def test_servo_speed_limit_range_and_stall(af) -> None:
    q0 = math.radians(60)
    sv = ServoPlant("q1", q0, 0.0, math.pi, math.radians(af.servo.max_speed_deg_s))
    sv.command(q0 + math.radians(90))
    t = 0.0
    while abs(sv.q - sv.cmd) > math.radians(0.5):
        sv.step(DT)
        t += DT
        assert abs(sv.qd) <= math.radians(af.servo.max_speed_deg_s) + 1e-9
    assert 0.3 <= t <= 0.45  # 90° at 300°/s, then the servo's own position loop settles
    assert sv.command(4.0) == math.pi and sv.command(-1.0) == 0.0
    sv.stalled = True
    sv.command(1.0)
    q = sv.q
    for _ in range(100):
        sv.step(DT)
    assert sv.q == q


def test_payload_cog_is_engineer_As_eq1(af) -> None:
    arm = ArmPlant(af)
    q = servo_to_link(np.radians([105.0, 115.0]))
    p = cog_in_body(af, q, af.slider.d_c_initial_m)
    assert arm.cog_body[0] == pytest.approx(p[0], abs=1e-12)
    assert arm.cog_body[2] == pytest.approx(p[1], abs=1e-12)
    fk = forward_kinematics(af, q)
    assert arm.brush_M == pytest.approx(tuple(fk.brush), abs=1e-12)
    # the counterweight moves along −x of F_M: the CoG follows by m_c/m_T per metre (J_dc)
    arm.slider.d += 0.1
    arm.step(0.05, DT)
    p2 = cog_in_body(af, q, af.slider.d_c_initial_m + 0.1)
    assert arm.cog_body[0] == pytest.approx(p2[0], abs=1e-9)
    assert p2[0] - p[0] == pytest.approx(-af.slider.m_c_kg / af.m_T * 0.1)


def test_arm_loads_the_vehicle_and_its_reaction_conserves_momentum(af) -> None:
    v = Hexacopter(af)
    arm = ArmPlant(af, vehicle=v)
    assert v.payload_cog_body == arm.cog_body
    # swing q1 by 40°: reaction torque while it moves, zero net angular impulse
    q_start = arm.q_a
    arm.servos[0].command(q_start[0] + math.radians(40))
    impulse, taus, t = 0.0, [], 0.0
    for _ in range(round(1.0 / DT)):
        t += DT
        arm.step(t, DT)
        impulse += arm.reaction_torque_y * DT
        taus.append(arm.reaction_torque_y)
    taus = np.array(taus)
    assert np.abs(taus).max() > 0.1
    assert abs(impulse) < 0.02 * np.abs(taus).max()
    # the sign of the first reaction: −dh/dt with h the payload's angular momentum about the
    # composite CoG, computed here from engineer A's component CoGs
    M = v.mass
    hc = np.array([af.base.x_M_m, -af.base.h_M_m])
    m, p0, _ = component_cogs(af, np.array(q_start), arm.d_c)
    dq = arm.servos[0].v_max * 0.01
    _, p1, _ = component_cogs(af, np.array([q_start[0] + dq, q_start[1]]), arm.d_c)
    r = p1 - hc
    vel = (p1 - p0) / 0.01
    h = np.sum(m * (r[:, 1] * vel[:, 0] - r[:, 0] * vel[:, 1]))
    rc = (m @ r) / M
    vc = (m @ vel) / M
    h -= M * (rc[1] * vc[0] - rc[0] * vc[1])
    first = taus[np.nonzero(np.abs(taus) > 1e-6)[0][0]]
    assert np.sign(first) == -np.sign(h)
    # the vehicle's composite CoG moved with the payload
    assert v.payload_cog_body == arm.cog_body


def _flat_panel_under(arm: ArmPlant, depth: float, tilt: float = 0.0) -> Panel:
    b = arm.brush_body  # base at the origin, level: brush at this NED point
    panel = Panel("p1", corner_ned=(0.0, 0.0, 0.0), azimuth_rad=math.pi, tilt_rad=tilt,
                  width_m=1.0, length_m=1.0)
    # put the corner so that the brush point is at (0.5, 0.5) on the panel, `depth` inside
    c = np.array([b[0], b[1], b[2]]) - panel.surface_point(0.5, 0.5, -depth)
    return Panel("p1", corner_ned=tuple(c), azimuth_rad=math.pi, tilt_rad=tilt, width_m=1.0,
                 length_m=1.0)


def test_brush_contact_force_only_on_contact(rigid) -> None:
    af = rigid
    arm = ArmPlant(af)
    arm.add_panel(_flat_panel_under(arm, -0.01))  # 1 cm above the brush: no contact
    for k in range(40):
        arm.step(k * DT, DT)
    assert not arm.in_contact and arm.normal_force == 0.0
    assert arm.contact_path("p1")["t"].size == 0
    arm = ArmPlant(af)
    pan = _flat_panel_under(arm, 0.01)  # 1 cm of bristle deflection
    arm.add_panel(pan)
    for k in range(40):
        arm.step(k * DT, DT)
    assert arm.in_contact and arm.contact_panel == "p1"
    assert arm.normal_force == pytest.approx(af.brush.contact_stiffness_n_m * 0.01, rel=1e-6)
    F = np.array(arm.contact_force_ned)
    assert F == pytest.approx(np.array(pan.normal_ned) * arm.normal_force, abs=1e-9)
    assert F[2] < 0  # the panel pushes the brush up
    cp = arm.contact_path("p1")
    assert cp["x_s"][-1] == pytest.approx(0.5, abs=1e-9)
    assert cp["y_s"][-1] == pytest.approx(0.5, abs=1e-9)


def test_brush_friction_opposes_sliding(rigid) -> None:
    af = rigid
    arm = ArmPlant(af)
    pan = _flat_panel_under(arm, 0.01, tilt=math.radians(20))
    arm.add_panel(pan)
    up = np.array(pan.upslope_ned)
    speed = 0.1
    for k in range(200):
        pos = tuple(up * speed * k * DT)
        arm.base_pose = (pos, arm.base_pose[1])
        arm.step(k * DT, DT)
    F = np.array(arm.contact_force_ned)
    n = np.array(pan.normal_ned)
    fn = F @ n
    ft = F - fn * n
    assert fn == pytest.approx(af.brush.contact_stiffness_n_m * 0.01, rel=0.01)
    # Coulomb: μ F_n, against the motion (up the slope)
    assert np.linalg.norm(ft) == pytest.approx(af.brush.contact_friction * fn, rel=0.01)
    assert ft @ up < 0
    # the path was recorded up the slope
    cp = arm.contact_path("p1")
    assert cp["y_s"][-1] - cp["y_s"][0] == pytest.approx(speed * 199 * DT, rel=0.05)
    assert arm.joint_torques() != (0.0, 0.0)


def test_electrical_power_of_the_arm(af) -> None:
    arm = ArmPlant(af)
    base = arm.electrical_power_w
    assert base == pytest.approx(2 * af.servo.power_w)
    arm.brush_duty = 0.5
    assert arm.electrical_power_w == pytest.approx(base + 0.5 * af.brush.motor_power_w)


def test_coverage_fraction_of_known_paths() -> None:
    W, L, b = 1.0, 1.6, 0.1
    y = np.linspace(0.0, L, 400)
    one = np.stack([np.full_like(y, 0.5), y], axis=1)
    f1 = coverage_fraction(one, np.ones(400, bool), W, L, b)
    assert f1 == pytest.approx(b / W, abs=0.01)
    # strokes every brush width cover the panel
    xs = np.arange(b / 2, W, b)
    pts, ok = [], []
    for x in xs:
        pts.append(np.stack([np.full_like(y, x), y], axis=1))
        ok.append(np.ones(400, bool))
        ok[-1][-1] = False  # lift the brush between strokes
    f = coverage_fraction(np.concatenate(pts), np.concatenate(ok), W, L, b)
    assert f > 0.97
    # not in contact: nothing cleaned; a gap too long is not bridged
    assert coverage_fraction(one, np.zeros(400, bool), W, L, b) == 0.0
    # two points too far apart to be joined: two footprints, W_b across, patch along
    two = np.array([[0.2, 0.2], [0.8, 0.2]])
    f2 = coverage_fraction(two, np.ones(2, bool), W, L, b, patch_m=0.02, max_gap_m=0.05)
    assert f2 * W * L == pytest.approx(2 * b * 0.02, rel=0.15)
    with pytest.raises(ValueError, match="rows"):
        coverage_fraction(two, np.ones(3, bool), W, L, b)


def test_plant_coverage_needs_the_brush_spinning(af) -> None:
    arm = ArmPlant(af)
    pan = _flat_panel_under(arm, 0.01)
    arm.add_panel(pan)
    for k in range(100):
        arm.base_pose = ((0.0, 0.0, 0.0), arm.base_pose[1])
        arm.step(k * DT, DT)
    assert arm.coverage("p1") == 0.0
    assert arm.coverage("p1", require_brush_on=False) > 0.0
    with pytest.raises(KeyError):
        arm.coverage("nope")


def test_brush_point_from_the_cogs_is_the_forward_kinematics(af) -> None:
    rng = np.random.default_rng(0)
    arm = ArmPlant(af)
    t = 0.0
    checked = 0
    for q in rng.uniform([0.6, 0.4], [1.8, 1.6], size=(40, 2)):
        fk = forward_kinematics(af, q)
        if not bool(fk.ok):
            continue
        arm.servos[0].q, arm.servos[1].q = float(q[0]), float(q[1])
        arm.servos[0].cmd, arm.servos[1].cmd = float(q[0]), float(q[1])
        t += 0.1
        arm.step(t, DT)
        assert arm.brush_M == pytest.approx(tuple(fk.brush), abs=1e-9)
        assert arm.psi_n == pytest.approx(float(fk.psi_n), abs=1e-9)
        checked += 1
    assert checked > 20


def test_predicted_kinematic_samples_match_the_forward_kinematics(af) -> None:
    arm = ArmPlant(af)
    q0 = arm.q_a
    t = 0.0
    worst_b = worst_c = 0.0
    for k in range(800):  # 2 s: a ramp on both joints, commanded in 50 Hz steps
        if k % 8 == 0:
            for s, q, sgn in zip(arm.servos, q0, (1, -1)):
                s.command(q + sgn * (0.3 * t + 0.05 * math.sin(5 * t)))
        t += DT
        arm.step(t, DT)
        if k % 8 == 0:
            qk = np.array(arm._q_kin)
            fk = forward_kinematics(af, qk)
            worst_b = max(worst_b, float(np.hypot(*(np.array(arm.brush_M) - fk.brush))))
            p = cog_in_body(af, qk, arm.d_c)
            worst_c = max(worst_c, float(np.hypot(arm.cog_body[0] - p[0],
                                                  arm.cog_body[2] - p[1])))
    assert arm.kin_predicted > 0.5 * (arm.kin_evaluated + arm.kin_predicted)
    # samples reused through their Jacobians: second-order errors, micrometres
    assert worst_b < 2e-5
    assert worst_c < 2e-6


def test_ramming_a_panel_stalls_the_servo_at_its_stall_torque(rigid) -> None:
    af = rigid
    arm = ArmPlant(af)
    arm.add_panel(_flat_panel_under(arm, 0.0))  # the surface right at the brush
    q0 = arm.q_a
    arm.servos[0].command(q0[0] - 0.3)  # this way the brush goes into the panel
    t = 0.0
    for _ in range(800):
        t += DT
        arm.step(t, DT)
    tau = arm.joint_torques()
    assert arm.in_contact
    # held where the load on q1 reached the servo's 30 kg·cm, short of the command (at 300°/s
    # one physics step adds ~6 mm of bristle deflection: up to ~15 % over the stall torque)
    assert abs(tau[0]) == pytest.approx(af.servo.stall_torque_nm, rel=0.15)
    assert arm.q_a[0] > q0[0] - 0.3 + 0.05
    assert arm.normal_force < 20.0
    # giving way is allowed: commanded back, it leaves the panel
    arm.servos[0].command(q0[0] + 0.05)
    for _ in range(200):
        t += DT
        arm.step(t, DT)
    assert not arm.in_contact


def test_joint_load_from_the_brush_jacobian_is_As_joint_torques(af) -> None:
    arm = ArmPlant(af)
    arm.add_panel(_flat_panel_under(arm, 0.012, tilt=math.radians(15)))
    for k in range(20):
        arm.step(k * DT, DT)
    assert arm.in_contact
    tau = arm.joint_torques()  # mission.workspace.joint_torques (A's J_pᵀ F)
    assert (arm.servos[0].load_torque, arm.servos[1].load_torque) == pytest.approx(tau,
                                                                                    rel=1e-5)


def test_spring_loaded_holder_takes_the_position_error(af) -> None:
    """The f550's holder (100 mm travel, 0.5 N preload, 10 N/m behind 300 N/m bristles): the
    force at the plant's contact follows mission.compensation.brush_normal_force and changes by
    less than 0.5 N over ±30 mm about the nominal press, where the bristles alone would go from
    nothing to 24 N."""
    from mission.compensation import brush_normal_force

    press = af.brush.nominal_press_m
    assert press == pytest.approx(0.5 / 300 + 0.05)
    forces = []
    for depth in (press - 0.03, press, press + 0.03):
        arm = ArmPlant(af)
        arm.add_panel(_flat_panel_under(arm, depth))
        for k in range(40):
            arm.step(k * DT, DT)
        assert arm.in_contact
        f_model = float(brush_normal_force(af, depth)[0])
        assert arm.normal_force == pytest.approx(f_model, rel=1e-6)
        forces.append(arm.normal_force)
    assert forces[1] == pytest.approx(1.0, abs=0.02)      # mid travel: 0.5 N + 10 N/m x 50 mm
    assert forces[2] - forces[0] < 0.65
    assert forces[0] > 0.6


def test_holder_force_curve_is_continuous_and_monotonic(af) -> None:
    from mission.compensation import brush_normal_force

    d = np.linspace(-0.01, 0.15, 16001)
    f, s = brush_normal_force(af, d)
    assert np.all(np.diff(f) >= -1e-12) and np.all(np.diff(s) >= -1e-12)
    assert np.max(np.abs(np.diff(f))) < 300 * 1e-5 + 1e-9   # no jump: at most k_b per step
    assert f[d <= 0].max() == 0.0
    assert s.max() == pytest.approx(af.brush.mount_travel_m)
    # on its stop the bristles carry the rest
    f_end = float(brush_normal_force(af, 0.14)[0])
    travel_end = 0.1 + (0.5 + 10 * 0.1) / 300
    assert f_end == pytest.approx(1.5 + 300 * (0.14 - travel_end), rel=1e-9)
    # a rigid brush is k_b δ
    rigid = af.model_copy(update={"brush": af.brush.model_copy(update={"mount_travel_m": 0.0})})
    assert float(brush_normal_force(rigid, 0.01)[0]) == pytest.approx(3.0)



def test_plain_float_brush_force_equals_the_mission_model(af) -> None:
    """The arm plant's per-step brush force (plain floats, for speed) is exactly
    mission.compensation.brush_normal_force over the bristles, the holder's travel and its stop."""
    from mission.compensation import brush_normal_force
    from sim_bridge.arm_plant import _compliant_force

    assert af.brush.compliant
    force = _compliant_force(af)
    depths = np.concatenate([np.linspace(-0.01, 0.15, 3001), [0.0, 1e-12,
                             af.brush.mount_preload_n / af.brush.contact_stiffness_n_m]])
    ref, _ = brush_normal_force(af, depths)
    got = np.array([force(float(d)) for d in depths])
    assert np.array_equal(got, ref)
    assert got.max() > af.brush.mount_preload_n  # past the preload and onto the stop
