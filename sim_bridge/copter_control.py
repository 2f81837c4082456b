"""The hexacopter's flight controller in its parts that are not state: ArduCopter's default gains in
physical units (:class:`ControllerGains`), its sqrt controller and the hexa-X motor layout with its
allocation matrix. The controller's per-step code runs inside ``sim_bridge.vehicle.Hexacopter``
(it reads and writes the rigid body's state every physics step)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "HEXA_X_MOTORS",
    "ControllerGains",
    "mixer_matrix",
    "shape_pos_vel_accel",
    "shape_pos_vel_accel_xy",
    "shape_vel_accel_xy",
    "sqrt_controller",
    "update_pos_vel_accel_xy",
]

# ArduPilot AP_MotorsHexa X frame: (angle from forward, clockwise +, deg; yaw factor CW=-1 CCW=+1),
# in ArduPilot's motor numbering (SERVO_OUTPUT_RAW servo1..servo6).
HEXA_X_MOTORS: tuple[tuple[float, int], ...] = (
    (90.0, -1), (-90.0, 1), (-30.0, -1), (150.0, 1), (30.0, 1), (-150.0, -1))

@dataclass
class ControllerGains:
    """Gains of the cascaded controller (ArduCopter defaults in physical units).

    Position: PSC_POSXY_P / PSC_POSZ_P (1/s) through ArduPilot's sqrt controller with the
    acceleration limits ``accel_xy`` / ``accel_z`` (m/s²). Velocity: PSC_VELXY_P/I (1/s, 1/s²)
    with AC_PID_2D's integrator: limited in vector length to PSC_VELXY_IMAX (``vel_xy_imax``,
    ArduCopter's 1000 cm/s²) and not grown along the direction in which the acceleration was
    saturated at the lean-angle limit (its anti-windup; AC_PID_2D has no integrator leak). A
    2 m/s² clamp here used to leave a steady error under a brush pressing harder than ~6 N
    (measured: a stroke's settle 6 cm off for 25 s, panel aborted), PSC_VELZ_P (1/s) and the
    throttle integrator ``vel_z_i``. AC_PID_2D low-passes the velocity error at
    ``vel_xy_filt_e_hz`` (PSC_VELXY_FLTE) and takes its D term (``vel_xy_d``, PSC_VELXY_D 0.25
    in ArduCopter 4.7) from the filtered error's rate, low-passed at ``vel_xy_filt_d_hz``. A
    steady push is removed by the velocity integrator: 2 N on the f550 (~2.9 kg) peaks at
    ~30 cm, the transient the linear cascade X = a(τs + 1)/(τs⁴ + s³ + K_v s² + (K_v K_p + K_i) s
    + K_i K_p) gives for a force that appears at once with the attitude loops' lag τ ≈ 0.32 s,
    and is under 1 cm after ~12 s (tests/sim_bridge/test_sim_vehicle.py). Attitude:
    ATC_ANG_*_P (1/s).
    Rate: desired angular acceleration = P·e + I·∫e (+ D·ė) (1/s, 1/s², -), times the nominal
    inertia; the integrator is limited to ``rate_imax`` of the mixer's torque authority
    (ATC_RAT_*_IMAX). ``angle_max`` (rad, ANGLE_MAX), ``rate_max_rp``/``_y`` (rad/s).
    Input shaping: ``jerk_xy`` / ``jerk_z`` (m/s³, PSC_JERK_XY / PSC_JERK_Z, default 5) limit the
    kinematic path (position, velocity, acceleration) that GUIDED's targets are shaped into before
    the position loop sees them (:func:`shape_pos_vel_accel_xy`); AC_PosControl lowers the xy jerk
    to g·ATC_RATE_*_MAX and ½√(accel·g·ATC_ACCEL_*_MAX), which with the defaults (1100 deg/s²)
    stay above 5.
    """

    pos_xy_p: float = 1.0
    pos_z_p: float = 1.0
    accel_xy: float = 2.5
    accel_z: float = 2.5
    vel_xy_p: float = 2.0
    vel_xy_i: float = 1.0
    vel_xy_imax: float = 10.0
    vel_xy_d: float = 0.25
    vel_xy_filt_e_hz: float = 5.0
    vel_xy_filt_d_hz: float = 5.0
    vel_z_p: float = 5.0
    vel_z_i: float = 2.0
    vel_z_imax: float = 4.0
    ang_rp_p: float = 4.5
    ang_y_p: float = 4.5
    rate_rp_p: float = 15.0
    rate_rp_i: float = 15.0
    rate_rp_d: float = 0.2
    rate_y_p: float = 4.0
    rate_y_i: float = 0.4
    rate_imax: float = 0.5
    angle_max: float = math.radians(30.0)
    rate_max_rp: float = 3.5
    rate_max_y: float = 1.5
    rate_integrators: bool = True
    jerk_xy: float = 5.0
    jerk_z: float = 5.0


def sqrt_controller(error: float, p: float, accel_max: float, dt: float = 0.0) -> float:
    """ArduPilot's sqrt controller: velocity (m/s) for a position error (m).

    Linear (p·e) near the target and √(2 a (|e| − a/(2p²))) beyond e = a/p², so the vehicle
    brakes at the acceleration limit ``accel_max`` (m/s²) and never overshoots from far away.
    With ``dt`` > 0 (s) the output is clamped to |e|/dt, so one step cannot pass the target
    (AP_Math/control.cpp ``sqrt_controller``). The same function shapes a velocity error into
    an acceleration (then ``accel_max`` is a jerk limit, m/s³).
    """
    if accel_max <= 0 or p <= 0:
        out = error * p
    else:
        lin = accel_max / (p * p)
        if error > lin:
            out = math.sqrt(2.0 * accel_max * (error - lin / 2.0))
        elif error < -lin:
            out = -math.sqrt(2.0 * accel_max * (-error - lin / 2.0))
        else:
            out = error * p
    if dt > 0.0:
        lim = abs(error) / dt
        out = min(max(out, -lim), lim)
    return out


def _sqrt_controller_xy(ex: float, ey: float, p: float, lim: float,
                        dt: float) -> tuple[float, float]:
    """:func:`sqrt_controller` along the error vector's direction (AP_Math's Vector2f form)."""
    n = math.hypot(ex, ey)
    if not n > 0.0:
        return 0.0, 0.0
    s = sqrt_controller(n, p, lim, dt) / n
    return ex * s, ey * s


def _limit_length(x: float, y: float, m: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n > m > 0.0:
        return x * m / n, y * m / n
    return x, y


# AC_PosControl keeps 1/√2 of the acceleration limit for cross-track correction
_CORNER_ACCELERATION_RATIO = 1.0 / math.sqrt(2.0)


def update_pos_vel_accel_xy(pos: list[float], vel: list[float], accel: Sequence[float],
                            dt: float, limit: Sequence[float] | None = None,
                            pos_error: Sequence[float] = (0.0, 0.0),
                            vel_error: Sequence[float] = (0.0, 0.0)) -> None:
    """Advance a horizontal kinematic state by ``dt`` (s), in place: ``pos`` (m) by
    vel·dt + ½·accel·dt², ``vel`` (m/s) by accel·dt (AP_Math ``update_pos_vel_accel_xy``).

    ``limit`` (any length; only its direction counts) is the direction in which the
    controller's output was saturated last step: a move along it is dropped when the
    controller's ``pos_error`` / ``vel_error`` (m, m/s) also point along it, so the desired
    path does not run away from a vehicle that cannot follow it.
    """
    dpx = vel[0] * dt + accel[0] * 0.5 * dt * dt
    dpy = vel[1] * dt + accel[1] * 0.5 * dt * dt
    lim = limit is not None and (limit[0] != 0.0 or limit[1] != 0.0)
    if lim and (dpx * limit[0] + dpy * limit[1] > 0.0
                and pos_error[0] * limit[0] + pos_error[1] * limit[1] > 0.0):
        dpx = dpy = 0.0
    pos[0] += dpx
    pos[1] += dpy
    dvx, dvy = accel[0] * dt, accel[1] * dt
    if lim and (dvx * limit[0] + dvy * limit[1] > 0.0
                and vel_error[0] * limit[0] + vel_error[1] * limit[1] > 0.0
                and not vel[0] * limit[0] + vel[1] * limit[1] < 0.0):
        dvx = dvy = 0.0
    vel[0] += dvx
    vel[1] += dvy


def shape_vel_accel_xy(vel_input: Sequence[float], accel_input: Sequence[float],
                       vel: Sequence[float], accel: list[float], accel_max: float,
                       jerk_max: float, dt: float) -> None:
    """Move the desired horizontal acceleration ``accel`` (m/s², in place) one jerk-limited
    step towards what takes the desired velocity ``vel`` to ``vel_input`` (m/s), plus the
    feed-forward ``accel_input`` (AP_Math ``shape_vel_accel_xy``, ``limit_total_accel`` off).
    ``accel_max`` (m/s²) bounds the correction, with 1/√2 of it kept for the cross-track part;
    ``jerk_max`` (m/s³) bounds the change per second."""
    kpa = jerk_max / accel_max
    ax, ay = _sqrt_controller_xy(vel_input[0] - vel[0], vel_input[1] - vel[1], kpa,
                                 jerk_max, dt)
    vn = math.hypot(vel_input[0], vel_input[1])
    if vn == 0.0:
        ax, ay = _limit_length(ax, ay, accel_max)
    else:
        ux, uy = vel_input[0] / vn, vel_input[1] / vn
        a_dir = ux * ax + uy * ay
        cx, cy = ax - ux * a_dir, ay - uy * a_dir
        if a_dir * a_dir <= cx * cx + cy * cy:
            ax, ay = _limit_length(ax, ay, accel_max)
        else:
            cx, cy = _limit_length(cx, cy, _CORNER_ACCELERATION_RATIO * accel_max)
            a_dir_max = math.sqrt(max(accel_max * accel_max - (cx * cx + cy * cy), 0.0))
            a_dir = min(max(a_dir, -a_dir_max), a_dir_max)
            ax, ay = cx + ux * a_dir, cy + uy * a_dir
    ax += accel_input[0]
    ay += accel_input[1]
    dx, dy = _limit_length(ax - accel[0], ay - accel[1], jerk_max * dt)
    accel[0] += dx
    accel[1] += dy


def shape_pos_vel_accel_xy(pos_input: Sequence[float], vel_input: Sequence[float],
                           accel_input: Sequence[float], pos: Sequence[float],
                           vel: Sequence[float], accel: list[float], vel_max: float,
                           accel_max: float, jerk_max: float, dt: float) -> None:
    """One jerk-limited step of the desired horizontal path (``pos`` m, ``vel`` m/s,
    ``accel`` m/s², the last changed in place) towards the input ``pos_input`` /
    ``vel_input`` / ``accel_input`` (AP_Math ``shape_pos_vel_accel_xy``, ``limit_total``
    off: ``vel_max`` bounds the position correction's velocity, not the input's).

    This is what GUIDED does to every position target (``input_pos_vel_accel_NE``): the
    position loop follows the shaped path and takes its velocity and acceleration as
    feed-forward, so a target that steps at the companion's set-point rate gives a smooth
    acceleration (hence attitude) target instead of one spike per set-point.
    """
    kpv = 0.5 * jerk_max / accel_max
    vx, vy = _sqrt_controller_xy(pos_input[0] - pos[0], pos_input[1] - pos[1], kpv,
                                 0.5 * accel_max, dt)
    if vel_max > 0.0:
        vx, vy = _limit_length(vx, vy, vel_max)
    shape_vel_accel_xy((vx + vel_input[0], vy + vel_input[1]), accel_input, vel, accel,
                       accel_max, jerk_max, dt)


def shape_pos_vel_accel(pos_input: float, vel_input: float, accel_input: float, pos: float,
                        vel: float, accel: float, vel_max: float, accel_max: float,
                        jerk_max: float, dt: float) -> float:
    """The vertical (one-axis) form of :func:`shape_pos_vel_accel_xy`: the next desired
    acceleration (m/s²) of the path at ``pos`` / ``vel`` / ``accel`` (m, m/s, m/s²) towards
    ``pos_input`` / ``vel_input`` / ``accel_input``, with the correction's velocity within
    ±``vel_max`` (m/s), its acceleration within ±``accel_max`` (m/s²) and the change of
    acceleration within ``jerk_max`` (m/s³) (AP_Math ``shape_pos_vel_accel`` and
    ``shape_vel_accel``, symmetric limits, ``limit_total`` off)."""
    e = pos_input - pos
    v_t = sqrt_controller(e, 0.5 * jerk_max / accel_max, 0.5 * accel_max, dt)
    if vel_max > 0.0:
        v_t = min(max(v_t, -vel_max), vel_max)
    v_t += vel_input
    a_t = sqrt_controller(v_t - vel, jerk_max / accel_max, jerk_max, dt)
    a_t = min(max(a_t, -accel_max), accel_max) + accel_input
    da = min(max(a_t - accel, -jerk_max * dt), jerk_max * dt)
    return accel + da


def mixer_matrix(arm_length_m: float, yaw_moment_per_thrust_m: float,
                 motors: Sequence[tuple[float, int]] = HEXA_X_MOTORS) -> np.ndarray:
    """Allocation matrix A (4, n): (T, τx, τy, τz) = A f for rotor thrusts f (N) about F_B's origin.

    Rotor i at (L cos a_i, L sin a_i, 0) in FRD; its thrust −f_i ẑ gives τx = −y_i f_i,
    τy = x_i f_i, and its drag torque τz = k_i c_m f_i (k_i = +1 for CCW props).
    """
    a = np.radians([m[0] for m in motors])
    k = np.array([m[1] for m in motors], dtype=float)
    x = arm_length_m * np.cos(a)
    y = arm_length_m * np.sin(a)
    return np.stack([np.ones_like(x), -y, x, k * yaw_moment_per_thrust_m])
