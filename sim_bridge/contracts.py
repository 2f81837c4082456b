"""The small contracts between the parts of the simulation (RotorPy style).

One loop owns time (``sim_bridge.world``); the vehicle, its flight controller, the arm plant, the
sensors and the faults are separate parts. The simulated autopilot (``sim_bridge.autopilot``)
speaks MAVLink and only ever touches the vehicle through :class:`VehicleModel` and the sensors
through :class:`SensorSuite`. State is plain data; units are SI, frames as documented per field.

Local frame: NED, metres, origin at the EKF origin (= home position at arming on the ground).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = [
    "GpsReading",
    "PositionTarget",
    "SensorSuite",
    "VehicleModel",
    "VehicleState",
]


def _zeros3() -> np.ndarray:
    return np.zeros(3)


@dataclass
class VehicleState:
    """Truth state of the multicopter.

    t: s (simulation clock). pos_ned: m, vel_ned: m/s, acc_ned: m/s² (local NED).
    rpy: rad (roll, pitch, yaw; yaw from north, clockwise; ZYX Euler of body FRD in NED).
    omega_body: rad/s (p, q, r in FRD). motors: normalised rotor commands 0..1, one per rotor.
    battery_v: V, battery_a: A, battery_remaining: 0..1, energy_j: J drawn since start.
    armed / landed: as the autopilot would report them.
    """

    t: float = 0.0
    pos_ned: np.ndarray = field(default_factory=_zeros3)
    vel_ned: np.ndarray = field(default_factory=_zeros3)
    acc_ned: np.ndarray = field(default_factory=_zeros3)
    rpy: np.ndarray = field(default_factory=_zeros3)
    omega_body: np.ndarray = field(default_factory=_zeros3)
    motors: np.ndarray = field(default_factory=lambda: np.zeros(6))
    battery_v: float = 0.0
    battery_a: float = 0.0
    battery_remaining: float = 1.0
    energy_j: float = 0.0
    armed: bool = False
    landed: bool = True


@dataclass
class PositionTarget:
    """What the flight controller tracks (ArduCopter's guided/position controller input).

    Any field may be ``None`` (not controlled). pos_ned: m; vel_ned: m/s (feed-forward, or the
    target itself when pos_ned is None); yaw: rad; yaw_rate: rad/s. ``max_speed_xy``/``_z``: m/s.
    """

    pos_ned: np.ndarray | None = None
    vel_ned: np.ndarray | None = None
    yaw: float | None = None
    yaw_rate: float | None = None
    max_speed_xy: float = 5.0
    max_speed_z: float = 1.5


@dataclass(frozen=True)
class GpsReading:
    """What the GPS reports: WGS-84 lat/lon (deg), alt_amsl (m), NED velocity (m/s), fix type
    (MAVLink GPS_FIX_TYPE), satellites, ``hdop``/``vdop`` (dimensionless dilution of precision,
    None = unknown), ``h_acc_m``/``v_acc_m`` (1-sigma position accuracy, m) and ``vel_acc_m_s``
    (1-sigma speed accuracy, m/s), None when the receiver reports none (no fix). ``t``: s."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned: tuple[float, float, float]
    fix_type: int
    satellites: int
    hdop: float | None
    vdop: float | None
    h_acc_m: float | None
    v_acc_m: float | None
    vel_acc_m_s: float | None = None


class VehicleModel(Protocol):
    """The multicopter with its cascaded position / velocity / attitude controller."""

    @property
    def state(self) -> VehicleState:
        """The true state now (SI, NED / FRD)."""
        ...

    def set_armed(self, armed: bool) -> None:
        """Arm (motors spin) or disarm (motors stop)."""
        ...

    def set_target(self, target: PositionTarget | None) -> None:
        """Track ``target``; ``None`` holds the current position (brake)."""
        ...

    def step(self, dt: float) -> None:
        """Advance the physics by ``dt`` seconds."""
        ...


class SensorSuite(Protocol):
    """Sensors as the autopilot sees them (noise, glitches and dropouts applied)."""

    def gps(self) -> GpsReading:
        """The latest GPS fix, with the configured error applied."""
        ...

    def estimated_state(self) -> VehicleState:
        """The EKF's estimate (truth plus position error from the GPS error model)."""
        ...

    def ekf_position_ok(self) -> bool:
        """True once the EKF has an absolute position (EKF_STATUS_REPORT flag 0x10)."""
        ...
