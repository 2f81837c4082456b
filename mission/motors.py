"""The rotors as the autopilot drives them: motor layout, thrust curve, PWM, and the front-rear
thrust differential η (the witness of an unbalanced pitch moment).

ArduCopter (libraries/AP_Motors): a motor's thrust demand t ∈ [0, 1] (fraction of full thrust)
becomes the actuator output a = MOT_SPIN_MIN + (MOT_SPIN_MAX − MOT_SPIN_MIN)·c(t), where c
inverts the thrust curve t = (1 − e)·c + e·c² with e = MOT_THST_EXPO
(``Thrust_Linearization::apply_thrust_curve_and_volt_scaling``, at full battery voltage), and the
PWM is MOT_PWM_MIN + (MOT_PWM_MAX − MOT_PWM_MIN)·a (``output_to_pwm``), sent as servo1..6_raw of
SERVO_OUTPUT_RAW. Which output channel drives which motor is a parameter: SERVOn_FUNCTION =
33 + k - 1 for motor k (``SRV_Channel::k_motor1`` = 33), in the motor numbering of
AP_MotorsMatrix for the frame (FRAME_CLASS / FRAME_TYPE).

PX4 (control allocation, v1.13 and later) streams the output driver's values in SERVO_OUTPUT_RAW
(``streams/SERVO_OUTPUT_RAW.hpp``, from ``actuator_outputs``) and in ACTUATOR_OUTPUT_STATUS. Its
rotors are where CA_ROTORi_PX / CA_ROTORi_PY say (F_B, m), numbered from 0, and output channel n
drives rotor i when PWM_MAIN_FUNCn = 101 + i (Motor 1 = 101, ``output_functions.yaml``). The
numbering differs between airframes: the generic hexa-X (6001_hexa_x) numbers its rotors as
ArduPilot does (right, left, front-left, rear-right, front-right, rear-left), the SIH hexa-X
(10044_sihsim_hex) clockwise from front-right. So the layout is read, never assumed. PX4's thrust
model (``FunctionMotors::updateValues``, THR_MDL_FAC) is rel_thrust = f·s² + (1 − f)·s of the
relative signal s between PWM_MAIN_MINn and PWM_MAIN_MAXn (1000 / 2000 µs by default, and fixed at
those in the SIH's pwm_out_sim): :class:`ThrustCurve` with spin_min 0, spin_max 1; THR_MDL_FAC = 0
(the default) is :data:`LINEAR`.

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
    "AP_MOTOR1_FUNCTION",
    "ARDUCOPTER_DEFAULT",
    "HEXA_X_MOTORS",
    "LINEAR",
    "PX4_MOTOR1_FUNCTION",
    "MotorCurveError",
    "MotorLayout",
    "MotorLayoutError",
    "ThrustCurve",
    "ardupilot_motor_layout",
    "front_rear_differential",
    "pitch_roll_gain_ratio",
    "px4_motor_layout",
    "roll_pitch_authority",
    "rotor_x",
]

#: ArduPilot AP_MotorsMatrix hexa-X: (angle from forward, clockwise + (deg), yaw factor
#: CW = −1, CCW = +1), in ArduPilot's motor numbering (SERVO_OUTPUT_RAW servo1..servo6)
HEXA_X_MOTORS: tuple[tuple[float, int], ...] = (
    (90.0, -1), (-90.0, 1), (-30.0, -1), (150.0, 1), (30.0, 1), (-150.0, -1))


#: ArduPilot SERVOn_FUNCTION of motor 1 (motor k: 33 + k - 1; SRV_Channel::k_motor1)
AP_MOTOR1_FUNCTION = 33
#: PX4 PWM_MAIN_FUNCn of motor 1, i.e. of CA rotor 0 (rotor i: 101 + i; OutputFunction::Motor1)
PX4_MOTOR1_FUNCTION = 101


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


class MotorLayoutError(PanelsweepError, ValueError):
    """The autopilot's motor layout (frame, rotor positions, output functions) cannot be used."""


@dataclass(frozen=True)
class MotorLayout:
    """Which SERVO_OUTPUT_RAW channel drives each motor, and where that motor sits.

    ``channels``: 0-based channel (servo1_raw is 0) of each motor; ``x``: each motor's body x
    (F_B, forward), in the unit of ``radius``, the largest rotor distance from the body axis,
    which η is normalised by (so PX4's CA_ROTOR positions in any scale give the same η);
    ``source`` says where the layout came from."""

    channels: tuple[int, ...]
    x: tuple[float, ...]
    radius: float
    source: str

    def __post_init__(self) -> None:
        if len(self.channels) != len(self.x) or not self.channels:
            raise MotorLayoutError(f"motor layout: {len(self.channels)} channels for "
                                   f"{len(self.x)} rotors")
        if len(set(self.channels)) != len(self.channels) or min(self.channels) < 0:
            raise MotorLayoutError(f"motor layout: channels {self.channels} not distinct "
                                   f"and >= 0")
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise MotorLayoutError(f"motor layout: rotor radius {self.radius!r} not > 0")

    def eta(self, thrust: np.ndarray) -> float:
        """η (module docstring) of motor thrusts ``thrust`` (n,) in this layout's motor order;
        NaN with the rotors off."""
        return float(front_rear_differential(thrust, np.asarray(self.x), self.radius))


def _motor_channels(functions: list[int | None] | tuple[int | None, ...], first: int, n: int,
                    what: str) -> tuple[int, ...]:
    """The 0-based channel of each of ``n`` motors whose output function is ``first`` + index,
    from the per-channel function values ``functions`` (None = not read)."""
    known = [f for f in functions if f is not None]
    if not known:                       # none read: the firmware's default wiring
        return tuple(range(n))
    out = []
    for i in range(n):
        chans = [c for c, f in enumerate(functions) if f == first + i]
        if len(chans) != 1:
            raise MotorLayoutError(
                f"{what}: motor {i + 1} (function {first + i}) is on "
                f"{'no' if not chans else str(len(chans))} output channel(s) of "
                f"{len(functions)} read ({list(functions)})")
        out.append(chans[0])
    return tuple(out)


def ardupilot_motor_layout(frame_class: int, frame_type: int,
                           servo_functions: list[int | None] | tuple[int | None, ...],
                           arm_length_m: float) -> MotorLayout:
    """ArduCopter's layout: AP_MotorsMatrix's motors for FRAME_CLASS / FRAME_TYPE (hexa-X,
    2 / 1, is the one this airframe flies: :data:`HEXA_X_MOTORS`; other frames raise
    :class:`MotorLayoutError`) on the channels whose SERVOn_FUNCTION names them
    (``servo_functions[n - 1]``; all None: motor k on channel k)."""
    if (int(frame_class), int(frame_type)) != (2, 1):
        raise MotorLayoutError(f"FRAME_CLASS {frame_class:g} / FRAME_TYPE {frame_type:g}: only "
                               f"the hexa-X (2 / 1) motor layout is known here")
    chans = _motor_channels(servo_functions, AP_MOTOR1_FUNCTION, len(HEXA_X_MOTORS),
                            "SERVOn_FUNCTION")
    return MotorLayout(chans, tuple(float(v) for v in rotor_x(arm_length_m)),
                       float(arm_length_m), "ardupilot")


def px4_motor_layout(px: list[float] | tuple[float, ...], py: list[float] | tuple[float, ...],
                     output_functions: list[int | None] | tuple[int | None, ...],
                     arm_length_m: float) -> MotorLayout:
    """PX4's layout: rotor i on the bearing of (CA_ROTORi_PX, CA_ROTORi_PY) (F_B) at the
    airframe's arm length ``arm_length_m`` (m), on the channel whose PWM_MAIN_FUNCn is 101 + i
    (``output_functions[n - 1]``; all None: rotor i on channel i + 1). Only the bearings are
    taken: PX4's stock airframes give the positions in their own scale and rounded (6001_hexa_x:
    0.43 for 0.5·cos 30° = 0.433, a 0.7 % error in η), while the airframe file knows the arm."""
    if len(px) != len(py) or not px:
        raise MotorLayoutError(f"CA_ROTOR positions: {len(px)} PX for {len(py)} PY")
    if any(math.hypot(float(a), float(b)) < 1e-6 for a, b in zip(px, py)):
        raise MotorLayoutError(f"CA_ROTOR positions: a rotor at the centre ({list(px)}, "
                               f"{list(py)})")
    chans = _motor_channels(output_functions, PX4_MOTOR1_FUNCTION, len(px), "PWM_MAIN_FUNCn")
    x = tuple(float(arm_length_m) * math.cos(math.atan2(float(b), float(a)))
              for a, b in zip(px, py))
    return MotorLayout(chans, x, float(arm_length_m), "px4")
