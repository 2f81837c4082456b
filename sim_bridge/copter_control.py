"""The hexacopter's flight controller in its parts that are not state: ArduCopter's default gains in
physical units (:class:`ControllerGains`), its sqrt controller and the hexa-X motor layout with its
allocation matrix. The controller's per-step code runs inside ``sim_bridge.vehicle.Hexacopter``
(it reads and writes the rigid body's state every physics step)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["HEXA_X_MOTORS", "ControllerGains", "mixer_matrix", "sqrt_controller"]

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
    throttle integrator ``vel_z_i``. A steady push
    is removed by the velocity integrator: 2 N on the f550 (~2.9 kg) peaks at ~16 cm, the
    transient the linear cascade X = a/(s³ + K_v s² + (K_v K_p + K_i) s + K_i K_p) gives for a
    force that appears at once, and is under 1 cm after ~8 s (tests/sim_bridge/test_sim_vehicle.py).
    PSC_VELXY_D (0.5) is left out: with ArduPilot's 5 Hz error filter it changed neither number
    (16.0 vs 15.7 cm) and, without ArduPilot's input shaping of position commands, it adds
    overshoot to position steps. Attitude: ATC_ANG_*_P (1/s).
    Rate: desired angular acceleration = P·e + I·∫e (+ D·ė) (1/s, 1/s², -), times the nominal
    inertia; the integrator is limited to ``rate_imax`` of the mixer's torque authority
    (ATC_RAT_*_IMAX). ``angle_max`` (rad, ANGLE_MAX), ``rate_max_rp``/``_y`` (rad/s).
    """

    pos_xy_p: float = 1.0
    pos_z_p: float = 1.0
    accel_xy: float = 2.5
    accel_z: float = 2.5
    vel_xy_p: float = 2.0
    vel_xy_i: float = 1.0
    vel_xy_imax: float = 10.0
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


def sqrt_controller(error: float, p: float, accel_max: float) -> float:
    """ArduPilot's sqrt controller: velocity (m/s) for a position error (m).

    Linear (p·e) near the target and √(2 a (|e| − a/(2p²))) beyond e = a/p², so the vehicle
    brakes at the acceleration limit ``accel_max`` (m/s²) and never overshoots from far away.
    """
    if accel_max <= 0 or p <= 0:
        return error * p
    lin = accel_max / (p * p)
    if error > lin:
        return math.sqrt(2.0 * accel_max * (error - lin / 2.0))
    if error < -lin:
        return -math.sqrt(2.0 * accel_max * (-error - lin / 2.0))
    return error * p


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
