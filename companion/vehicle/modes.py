"""Flight-mode names and their MAVLink encodings on each flavour (ArduCopter/mode.h,
px4_custom_mode.h); the generic names (HOLD, RTL, LAND...) the companion uses on both."""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.vehicle.errors import VehicleError

__all__ = [
    "ARDUCOPTER_MODES",
    "CONTROL_MODE",
    "LAND_MODE",
    "PX4_MODES",
    "RTL_MODES",
    "Flavor",
    "canonical_mode",
    "custom_mode_word",
    "decode_mode",
    "encode_mode",
]


class Flavor(enum.StrEnum):
    """Autopilot firmware family."""

    ARDUCOPTER = "arducopter"
    PX4 = "px4"


#: ArduCopter flight modes: name -> custom_mode (ArduCopter/mode.h)
ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16,
    "BRAKE": 17, "THROW": 18, "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21,
    "FLOWHOLD": 22, "FOLLOW": 23, "ZIGZAG": 24, "SYSTEMID": 25, "AUTOROTATE": 26,
    "AUTO_RTL": 27,
}
#: PX4 flight modes: name -> (main mode, sub mode) (px4_custom_mode.h)
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4), "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6), "AUTO.FOLLOW_TARGET": (4, 8), "AUTO.PRECLAND": (4, 9), "ACRO": (5, 0),
    "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
# the same intent by a generic name on each flavour
ALIASES: dict[Flavor, dict[str, str]] = {
    Flavor.ARDUCOPTER: {"HOLD": "LOITER", "OFFBOARD": "GUIDED"},
    Flavor.PX4: {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "RTL": "AUTO.RTL",
                 "LAND": "AUTO.LAND", "TAKEOFF": "AUTO.TAKEOFF", "MISSION": "AUTO.MISSION",
                 "GUIDED": "OFFBOARD", "POSHOLD": "POSCTL"},
}
CONTROL_MODE = {Flavor.ARDUCOPTER: "GUIDED", Flavor.PX4: "OFFBOARD"}
LAND_MODE = {Flavor.ARDUCOPTER: "LAND", Flavor.PX4: "AUTO.LAND"}
RTL_MODES = {Flavor.ARDUCOPTER: ("RTL", "SMART_RTL", "LAND"), Flavor.PX4: ("AUTO.RTL",
                                                                            "AUTO.LAND")}


def canonical_mode(flavor: Flavor | str, name: str) -> str:
    """The flavour's own name for mode ``name`` (case-insensitive, generic aliases such as
    HOLD, RTL, LAND accepted on both). Raises :class:`VehicleError` for an unknown mode."""
    flavor = Flavor(flavor)
    key = name.strip().upper()
    key = ALIASES[flavor].get(key, key)
    table = ARDUCOPTER_MODES if flavor is Flavor.ARDUCOPTER else PX4_MODES
    if key not in table:
        raise VehicleError(f"unknown {flavor.value} mode {name!r}; known: "
                           f"{', '.join(sorted(table))}")
    return key


def encode_mode(flavor: Flavor | str, name: str, armed: bool = False
                ) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params (base_mode, custom main / mode, custom sub) for ``name``.

    base_mode = CUSTOM_MODE_ENABLED (| SAFETY_ARMED when armed, as MAVSDK sends: 129).
    ArduCopter: param2 = mode number. PX4: param2 = main mode, param3 = sub mode.
    """
    flavor = Flavor(flavor)
    key = canonical_mode(flavor, name)
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    if flavor is Flavor.ARDUCOPTER:
        return float(base), float(ARDUCOPTER_MODES[key]), 0.0
    main, sub = PX4_MODES[key]
    return float(base), float(main), float(sub)


def custom_mode_word(flavor: Flavor, key: str) -> int:
    if flavor is Flavor.ARDUCOPTER:
        return ARDUCOPTER_MODES[key]
    main, sub = PX4_MODES[key]
    return (main << 16) | (sub << 24)


_ARDU_NAMES = {v: k for k, v in ARDUCOPTER_MODES.items()}
_PX4_NAMES = {v: k for k, v in PX4_MODES.items()}


def decode_mode(flavor: Flavor | str, base_mode: int, custom_mode: int) -> str:
    """Mode name from a HEARTBEAT: ArduCopter custom_mode = mode number; PX4 custom_mode =
    (main << 16) | (sub << 24). Unknown values give ``MODE_<custom_mode>``."""
    flavor = Flavor(flavor)
    if not base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"MODE_{custom_mode}"
    if flavor is Flavor.ARDUCOPTER:
        return _ARDU_NAMES.get(custom_mode, f"MODE_{custom_mode}")
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    if main != 4:
        sub = 0  # only AUTO has sub modes
    return _PX4_NAMES.get((main, sub), f"MODE_{custom_mode}")
