"""The rotors as the autopilot drives them: motor layout, thrust curve, PWM, and the front-rear
thrust differential η (the witness of an unbalanced pitch moment).

ArduCopter (libraries/AP_Motors): a motor's thrust demand t ∈ [0, 1] (fraction of full thrust)
becomes the actuator output a = MOT_SPIN_MIN + (MOT_SPIN_MAX − MOT_SPIN_MIN)·c(t), where c
inverts the thrust curve t = (1 − e)·c + e·c² with e = MOT_THST_EXPO
(``Thrust_Linearization::apply_thrust_curve_and_volt_scaling``, at full battery voltage), and the
PWM is MOT_PWM_MIN + (MOT_PWM_MAX − MOT_PWM_MIN)·a (``output_to_pwm``), sent as servo1..6_raw of
SERVO_OUTPUT_RAW in the motor numbering of AP_MotorsMatrix. PX4 streams the same PWM in
SERVO_OUTPUT_RAW (its SERVO_OUTPUT_RAW_0 stream, from ``actuator_outputs``) and the actuator
values in ACTUATOR_OUTPUT_STATUS; its thrust curve THR_MDL_FAC = 0 (the default) is linear, which
is :data:`LINEAR` here.

η = Σ x_i f_i / (R Σ f_i): rotor thrusts f_i at body x positions x_i (F_B, forward; m) over the
arm length R, i.e. the rotors' pitch torque as a fraction of T·R, signed (+ = the front rotors
push harder = a nose-up torque, which a CoG forward of the rotor centre needs).

Pure numpy; units SI except PWM (µs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.airframe import Airframe
from mission.errors import PanelsweepError

__all__ = [
    "ARDUCOPTER_DEFAULT",
    "HEXA_X_MOTORS",
    "LINEAR",
    "MotorCurveError",
    "ThrustCurve",
    "front_rear_differential",
    "pitch_roll_gain_ratio",
    "roll_pitch_authority",
    "rotor_x",
]

#: ArduPilot AP_MotorsMatrix hexa-X: (angle from forward, clockwise + (deg), yaw factor
#: CW = −1, CCW = +1), in ArduPilot's motor numbering (SERVO_OUTPUT_RAW servo1..servo6)
HEXA_X_MOTORS: tuple[tuple[float, int], ...] = (
    (90.0, -1), (-90.0, 1), (-30.0, -1), (150.0, 1), (30.0, 1), (-150.0, -1))


def rotor_x(arm_length_m: float, layout: tuple[tuple[float, int], ...] = HEXA_X_MOTORS
            ) -> np.ndarray:
    """Rotor x positions (m, F_B forward) of ``layout`` at arm length ``arm_length_m``."""
    return np.array([arm_length_m * math.cos(math.radians(a)) for a, _ in layout])


def roll_pitch_authority(layout: tuple[tuple[float, int], ...] = HEXA_X_MOTORS
                         ) -> tuple[float, float]:
    """Roll and pitch torque for a unit rate-controller output, per unit thrust·arm length:
    ArduCopter's AP_MotorsMatrix gives motor i at angle a_i the roll factor cos(a_i + 90°) and
    the pitch factor cos(a_i) (``add_motor``), each scaled so that its largest magnitude is 0.5
    (``normalise_rpy_factors``); the torque is Σ |factor_i| · lever_i with levers |sin a_i| and
    |cos a_i|. Hexa-X: (1.5, 1.732): pitch has 1.155x the roll authority. The ratio is what
    matters: the same ATC_RAT_*_P moves the two axes in proportion to authority / inertia."""
    a = np.radians([ang for ang, _ in layout])
    r, p = np.abs(np.sin(a)), np.abs(np.cos(a))
    return (float(0.5 * np.sum(r * r) / r.max()), float(0.5 * np.sum(p * p) / p.max()))


def pitch_roll_gain_ratio(af: Airframe, q_a: np.ndarray, d_c: float,
                          layout: tuple[tuple[float, int], ...] = HEXA_X_MOTORS) -> float:
    """Pitch/roll rate-loop P ratio (ATC_RAT_PIT_P / ATC_RAT_RLL_P) that gives pitch the loop
    gain roll has, for the machine in pose ``q_a`` (2,) rad with the counterweight at ``d_c`` m:
    (Iyy / Ixx) · (A_roll / A_pitch), inertias about the composite CoG
    (:func:`mission.cog.composite_inertia`), authorities of :func:`roll_pitch_authority`.
    f550, arm stowed, counterweight at the static law's set-point (0.32 m): 4.05 / 1.155 = 3.50."""
    from mission.cog import composite_inertia

    ixx, iyy, _ = composite_inertia(af, q_a, d_c)
    a_roll, a_pitch = roll_pitch_authority(layout)
    return float(iyy / ixx * a_roll / a_pitch)


class MotorCurveError(PanelsweepError, ValueError):
    """Thrust-curve parameters out of range (as the autopilot reported them)."""


@dataclass(frozen=True)
class ThrustCurve:
    """MOT_THST_EXPO, MOT_SPIN_MIN, MOT_SPIN_MAX (0..1) and MOT_PWM_MIN / MAX (µs)."""

    expo: float = 0.65
    spin_min: float = 0.15
    spin_max: float = 0.95
    pwm_min: float = 1000.0
    pwm_max: float = 2000.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.expo <= 1.0 and 0.0 <= self.spin_min < self.spin_max <= 1.0
                and self.pwm_min < self.pwm_max):
            raise MotorCurveError(f"motor thrust curve out of range (MOT_THST_EXPO 0..1, "
                                  f"0 <= MOT_SPIN_MIN < MOT_SPIN_MAX <= 1, "
                                  f"MOT_PWM_MIN < MOT_PWM_MAX): {self!r}")

    def pwm(self, thrust: np.ndarray | float) -> np.ndarray:
        """PWM (µs) for thrust demand fractions ``thrust`` (0..1) of full thrust."""
        t = np.clip(np.asarray(thrust, dtype=float), 0.0, 1.0)
        e = self.expo
        c = t if e < 1e-3 else ((e - 1.0) + np.sqrt((1.0 - e) ** 2 + 4.0 * e * t)) / (2.0 * e)
        a = self.spin_min + (self.spin_max - self.spin_min) * np.clip(c, 0.0, 1.0)
        return self.pwm_min + (self.pwm_max - self.pwm_min) * a

    def thrust(self, pwm: np.ndarray | float) -> np.ndarray:
        """Thrust fractions (0..1) of PWM values ``pwm`` (µs): the inverse of :meth:`pwm`
        (at or below MOT_SPIN_MIN: 0)."""
        a = (np.asarray(pwm, dtype=float) - self.pwm_min) / (self.pwm_max - self.pwm_min)
        c = np.clip((a - self.spin_min) / (self.spin_max - self.spin_min), 0.0, 1.0)
        return (1.0 - self.expo) * c + self.expo * c * c


#: ArduCopter's defaults (MOT_THST_EXPO 0.65, MOT_SPIN_MIN 0.15, MOT_SPIN_MAX 0.95, 1000-2000)
ARDUCOPTER_DEFAULT = ThrustCurve()
#: a linear PWM-to-thrust map over 1000-2000 µs (PX4 with THR_MDL_FAC = 0)
LINEAR = ThrustCurve(expo=0.0, spin_min=0.0, spin_max=1.0)


def front_rear_differential(thrust: np.ndarray, x_m: np.ndarray, arm_m: float) -> np.ndarray:
    """η = Σ x_i f_i / (R Σ f_i) of rotor thrusts ``thrust`` (..., n) (any unit, fractions
    too) at body x ``x_m`` (n,) m, arm length ``arm_m`` m (module docstring); NaN where the
    rotors are off."""
    f = np.asarray(thrust, dtype=float)
    x = np.asarray(x_m, dtype=float)
    tot = f.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(tot > 1e-6, (f @ x) / (float(arm_m) * tot), np.nan)
