"""Telemetry records in SI units and the local NED frame of the autopilot (origin = EKF
origin); degrees only in WGS-84 lat/lon."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Attitude",
    "AttitudeTarget",
    "Battery",
    "EkfStatus",
    "EstimatorStatus",
    "GlobalPosition",
    "GpsInfo",
    "Home",
    "LocalPosition",
    "Origin",
    "Readiness",
    "StateChange",
    "StatusText",
    "Telemetry",
]


@dataclass(frozen=True)
class Attitude:
    """Body FRD in NED, ZYX Euler (rad) and body rates p, q, r (rad/s); ``t`` loop time (s)."""

    t: float
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float


@dataclass(frozen=True)
class AttitudeTarget:
    """The autopilot's attitude-controller target: body FRD in NED, ZYX Euler (rad); ``t`` loop
    time (s) of reception; ``source``: NAV_CONTROLLER_OUTPUT (ArduCopter, deg on the wire) or
    ATTITUDE_TARGET (quaternion)."""

    t: float
    roll: float
    pitch: float
    yaw: float
    source: str


@dataclass(frozen=True)
class LocalPosition:
    """Position (m) and velocity (m/s) in the local NED frame (origin = EKF origin)."""

    t: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray


@dataclass(frozen=True)
class GlobalPosition:
    """WGS-84 lat/lon (deg), altitude AMSL (m), height above home (m), NED velocity (m/s),
    heading (rad, None when unknown)."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    vel_ned: np.ndarray
    heading_rad: float | None


@dataclass(frozen=True)
class Home:
    """Home: WGS-84 lat/lon (deg), altitude AMSL (m) and its local NED position (m)."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_ned: np.ndarray


@dataclass(frozen=True)
class Origin:
    """EKF origin (GPS_GLOBAL_ORIGIN): lat/lon (deg), altitude AMSL (m)."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True)
class Battery:
    """Voltage (V), current (A, None unknown), remaining fraction 0..1 (None unknown);
    ``source``: the message it came from (BATTERY_STATUS preferred over SYS_STATUS)."""

    t: float
    voltage_v: float
    current_a: float | None
    remaining: float | None
    source: str = "SYS_STATUS"


@dataclass(frozen=True)
class EkfStatus:
    """ArduPilot EKF_STATUS_REPORT flags; ``pos_horiz_abs``: absolute horizontal position.

    ``pos_horiz_test_ratio``: the message's ``pos_horiz_variance``, which ArduPilot fills with
    sqrt(posTestRatio) (NavEKF3_core::getVariances): the GPS position innovation over the EK3
    innovation gate, dimensionless (< 0.5 good, > 1 measurements rejected). It is not metres
    and gives no accuracy (docs/mavlink-conformance.md)."""

    t: float
    flags: int
    pos_horiz_abs: bool
    const_pos_mode: bool
    pos_horiz_test_ratio: float = math.nan


@dataclass(frozen=True)
class GpsInfo:
    """GPS_RAW_INT in SI: fix type (GPS_FIX_TYPE: 3 = 3D, 5 = RTK float, 6 = RTK fixed),
    satellites (None = unknown), ``hdop``/``vdop`` (dimensionless, from eph/epv = DOP x 100;
    None = UINT16_MAX), ``h_acc_m``/``v_acc_m`` (1-sigma, m, from the mm extension fields;
    None when absent or 0, which ArduPilot and PX4 send when the receiver gives none)."""

    t: float
    fix_type: int
    satellites: int | None
    hdop: float | None
    h_acc_m: float | None
    v_acc_m: float | None = None


@dataclass(frozen=True)
class EstimatorStatus:
    """PX4 ESTIMATOR_STATUS: solution flags and the EKF's horizontal / vertical position
    1-sigma accuracy (m, None when not finite or not positive)."""

    t: float
    flags: int
    pos_horiz_accuracy_m: float | None
    pos_vert_accuracy_m: float | None


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT from the autopilot (chunks reassembled). ``severity``: MAV_SEVERITY."""

    t: float
    severity: int
    text: str


@dataclass(frozen=True)
class StateChange:
    """Mode and/or armed state changed (seen in one HEARTBEAT at loop time ``t``).

    ``in_control``: the new mode is the companion's control mode; ``requested``: the change is
    one the companion asked for (False = pilot, RC switch or failsafe).
    """

    t: float
    mode_before: str
    mode: str
    armed_before: bool
    armed: bool
    in_control: bool
    requested: bool


@dataclass
class Telemetry:
    """Latest value of each telemetry record (None until first received)."""

    attitude: Attitude | None = None
    attitude_target: AttitudeTarget | None = None
    local_position: LocalPosition | None = None
    global_position: GlobalPosition | None = None
    home: Home | None = None
    origin: Origin | None = None
    battery: Battery | None = None
    ekf: EkfStatus | None = None
    gps: GpsInfo | None = None
    estimator: EstimatorStatus | None = None
    landed_state: int | None = None  # MAV_LANDED_STATE
    sensors_health: int | None = None  # SYS_STATUS onboard_control_sensors_health
    servo_pwm_us: np.ndarray | None = None  # SERVO_OUTPUT_RAW servo1..16 (µs, 0 = unused)
    servo_t: float | None = None

    def motor_outputs(self, n_motors: int = 6) -> np.ndarray | None:
        """Normalised rotor commands 0..1 of the first ``n_motors`` outputs (PWM 1000..2000
        µs), or None before any SERVO_OUTPUT_RAW."""
        if self.servo_pwm_us is None:
            return None
        return np.clip((self.servo_pwm_us[:n_motors] - 1000.0) / 1000.0, 0.0, 1.0)


@dataclass(frozen=True)
class Readiness:
    """What ``wait_ready`` checked, each True/False, and when (loop time, s)."""

    t: float
    checks: Mapping[str, bool] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """All checks passed."""
        return all(self.checks.values())

    @property
    def missing(self) -> list[str]:
        """Names of failed checks."""
        return [k for k, v in self.checks.items() if not v]
