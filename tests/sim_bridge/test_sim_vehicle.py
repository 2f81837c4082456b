"""The hexacopter plant (sim_bridge.vehicle): hover, steps, CoG offset vs a static moment balance,
wind, battery sag, ground contact, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from sim_bridge.contracts import PositionTarget, VehicleModel
from sim_bridge.vehicle import (
    HEXA_X_MOTORS,
    ControllerGains,
    G,
    Hexacopter,
    Wind,
    lipo_ocv,
    mixer_matrix,
    sqrt_controller,
)

DT = 1 / 400


@pytest.fixture(scope="module")
def af():
    return load_airframe("f550")


def fly(v: Hexacopter, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        v.step(DT)


def hovering(af, cog=(0.0, 0.0, 0.05), **kw) -> Hexacopter:
    v = Hexacopter(af, **kw)
    v.set_payload(cog)
    v.retune()
    v.place((0.0, 0.0, -5.0), airborne=True)
    return v


def test_implements_the_contract(af) -> None:
    v: VehicleModel = Hexacopter(af)
    st = v.state
    assert st.motors.shape == (6,) and not st.armed and st.landed
    assert st.battery_v == pytest.approx(af.battery.cells * af.battery.cell_full_v, rel=1e-6)


def test_mixer_matrix_is_the_arducopter_hexa_x(af) -> None:
    A = mixer_matrix(0.275, 0.016)
    # motor 1 at 90° (right), CW: pushes the right side up (−roll), yaw factor −1
    assert A[:, 0] == pytest.approx([1.0, -0.275, 0.0, -0.016], abs=1e-12)
    # motor 3 at −30° (front left): nose up, left side up
    assert A[1, 2] > 0 and A[2, 2] > 0
    # equal thrusts: no net torque
    assert A[1:] @ np.ones(6) == pytest.approx(np.zeros(3), abs=1e-12)
    assert [m[1] for m in HEXA_X_MOTORS] == [-1, 1, -1, 1, 1, -1]


def test_sqrt_controller_is_linear_near_and_braking_far() -> None:
    assert sqrt_controller(0.1, 1.0, 2.5) == pytest.approx(0.1)
    # far away: the speed from which the accel limit stops it in the remaining distance
    v = sqrt_controller(10.0, 1.0, 2.5)
    assert v == pytest.approx(math.sqrt(2 * 2.5 * (10.0 - 2.5 / 2)))
    assert sqrt_controller(-10.0, 1.0, 2.5) == -v


def test_hover_holds_position_and_attitude(af) -> None:
    v = hovering(af)
    v.set_target(None)
    fly(v, 10.0)
    st = v.state
    assert np.linalg.norm(st.pos_ned - [0, 0, -5]) < 0.03
    assert np.all(np.abs(st.rpy[:2]) < math.radians(0.5))
    # hover thrust: the rotors carry the weight
    assert sum(v.rotor_thrusts) == pytest.approx(v.mass * G, rel=0.01)
    assert not st.landed and st.armed


def test_step_in_position_target_is_reached(af) -> None:
    v = hovering(af)
    v.set_target(PositionTarget(pos_ned=np.array([5.0, -3.0, -8.0]), yaw=math.radians(60)))
    peak = 0.0
    for _ in range(round(12 / DT)):
        v.step(DT)
        peak = max(peak, v.state.pos_ned[0])
    st = v.state
    assert np.linalg.norm(st.pos_ned - [5.0, -3.0, -8.0]) < 0.1
    assert st.rpy[2] == pytest.approx(math.radians(60), abs=math.radians(1))
    assert peak < 5.3  # the sqrt controller brakes: small overshoot only
    # speed limits honoured on the way
    v.set_target(PositionTarget(pos_ned=np.array([25.0, -3.0, -8.0]), max_speed_xy=2.0))
    fly(v, 6.0)
    assert np.linalg.norm(v.state.vel_ned[:2]) == pytest.approx(2.0, abs=0.15)


def test_velocity_target_and_nan_axes(af) -> None:
    v = hovering(af)
    v.set_target(PositionTarget(pos_ned=np.array([np.nan, np.nan, -5.0]),
                                vel_ned=np.array([1.0, 0.5, 0.0])))
    fly(v, 8.0)
    st = v.state
    assert st.vel_ned[:2] == pytest.approx([1.0, 0.5], abs=0.05)
    assert st.pos_ned[2] == pytest.approx(-5.0, abs=0.05)


def _composite_offset(v: Hexacopter) -> float:
    return v.composite_cog_body[0]


def test_cog_offset_motor_imbalance_matches_static_moment_balance(af) -> None:
    x_pay = 0.10  # payload CoG 10 cm ahead of the hexacopter centre
    v = hovering(af, cog=(0.0, 0.0, 0.05))
    fly(v, 2.0)
    v.set_payload((x_pay, 0.0, 0.05))
    r_x = _composite_offset(v)
    assert r_x == pytest.approx(af.m_T * x_pay / v.mass)
    pitch_min = 0.0
    for _ in range(round(1.0 / DT)):
        v.step(DT)
        pitch_min = min(pitch_min, v.state.rpy[1])
    # the CoG jumped forward: the nose drops first (the attitude error a real copter shows)
    assert pitch_min < -math.radians(1.0)
    fly(v, 15.0)
    f = np.array(v.rotor_thrusts)
    x = np.array([p[0] for p in v.rotor_positions])
    # static moment balance about the composite CoG: Σ x_i f_i = r_x Σ f_i = r_x m g
    assert float(x @ f) == pytest.approx(r_x * v.mass * G, rel=0.02)
    front = f[x > 0.1].mean()
    rear = f[x < -0.1].mean()
    assert front > rear
    # the integrators have taken the moment: level again, on station
    assert abs(v.state.rpy[1]) < math.radians(0.3)
    assert np.linalg.norm(v.state.pos_ned - [0, 0, -5]) < 0.1


def test_cog_offset_attitude_error_without_integrators(af) -> None:
    """With the rate integrators off, the moment m g r_x must be held by the proportional
    loops: attitude error e = m g r_x / (J Kp_rate Kp_angle)."""
    gains = ControllerGains(rate_integrators=False)
    v = hovering(af, cog=(0.0, 0.0, 0.05), gains=gains)
    v.set_payload((0.06, 0.0, 0.05))
    fly(v, 15.0)
    r_x = _composite_offset(v)
    J = v._J_ctrl[1]
    expect = v.mass * G * r_x / (J * gains.rate_rp_p * gains.ang_rp_p)
    err = v.att_target[1] - v.state.rpy[1]
    assert err == pytest.approx(expect, rel=0.05)
    assert err > 0  # the controller asks for more nose-up than it gets


def test_steady_wind_is_held_by_leaning_into_it(af) -> None:
    wind_e = 4.0
    v = hovering(af, wind=Wind(mean_ned=(0.0, wind_e, 0.0)))
    fly(v, 20.0)
    st = v.state
    assert np.linalg.norm(st.pos_ned - [0, 0, -5]) < 0.1
    # drag c·w to the east must be balanced by thrust tilted west: roll left
    expect = -math.atan(af.hexacopter.drag_coefficient_n_s_m * wind_e / (v.mass * G))
    assert st.rpy[0] == pytest.approx(expect, rel=0.1)


def test_gust_pushes_then_recovers(af) -> None:
    w = Wind()
    v = hovering(af, wind=w)
    w.add_gust((8.0, 0.0, 0.0), t_start=v.t + 1.0, duration_s=3.0)
    dmax = 0.0
    for _ in range(round(5 / DT)):
        v.step(DT)
        dmax = max(dmax, v.state.pos_ned[0])
    assert dmax > 0.05
    fly(v, 10.0)
    assert abs(v.state.pos_ned[0]) < 0.05


def test_turbulence_is_seeded(af) -> None:
    def run(seed: int) -> np.ndarray:
        v = hovering(af, wind=Wind(turbulence_m_s=1.0, seed=seed))
        fly(v, 3.0)
        return v.state.pos_ned.copy()

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c, atol=1e-6)


def test_battery_sags_with_power_and_integrates_energy(af) -> None:
    v = hovering(af)
    fly(v, 5.0)
    b = v.battery
    e_oc = b.open_circuit_v()
    st = v.state
    # (E is taken before the step's charge is drawn: a few µV of difference)
    assert st.battery_v == pytest.approx(e_oc - st.battery_a * b.r_ohm, rel=1e-5)
    p_hover = af.hexacopter.hover_power_w_per_kg * v.mass + v.avionics_power_w
    assert st.battery_v * st.battery_a == pytest.approx(p_hover, rel=0.03)
    # energy so far ≈ hover power × time
    assert st.energy_j == pytest.approx(p_hover * 5.0, rel=0.05)
    # a hard climb draws more and sags more
    v.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -30.0]), max_speed_z=3.0))
    v_before = st.battery_v
    sag = 0.0
    for _ in range(round(1.0 / DT)):
        v.step(DT)
        sag = max(sag, v_before - v.state.battery_v)
    assert sag > 0.1
    assert v.state.battery_remaining < 1.0
    assert lipo_ocv(0.0, 3.5, 4.2) == 3.5 and lipo_ocv(1.0, 3.5, 4.2) == 4.2


def test_take_off_from_the_ground_and_land(af) -> None:
    v = Hexacopter(af)
    v.set_armed(True)
    fly(v, 1.0)
    assert v.state.landed and v.state.pos_ned[2] == pytest.approx(0.0, abs=1e-9)
    v.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -3.0])))
    fly(v, 8.0)
    assert not v.state.landed
    assert v.state.pos_ned[2] == pytest.approx(-3.0, abs=0.1)
    # land: descend at 0.7 m/s holding xy
    v.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, np.nan]),
                                vel_ned=np.array([0.0, 0.0, 0.7])))
    fly(v, 8.0)
    assert v.state.landed
    assert v.state.pos_ned[2] == pytest.approx(0.0, abs=1e-6)
    assert np.abs(v.state.pos_ned[:2]).max() < 0.3
    v.set_armed(False)
    fly(v, 0.5)
    assert np.all(v.state.motors < 0.01)


def test_motor_commands_stay_within_limits(af) -> None:
    v = hovering(af)
    v.set_target(PositionTarget(pos_ned=np.array([50.0, 50.0, -40.0]), max_speed_xy=15,
                                max_speed_z=5))
    lo, hi = 1.0, 0.0
    for _ in range(round(4 / DT)):
        v.step(DT)
        m = v.state.motors
        lo, hi = min(lo, m.min()), max(hi, m.max())
    assert lo >= 0.0 and hi <= 1.0 + 1e-12
    assert abs(v.state.rpy[1]) <= v.gains.angle_max + math.radians(5)


def test_bad_inputs_are_refused(af) -> None:
    v = Hexacopter(af)
    with pytest.raises(ValueError, match="dt"):
        v.step(0.0)
    with pytest.raises(ValueError, match="pos_ned"):
        v.set_target(PositionTarget(pos_ned=np.array([1.0, 2.0])))
    with pytest.raises(ValueError, match="mean_ned"):
        Wind(mean_ned=(1.0, 2.0))


def test_a_sagging_pack_lowers_the_thrust_ceiling(af) -> None:
    full = hovering(af)
    low = hovering(af, battery_soc=0.02)
    fly(full, 0.5)
    fly(low, 0.5)
    assert full.thrust_ceiling_n == af.hexacopter.max_thrust_per_rotor_n
    v_ref = af.battery.cells * af.battery.cell_empty_v
    assert low.state.battery_v < v_ref
    assert low.thrust_ceiling_n == pytest.approx(
        af.hexacopter.max_thrust_per_rotor_n * (low.state.battery_v / v_ref) ** 2, rel=1e-9)
    # still enough to hover: the vehicle stays on station
    assert low.state.pos_ned[2] == pytest.approx(-5.0, abs=0.05)
    # a full-power climb gets less out of the low pack
    for v in (full, low):
        v.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -60.0]), max_speed_z=20.0))
    fly(full, 0.5)
    fly(low, 0.5)
    # (the ceiling is read after the step's own sag: within a few mN)
    assert max(low.rotor_thrusts) <= low.thrust_ceiling_n * 1.001
    assert -low.state.vel_ned[2] < -full.state.vel_ned[2]


def _push_response(af, force_ned, point_body=(0.0, 0.0, 0.0), seconds=20.0, **gains):
    """Hover, settle, then a constant external force (N) from t = 0: (t, horizontal error m)."""
    v = hovering(af, gains=ControllerGains(**gains)) if gains else hovering(af)
    v.set_target(None)
    fly(v, 12.0)
    p0 = v.state.pos_ned.copy()
    v.set_external_force(force_ned, point_body)
    t, err = [], []
    for k in range(round(seconds / DT)):
        v.step(DT)
        t.append((k + 1) * DT)
        err.append(float(np.linalg.norm((v.state.pos_ned - p0)[:2])))
    return np.array(t), np.array(err), v


def _linear_psc_peak(a: float, kp: float, kv: float, ki: float, tau: float = 0.0) -> float:
    """Peak of x(t) for a step disturbance acceleration a (m/s²) through the linear PSC cascade
    (position P -> velocity PI) with the attitude loops as a first-order lag ``tau`` (s):
    X = a (τs + 1) / (τ s⁴ + s³ + kv s² + (kv kp + ki) s + ki kp)."""
    from scipy import signal

    sys = signal.lti([a * tau, a], [tau, 1.0, kv, kv * kp + ki, ki * kp])
    tt = np.linspace(0, 20, 4001)
    _, y = signal.impulse(sys, T=tt)
    return float(np.max(np.abs(y)))


@pytest.mark.parametrize("force,point", [((2.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                                         ((0.0, 2.0, 0.0), (0.0, 0.0, 0.0)),
                                         # the brush's push: ahead of and below the centre
                                         ((2.0, 0.0, 0.0), (0.5, 0.0, 0.3))])
def test_steady_contact_size_push_is_bounded_and_removed_by_the_velocity_integrator(
        af, force, point) -> None:
    """A steady 2 N push (the brush's contact friction and normal force) on the ~2.9 kg vehicle:
    ArduCopter 4.7's PSC cascade (POSXY_P 1, VELXY_P 2, I 1, D 0.25, 5 Hz error filter) gives
    way by the transient of the linear loop with the attitude loops' lag (τ = 1/ATC_ANG_P +
    1/ATC_RAT_P + the rotors' lag, ~0.32 s: ~30 cm, that is what the default gains do for a
    force that appears at once; 22 cm with a perfect attitude) and the velocity integrator then
    removes it: under 1 cm within 12 s, under 5 mm at 20 s. Without the integrator the error
    would stay at a / (VELXY_P · POSXY_P). (Before the target shaping, the simulated loop
    differentiated its own P output as an acceleration feed-forward, an extra velocity
    feedback ArduCopter does not have, which held this peak at ~22 cm.)"""
    g = ControllerGains()
    t, err, v = _push_response(af, force, point)
    a = 2.0 / v.mass
    tau = 1.0 / g.ang_rp_p + 1.0 / g.rate_rp_p + v.tau_motor
    peak = _linear_psc_peak(a, g.pos_xy_p, g.vel_xy_p, g.vel_xy_i, tau)
    assert err.max() == pytest.approx(peak, rel=0.15)         # D term, filter, moment
    assert err.max() < 0.35
    assert err[t >= 12.0].max() < 0.01
    assert err[-1] < 0.005
    # the integrator is what removes it: P-only velocity loop keeps a / (Kv Kp)
    _, e0, _ = _push_response(af, force, point, vel_xy_i=0.0)
    assert e0[-1] == pytest.approx(a / (g.vel_xy_p * g.pos_xy_p), rel=0.15)


def test_velocity_integrator_is_limited_to_imax(af) -> None:
    """``vel_xy_imax`` (m/s², PSC_VELXY_IMAX, vector length): a push larger than the integrator
    may carry leaves the remainder as a steady error a_rest / (VELXY_P · POSXY_P); ArduCopter's
    default (10 m/s²) carries any contact load the rotors can."""
    g = ControllerGains(vel_xy_imax=0.3)
    _, err, v = _push_response(af, (2.0, 0.0, 0.0), seconds=30.0, vel_xy_imax=0.3)
    a = 2.0 / v.mass
    assert math.hypot(*v._i_vel[:2]) == pytest.approx(0.3, rel=1e-6)
    assert ControllerGains().vel_xy_imax == 10.0
    assert err[-1] == pytest.approx((a - 0.3) / (g.vel_xy_p * g.pos_xy_p), rel=0.15)


def test_a_seven_newton_push_is_carried_by_the_integrator(af) -> None:
    """A brush rammed into a panel (7 N, beyond the old 2 m/s² clamp on the ~2.9 kg vehicle)
    is removed like a small one: no steady error."""
    _, err, v = _push_response(af, (7.0, 0.0, 0.0), seconds=25.0)
    assert 7.0 / v.mass > 2.0
    assert err[-1] < 0.01


@pytest.mark.parametrize("with_velocity", [False, True])
def test_attitude_target_is_smooth_under_50_hz_set_points(af, with_velocity) -> None:
    """The companion moves its position set-point at 50 Hz (the strokes creep at ~1.5 cm/s,
    with or without the velocity as feed-forward): ArduCopter 4.7 SITL's attitude target
    (NAV_CONTROLLER_OUTPUT.nav_pitch, what law (25) feeds back) then carries 0.004 deg of
    high-frequency content; the simulated one must stay within 0.01 deg (RMS of the target less
    its 8-step moving mean, steady hover, 20 s). Before GUIDED's target shaping was simulated
    (the outer loop differentiated its velocity demand instead) it was 0.089 deg."""
    v = hovering(af)
    v.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -5.0])))
    fly(v, 10.0)
    north, tgt = 0.0, []
    vel = np.array([0.015, 0.0, 0.0]) if with_velocity else None
    for i in range(8000):
        if i % 8 == 0:
            north += 0.015 / 50
            v.set_target(PositionTarget(pos_ned=np.array([north, 0.0, -5.0]), vel_ned=vel))
        v.step(DT)
        tgt.append(v.att_target[1])
    x = np.degrees(np.asarray(tgt))
    hf = (x - np.convolve(x, np.ones(8) / 8, "same"))[8:-8]
    assert float(np.sqrt(np.mean(hf * hf))) < 0.01
