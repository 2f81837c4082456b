"""Slider PID (section V) and the slider set-point laws (2)+(4), (25)+(26)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.contracts import (
    ArmContext,
    Attitude,
    AttitudeTarget,
    BatterySample,
    ContactLoad,
    LawInputs,
    LawSetpoint,
    Phase,
    Station,
)
from companion.control import DynamicLaw, SliderPID, StaticLaw
from companion.laws import (
    LAWS,
    DynamicSliderLaw,
    LawSettings,
    OffSliderLaw,
    StaticSliderLaw,
    bench_law_names,
    law_names,
    make_law,
)
from mission import cog
from mission.airframe import load_airframe
from mission.errors import PanelsweepError
from mission.kinematics import servo_to_link

AF = load_airframe("paper-bench")
FLIGHT = load_airframe("f550")
Q0 = servo_to_link(np.radians([105.0, 115.0]))


def _velocity_source_slider(pid: SliderPID, target: float, x0: float, steps: int,
                            v_max: float = 0.0134, lo: float = 0.02275, hi: float = 0.37725):
    """A slider that moves at duty·v_max, stopped by its end switches; returns the history."""
    x, xs, us = x0, [], []
    for _ in range(steps):
        u = pid.update(target, x, at_start=x <= lo, at_end=x >= hi)
        x = min(max(x + u * v_max * pid.dt, lo), hi)
        xs.append(x)
        us.append(u)
    return np.array(xs), np.array(us)


# ---- SliderPID -----------------------------------------------------------------------------
def test_pid_is_the_papers_discrete_law_when_unsaturated():
    # u[k] = kp e[k] + ki ΔT Σ e[j] (+ derivative on the measurement, zero for a still slider)
    pid = SliderPID(kp=2.0, ki=3.0, kd=0.0, dt=0.01, tolerance_m=0.0)
    errs = [0.05, 0.04, 0.03, 0.02]
    for k, e in enumerate(errs):
        u = pid.update(0.1, 0.1 - e)
        assert u == pytest.approx(2.0 * e + 3.0 * 0.01 * sum(errs[:k + 1]))


def test_pid_output_is_saturated_to_unit_duty():
    pid = SliderPID.for_airframe(AF, rate_hz=100)
    assert pid.update(0.30, 0.05) == 1.0
    pid.reset()
    assert pid.update(0.05, 0.30) == -1.0


def test_pid_anti_windup_bounds_the_integral_and_avoids_overshoot():
    pid = SliderPID.for_airframe(AF, rate_hz=100)
    # a long saturated travel: 25 cm at 13.4 mm/s is ~19 s of full duty
    xs, _us = _velocity_source_slider(pid, 0.30, 0.05, steps=4000)
    assert abs(pid.ki * pid.integral) <= pid.integral_limit + 1e-12
    assert np.max(xs) <= 0.30 + 1e-3  # no windup overshoot beyond a millimetre
    assert abs(xs[-1] - 0.30) <= pid.tolerance_m + 1e-4
    # without anti-windup (plain integral, same gains) the same travel overshoots clearly
    x, integ, peak = 0.05, 0.0, 0.0
    for _ in range(4000):
        e = 0.30 - x
        integ += e * pid.dt
        u = float(np.clip(pid.kp * e + pid.ki * integ, -1, 1))
        x += u * 0.0134 * pid.dt
        peak = max(peak, x)
    assert peak > 0.30 + 5e-3


def test_pid_holds_inside_tolerance_and_respects_limit_switches():
    pid = SliderPID.for_airframe(AF)
    assert pid.update(0.1000, 0.1001) == 0.0
    pid.reset()
    # set-point beyond the end: the end switch forces zero duty and stops the integral
    u = pid.update(0.50, 0.37725, at_end=True)
    assert u == 0.0 and pid.integral == 0.0
    # but driving back away from the closed switch is allowed
    assert pid.update(0.30, 0.37725, at_end=True) < 0
    pid.reset()
    assert pid.update(0.0, 0.02275, at_start=True) == 0.0
    assert pid.update(0.1, 0.02275, at_start=True) > 0


def test_pid_settles_on_the_encoder_grid():
    pid = SliderPID.for_airframe(AF, rate_hz=100)
    res = AF.slider.metres_per_count
    x = 0.075
    for _ in range(3000):
        meas = round(x / res) * res  # quantised encoder reading
        u = pid.update(0.1234, meas)
        x += u * 0.0134 * pid.dt
    assert abs(x - 0.1234) < 1e-3


def test_pid_turns_the_motor_off_on_non_finite_input():
    pid = SliderPID.for_airframe(AF)
    pid.update(0.2, 0.1)
    integral = pid.integral
    assert pid.update(math.nan, 0.1) == 0.0
    assert pid.update(0.2, math.inf) == 0.0
    assert pid.integral == integral


def test_pid_rejects_bad_gains():
    with pytest.raises(PanelsweepError, match="kp"):
        SliderPID(kp=-1, ki=0, kd=0, dt=0.01)
    with pytest.raises(PanelsweepError, match="dt"):
        SliderPID(kp=1, ki=0, kd=0, dt=0)


# ---- laws ------------------------------------------------------------------------------------
def test_static_law_is_eq_2_and_4():
    law = StaticLaw(AF)
    q = servo_to_link(np.radians([109.0, 96.0]))
    assert law.setpoint(q) == pytest.approx(float(cog.static_law(AF, q)))
    # the t = 0 reference keeps the initial pose where it is and moves with the arm from there
    hold = StaticLaw(AF, hold=(Q0, 0.075))
    assert hold.setpoint(Q0) == pytest.approx(0.075, abs=1e-9)
    d = hold.setpoint(q)
    assert cog.system_cog(AF, q, d)[0] == pytest.approx(cog.system_cog(AF, Q0, 0.075)[0],
                                                        abs=1e-9)


def test_static_law_saturates_per_eq_4():
    # 100 g cannot hold the CoG under the hexacopter (x_M, the flight reference; paper-bench's
    # own reference is its initial pose's CoG): pinned at the end
    law = StaticLaw(AF, reference_x=AF.base.x_M_m)
    _, hi = cog.slider_limits(AF)
    assert law.setpoint(Q0) == pytest.approx(hi)
    assert law.unsaturated(Q0) > hi


def test_dynamic_law_reduces_to_static_law_at_rest_level():
    dyn = DynamicLaw(FLIGHT, omega=1.5)
    stat = StaticLaw(FLIGHT)
    for servo in ([105, 115], [109, 96], [118, 117], [123, 96]):
        q = servo_to_link(np.radians(servo))
        dyn.reset()
        assert dyn.setpoint(q, 0.0, 0.0, 0.0) == pytest.approx(stat.setpoint(q), abs=1e-9)


def test_dynamic_law_applies_the_outer_loop_through_eq_25():
    from mission import dynamics

    law = DynamicLaw(FLIGHT, omega=1.5, filter_hz=0.0)
    k1, k2, _ = dynamics.outer_loop_gains(1.5)
    q = servo_to_link(np.radians([109.0, 96.0]))
    th, thd = math.radians(-2.0), math.radians(3.0)
    got = law.setpoint(q, th, thd, 0.0)  # first call: x3 = 0
    want = dynamics.dynamic_law(FLIGHT, q, th, thd, -(k1 * th + k2 * thd),
                                d_c_inertia=None, model=law.model)
    assert got == pytest.approx(float(cog.saturate_slider(FLIGHT, want)))
    # a tilt changes the set-point (the law is closed on the measured pitch)
    law.reset()
    assert abs(law.setpoint(q, 0.0, 0.0, 0.0) - got) > 1e-3


def test_dynamic_law_integrator_and_anti_windup():
    law = DynamicLaw(FLIGHT, omega=1.0, filter_hz=0.0, max_rate_m_s=0.0)
    q = servo_to_link(np.radians([109.0, 96.0]))
    for k in range(200):
        law.setpoint(q, math.radians(-0.5), 0.0, 0.01 * k)
    assert law.x3 == pytest.approx(math.radians(0.5) * 1.99, rel=1e-6)  # x3 = ∫ -θ dt
    # pinned at the end stop by a large tilt, the integrator stops growing
    sat = DynamicLaw(AF, omega=1.0, filter_hz=0.0)
    for k in range(200):
        d = sat.setpoint(Q0, math.radians(-10.0), 0.0, 0.01 * k)
    assert d == pytest.approx(cog.slider_limits(AF)[1])
    assert abs(sat.x3) < 0.02


def test_dynamic_law_output_is_rate_limited_to_the_slider_speed():
    pivot = (float(cog.cog_in_body(AF, Q0, 0.075)[0]), 0.0)  # the bench hook: level at start
    law = DynamicLaw(AF, omega=1.0, filter_hz=0.0, pivot=pivot)
    assert law.max_rate_m_s == pytest.approx(AF.slider.max_speed_m_s)
    d = [law.setpoint(Q0, 0.0, 0.0, 0.0)]
    for k in range(1, 50):  # a sudden tilt asks for a big move: it comes at ≤ r_p ω_0
        d.append(law.setpoint(Q0, math.radians(3.0), 0.0, 0.01 * k))
    steps = np.abs(np.diff(d))
    assert steps.max() <= AF.slider.max_speed_m_s * 0.01 + 1e-12
    assert steps.max() > 0.5 * AF.slider.max_speed_m_s * 0.01


def test_dynamic_law_holds_on_a_missing_attitude():
    law = DynamicLaw(FLIGHT, omega=1.0)
    q = servo_to_link(np.radians([109.0, 96.0]))
    d1 = law.setpoint(q, 0.01, 0.0, 0.0)
    assert law.setpoint(q, math.nan, 0.0, 0.01) == d1
    assert math.isfinite(law.setpoint(q, 0.01, 0.0, 0.02))  # filters not poisoned


def test_the_law_registry_names_builds_and_refuses():
    assert law_names() == ("feedback", "feedback-stroke", "paper", "static", "off")
    # the paper's law (25) keeps its old name as an alias; the bench has no rotors: no feedback
    assert bench_law_names() == ("paper", "static", "dynamic")
    assert isinstance(make_law("off", AF), OffSliderLaw)
    assert isinstance(make_law("static", AF), StaticSliderLaw)
    assert isinstance(make_law("dynamic", AF, LawSettings(omega=2.0)), DynamicSliderLaw)
    assert isinstance(make_law("paper", AF, LawSettings(omega=2.0)), DynamicSliderLaw)
    assert all(LAWS[n].name == n for n in law_names())
    got = make_law("off", AF).setpoint(LawInputs(t=5.0, q_a=Q0, pitch=0.3, pitch_rate=0.1))
    assert got == LawSetpoint(AF.slider.d_c_initial_m, "off")
    with pytest.raises(PanelsweepError, match="unknown slider law"):
        make_law("pid", AF)
    with pytest.raises(PanelsweepError, match="q_a"):
        StaticLaw(AF).setpoint(np.array([1.0, 2.0, 3.0]))


def test_a_law_is_one_class_and_one_registry_line(monkeypatch):
    """A new law registered under a new name is what the loop runs and what ``fly --law``
    offers, with no other change."""
    from companion.cli import build_parser
    from companion.loops import ArmController
    from sim_bridge.sim_hw import standalone_sim_hardware

    class Half(StaticSliderLaw):
        name = "half"
        help = "half the static set-point"

        def setpoint(self, inputs: LawInputs) -> LawSetpoint:
            return LawSetpoint(0.5 * super().setpoint(inputs).d_c_m, self.name)

    monkeypatch.setitem(LAWS, "half", Half)
    assert "half" in law_names()
    hw = standalone_sim_hardware(FLIGHT)
    arm = ArmController(FLIGHT, hw, _LeaningVehicle(None), law=make_law("half", FLIGHT))
    arm.tick(0.0)
    assert arm.snap.law == "half"
    assert arm.snap.d_sp == pytest.approx(0.5 * StaticLaw(FLIGHT).setpoint(arm.q_cmd))
    hw.close()
    # the fly command's --law choices are read from the registry when the parser is built
    args = build_parser().parse_args(["fly", "m.yaml", "--law", "half"])
    assert args.law == "half"


def test_static_law_contact_feed_forward_plan_and_hold():
    """The static law: the contact-moment reference (2c) while a load is given and the machine
    is not held, else the plan's d_c(t), else (2)+(4) at the commanded q_a."""
    law = StaticSliderLaw(FLIGHT)
    eq = StaticLaw(FLIGHT)
    q = servo_to_link(np.radians([100.0, 120.0]))
    load = ContactLoad(1.0, math.radians(20))
    got = law.setpoint(LawInputs(t=0.0, q_a=q, pitch=0.0, pitch_rate=0.0, plan_d_c=0.1,
                                 contact=load))
    assert got.d_c_m == pytest.approx(eq.setpoint_contact(q, 1.0, math.radians(20)))
    assert got.cog_ref_m == pytest.approx(eq.last_contact_shift) and got.cog_ref_m != 0.0
    held = law.setpoint(LawInputs(t=0.0, q_a=q, pitch=0.0, pitch_rate=0.0, plan_d_c=0.1,
                                  contact=load, held=True))
    assert held == LawSetpoint(0.1, "static")
    plain = law.setpoint(LawInputs(t=0.0, q_a=q, pitch=0.0, pitch_rate=0.0))
    assert plain == LawSetpoint(pytest.approx(eq.setpoint(q)), "static")


def test_dynamic_law_runs_over_a_panel_only_and_restarts_when_it_takes_over():
    law = DynamicSliderLaw(FLIGHT, LawSettings(omega=1.5))
    eq = DynamicLaw(FLIGHT, omega=1.5)
    q = servo_to_link(np.radians([100.0, 120.0]))
    away = law.setpoint(LawInputs(t=0.0, q_a=q, pitch=0.02, pitch_rate=0.0, plan_d_c=0.12))
    assert away == LawSetpoint(0.12, "static")
    for k in range(5):
        over = law.setpoint(LawInputs(t=0.02 * k, q_a=q, pitch=0.02, pitch_rate=0.0,
                                      pitch_target=0.01, over_panel=True))
        want = eq.setpoint(q, 0.01, 0.0, 0.02 * k)   # pitch − the autopilot's target
        assert over == LawSetpoint(pytest.approx(want), "paper")
    # held, or no pitch: static; back over the panel, (25) starts over like a fresh one
    assert law.setpoint(LawInputs(t=0.2, q_a=q, pitch=0.02, pitch_rate=0.0, over_panel=True,
                                  held=True)).law == "static"
    again = law.setpoint(LawInputs(t=0.3, q_a=q, pitch=0.02, pitch_rate=0.0, over_panel=True))
    assert again.d_c_m == pytest.approx(DynamicLaw(FLIGHT, omega=1.5).setpoint(q, 0.02, 0.0, 0.3))


# ---- contact-moment feed-forward (2c) and the compensation metrics -------------------------
def _rotor_pitch_torque(af, q_a, d_c, force_n, tilt):
    """Independent balance: the rotors' pitch differential Σ x_i f_i (N·m) a level hover needs
    about the composite CoG, with thrust T = M g + F_z, for arm pose q_a, slider d_c and the
    panel's normal force (the plant's sign conventions, sim_bridge/vehicle.py _integrate)."""
    from mission.kinematics import forward_kinematics

    g = 9.80665
    m_T, M = af.m_T, af.hexacopter.mass_kg + af.m_T
    c = cog.cog_in_body(af, q_a, d_c)
    r = m_T * c / M                                            # composite CoG in F_B
    p = forward_kinematics(af, q_a).brush - cog.hexacopter_centre(af)
    F = force_n * np.array([-math.sin(tilt), -math.cos(tilt)])  # outward panel normal
    T = M * g + F[1]
    tau_other = -r[0] * T + (p[1] - r[1]) * F[0] - (p[0] - r[0]) * F[1]
    return -tau_other


def test_contact_reference_cancels_the_rotor_differential():
    from mission.compensation import contact_cog_offset_x, contact_reference_x

    q = np.array([0.74, 1.0])
    tilt = math.radians(20)
    assert float(contact_cog_offset_x(FLIGHT, q, 0.0, tilt)) == 0.0
    ref = float(contact_reference_x(FLIGHT, q, 1.5, tilt))
    d = float(cog.static_slider_setpoint(FLIGHT, q, reference_x=ref))  # unsaturated
    assert abs(_rotor_pitch_torque(FLIGHT, q, d, 1.5, tilt)) < 1e-9
    # the plain static law (2) leaves the contact moment for the rotors: ~0.6 N·m nose-down
    d2 = float(cog.static_slider_setpoint(FLIGHT, q))
    assert _rotor_pitch_torque(FLIGHT, q, d2, 1.5, tilt) < -0.4
    # an upward push ahead of the CoG wants the CoG forward: the counterweight moves forward
    assert ref > cog.cog_reference(FLIGHT) + 0.03
    # vectorised over poses and forces
    qs = np.stack([q, q + 0.1])
    assert contact_cog_offset_x(FLIGHT, qs, np.array([1.0, 2.0]), tilt).shape == (2,)


def test_static_law_with_contact_load():
    law = StaticLaw(FLIGHT)
    q = np.array([0.74, 1.0])
    assert law.setpoint_contact(q, 0.0, 0.3) == law.setpoint(q)
    d = law.setpoint_contact(q, 1.5, math.radians(20))
    lo, _ = cog.slider_limits(FLIGHT)
    assert lo <= d < law.setpoint(q) - 0.05
    with pytest.raises(PanelsweepError, match="contact force"):
        law.setpoint_contact(q, -1.0, 0.3)


def test_motor_imbalance_is_the_signed_front_rear_differential():
    from companion.sim_metrics import motor_imbalance
    from sim_bridge.vehicle import HEXA_X_MOTORS

    arm = 0.275
    x = arm * np.cos(np.radians([a for a, _ in HEXA_X_MOTORS]))
    assert motor_imbalance(np.full(6, 8.0), x, arm) == pytest.approx(0.0, abs=1e-12)
    f = 8.0 + 0.5 * x / arm                      # a pure pitch torque
    eta = float(motor_imbalance(f, x, arm))
    assert eta > 0 and eta == pytest.approx((f @ x) / (arm * f.sum()))
    assert float(motor_imbalance(8.0 - 0.5 * x / arm, x, arm)) == pytest.approx(-eta)
    # roll and yaw differentials do not count
    y = arm * np.sin(np.radians([a for a, _ in HEXA_X_MOTORS]))
    assert float(motor_imbalance(8.0 + 0.5 * y / arm, x, arm)) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(motor_imbalance(np.zeros(6), x, arm))


def test_window_masks_exclude_contact_and_its_release_transient():
    from companion.sim_metrics import window_masks

    t = np.arange(0.0, 20.0, 0.1)
    force = np.where((t >= 5.0) & (t < 8.0), 2.0, 0.0)
    near = t >= 1.0
    brush, free = window_masks(t, force, near, quiet_before_s=3.0, quiet_after_s=0.5)
    assert np.array_equal(brush, force > 0)
    assert not np.any(free & brush)
    assert not free[t < 1.0].any()                    # not near a panel
    assert not free[(t > 4.55) & (t < 5.0)].any()     # just before contact
    assert not free[(t >= 8.0) & (t < 10.95)].any()   # release transient
    assert free[(t > 1.05) & (t < 4.45)].all() and free[t > 11.05].all()


class _LeaningVehicle:
    """A :class:`companion.contracts.VehicleState` holding a 3° nose-down lean the autopilot
    asked for; ``target`` (roll, pitch) or None: no target known."""

    in_control = True
    link_ok = True

    def __init__(self, target):
        self._target = target

    def attitude(self) -> Attitude:
        return Attitude(0.0, 0.0, -0.0524, 0.0, 0.0)

    def attitude_target(self) -> AttitudeTarget | None:
        return None if self._target is None else AttitudeTarget(0.0, *self._target)

    def position(self):
        return None

    def velocity(self):
        return None

    def position_accuracy(self):
        return None

    def setpoint(self):
        return None

    def landed(self) -> bool:
        return False

    def battery(self) -> BatterySample:
        return BatterySample(16.0, 10.0)

    def battery_remaining(self):
        return None

    def motor_imbalance(self) -> float:
        return float("nan")

    def motor_eta(self) -> float:
        return float("nan")


class _RecordingEquation(DynamicLaw):
    """(25) that records the pitch it is fed."""

    def __init__(self, af):
        super().__init__(af)
        self.pitch = []

    def setpoint(self, q_a, pitch=0.0, pitch_rate=0.0, t=0.0, **kw):
        self.pitch.append(pitch)
        return 0.2


@pytest.mark.parametrize("target, law_in, err", [((0.0, -0.0524), 0.0, 0.0),
                                                  (None, -0.0524, None)])
def test_dynamic_law_and_pitch_error_use_pitch_minus_the_autopilots_target(target, law_in, err):
    """In flight the autopilot leans the vehicle on purpose: (25) is fed pitch − target and the
    logged pitch error is the same difference; without a target the law gets the pitch (hook
    bench) and the error is unknown (NaN)."""
    import math as _m

    from companion.loops import ArmController
    from sim_bridge.sim_hw import standalone_sim_hardware

    af = load_airframe("f550")
    hw = standalone_sim_hardware(af)
    law = DynamicSliderLaw(af)
    rec = _RecordingEquation(af)
    law._eq = rec
    arm = ArmController(af, hw, _LeaningVehicle(target), law=law)
    arm.set_context(ArmContext(Phase.CLEAN, "P", "1/1", True))
    arm.tick(0.0)
    assert rec.pitch == [pytest.approx(law_in)]
    assert arm.snap.law == "paper"
    if err is None:
        assert _m.isnan(arm.snap.pitch_err)
    else:
        assert arm.snap.pitch_err == pytest.approx(err)
    hw.close()


class _OffsetVehicle(_LeaningVehicle):
    """Level, on heading ``yaw``, its measured position ``offset`` (3,) m from ``target``."""

    def __init__(self, target, offset, yaw):
        super().__init__(None)
        self._pos = np.asarray(target, float) + np.asarray(offset, float)
        self._yaw = yaw

    def attitude(self) -> Attitude:
        return Attitude(0.0, 0.0, 0.0, self._yaw, 0.0)

    def position(self):
        return self._pos


@pytest.mark.parametrize("along_on, along_left_mm", [(True, 0.0), (False, 20.0)])
def test_arm_runs_the_brush_along_its_line_by_the_measured_along_track_error(along_on,
                                                                              along_left_mm):
    """The vehicle measured 20 mm ahead along the stroke, 10 mm to the side and 10 mm low: the
    arm takes out the along-stroke 20 mm (low-passed) and leaves the side (not in its plane) and
    the height (the holder's) alone."""
    import math as _m

    from companion.loops import ArmController
    from companion.pose_correction import brush_point_ned
    from mission.kinematics import inverse_kinematics
    from sim_bridge.sim_hw import standalone_sim_hardware

    af = load_airframe("f550")
    hw = standalone_sim_hardware(af)
    yaw = _m.radians(30)
    fwd = np.array([_m.cos(yaw), _m.sin(yaw), 0.0])
    side = np.array([-_m.sin(yaw), _m.cos(yaw), 0.0])
    target = np.array([5.0, 3.0, -1.0])
    offset = 0.02 * fwd + 0.01 * side + np.array([0.0, 0.0, 0.01])
    arm = ArmController(af, hw, _OffsetVehicle(target, offset, yaw),
                        law=make_law("static", af))
    arm.correct_along_track = along_on
    ik = inverse_kinematics(af, np.array([0.45, 0.20]))
    q_plan = np.asarray(ik.q[0, :2] if ik.ok[0] else ik.q[np.argmax(ik.ok), :2], float)
    arm.set_station(Station(target, yaw, _m.radians(20), q_plan))
    for _ in range(600):   # 12 s at 50 Hz: the 2 s low-pass and the rate limit have settled
        q = arm._pose_corrected(q_plan, True)
    planned = brush_point_ned(af, q_plan, target, (0.0, 0.0, yaw))
    got = brush_point_ned(af, q, target + offset, (0.0, 0.0, yaw))
    d = got - planned
    assert float(d @ fwd) * 1000 == pytest.approx(along_left_mm, abs=1.0)
    assert float(d @ side) == pytest.approx(0.01, abs=1e-6)   # across: not in the arm's plane
    assert d[2] == pytest.approx(0.01, abs=1e-3)              # height: left to the holder
    hw.close()
