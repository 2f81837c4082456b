"""The vehicle facade: what the mission executor needs from the flight controller.

:class:`Autopilot` (:mod:`.core`) composes one plugin per concern, as MAVSDK has them:
:mod:`.telemetry` (message intervals, the SI telemetry cache, mode / armed changes, readiness),
:mod:`.action` (modes, arming, takeoff, land, RTL), :mod:`.setpoints` (the position target and
its stream), :mod:`.params` (one parameter read or written). :mod:`.modes` holds the mode
encodings, :mod:`.convert` the unit conversion at the link boundary, :mod:`.records` the SI
records, :mod:`.errors` the exception types. Every public name is importable from
``companion.vehicle``.
"""

from companion.vehicle.action import ActionPlugin
from companion.vehicle.convert import mavlink_to_si, quaternion_to_euler
from companion.vehicle.core import Autopilot
from companion.vehicle.errors import (
    ArmingError,
    ModeChangeError,
    NotInControlError,
    TakeoffError,
    VehicleError,
    VehicleNotReady,
    VehicleTimeout,
)
from companion.vehicle.modes import (
    ARDUCOPTER_MODES,
    PX4_MODES,
    Flavor,
    canonical_mode,
    decode_mode,
    encode_mode,
)
from companion.vehicle.params import ParamError, ParamPlugin
from companion.vehicle.records import (
    Attitude,
    AttitudeTarget,
    Battery,
    EkfStatus,
    EstimatorStatus,
    GlobalPosition,
    GpsInfo,
    Home,
    LocalPosition,
    Origin,
    Readiness,
    StateChange,
    StatusText,
    Telemetry,
)
from companion.vehicle.setpoints import (
    POSITION_VELOCITY_YAW_MASK,
    POSITION_YAW_MASK,
    SetpointPlugin,
)
from companion.vehicle.telemetry import DEFAULT_RATES_HZ, TelemetryPlugin

__all__ = [
    "ARDUCOPTER_MODES",
    "DEFAULT_RATES_HZ",
    "POSITION_VELOCITY_YAW_MASK",
    "POSITION_YAW_MASK",
    "PX4_MODES",
    "ActionPlugin",
    "ArmingError",
    "Attitude",
    "AttitudeTarget",
    "Autopilot",
    "Battery",
    "EkfStatus",
    "EstimatorStatus",
    "Flavor",
    "GlobalPosition",
    "GpsInfo",
    "Home",
    "LocalPosition",
    "ModeChangeError",
    "NotInControlError",
    "Origin",
    "ParamError",
    "ParamPlugin",
    "Readiness",
    "SetpointPlugin",
    "StateChange",
    "StatusText",
    "TakeoffError",
    "Telemetry",
    "TelemetryPlugin",
    "VehicleError",
    "VehicleNotReady",
    "VehicleTimeout",
    "canonical_mode",
    "decode_mode",
    "encode_mode",
    "mavlink_to_si",
    "quaternion_to_euler",
]
