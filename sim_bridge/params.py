"""Parameter tables of the simulated autopilot and the parameter-protocol value encodings.

A realistic subset of ArduCopter 4.x and PX4 parameters (names, types and defaults as the real
firmware has them), the ones a ground station, MAVSDK or our companion actually read or that the
simulator's behaviour depends on (failsafes, speeds, takeoff and landing, stream rates). Values
persist for the run (``PARAM_SET``); nothing is written to disk.

Two wire encodings exist for integer parameters in PARAM_VALUE / PARAM_SET (MAVLink parameter
protocol): ArduPilot sends the integer *cast* to float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
and PX4 copies the integer's bytes into the float field (PARAM_ENCODE_BYTEWISE). MAVSDK decodes
according to the autopilot type, so each flavour must use its own.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = [
    "INT_TYPES",
    "MAV_PARAM_TYPE_INT8",
    "MAV_PARAM_TYPE_INT16",
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_REAL32",
    "PX4_HEXA_X_ROTORS",
    "Param",
    "ParamStore",
    "arducopter_params",
    "px4_params",
]

# MAV_PARAM_TYPE (common.xml)
MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_UINT16 = 3
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_UINT32 = 5
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
INT_TYPES = frozenset({MAV_PARAM_TYPE_UINT8, MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_UINT16,
                       MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_UINT32, MAV_PARAM_TYPE_INT32})
_INT_RANGE = {
    MAV_PARAM_TYPE_UINT8: (0, 255), MAV_PARAM_TYPE_INT8: (-128, 127),
    MAV_PARAM_TYPE_UINT16: (0, 65535), MAV_PARAM_TYPE_INT16: (-32768, 32767),
    MAV_PARAM_TYPE_UINT32: (0, 2**32 - 1), MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}

I8, I16, I32, F = MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_INT32, \
    MAV_PARAM_TYPE_REAL32


@dataclass
class Param:
    """One parameter: name (<= 16 chars), current value, MAV_PARAM_TYPE."""

    name: str
    value: float
    ptype: int


class ParamStore:
    """Ordered parameter table with the encoding of one autopilot flavour.

    ``bytewise=True`` is PX4's integer encoding, ``False`` ArduPilot's cast encoding.
    """

    def __init__(self, params: Iterable[Param], *, bytewise: bool) -> None:
        self._list = list(params)
        self._index = {p.name: i for i, p in enumerate(self._list)}
        if len(self._index) != len(self._list):
            raise ValueError("duplicate parameter names")
        self.bytewise = bytewise

    def __len__(self) -> int:
        return len(self._list)

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> float:
        return self._list[self._index[name]].value

    def get(self, name: str, default: float | None = None) -> float | None:
        """Current value of ``name`` (SI as the firmware defines it), ``default`` if unknown."""
        i = self._index.get(name)
        return default if i is None else self._list[i].value

    def index_of(self, name: str) -> int | None:
        """0-based index of ``name`` in the table, ``None`` if unknown."""
        return self._index.get(name)

    def by_index(self, index: int) -> Param | None:
        """The parameter at ``index``, ``None`` when out of range."""
        return self._list[index] if 0 <= index < len(self._list) else None

    def by_name(self, name: str) -> Param | None:
        """The parameter called ``name``, ``None`` when unknown."""
        i = self._index.get(name)
        return None if i is None else self._list[i]

    def set(self, name: str, value: float) -> bool:
        """Set a known parameter from a decoded value; integers are rounded and clamped to the
        type's range. Returns False for an unknown name or a non-finite value (left unchanged)."""
        p = self.by_name(name)
        if p is None or not math.isfinite(value):
            return False
        if p.ptype in INT_TYPES:
            lo, hi = _INT_RANGE[p.ptype]
            value = float(min(max(round(value), lo), hi))
        p.value = float(value)
        return True

    def encode(self, p: Param) -> float:
        """The float to put in PARAM_VALUE.param_value for ``p``."""
        if p.ptype in INT_TYPES and self.bytewise:
            fmt = {MAV_PARAM_TYPE_UINT8: "<B3x", MAV_PARAM_TYPE_INT8: "<b3x",
                   MAV_PARAM_TYPE_UINT16: "<H2x", MAV_PARAM_TYPE_INT16: "<h2x",
                   MAV_PARAM_TYPE_UINT32: "<I", MAV_PARAM_TYPE_INT32: "<i"}[p.ptype]
            return struct.unpack("<f", struct.pack(fmt, int(p.value)))[0]
        return float(p.value)

    def decode(self, p: Param, wire_value: float, wire_type: int) -> float:
        """Decode PARAM_SET.param_value for parameter ``p`` (sent with ``wire_type``)."""
        if self.bytewise and wire_type in INT_TYPES:
            raw = struct.pack("<f", wire_value)
            fmt = {MAV_PARAM_TYPE_UINT8: "<B3x", MAV_PARAM_TYPE_INT8: "<b3x",
                   MAV_PARAM_TYPE_UINT16: "<H2x", MAV_PARAM_TYPE_INT16: "<h2x",
                   MAV_PARAM_TYPE_UINT32: "<I", MAV_PARAM_TYPE_INT32: "<i"}[wire_type]
            return float(struct.unpack(fmt, raw)[0])
        return float(wire_value)


def _stream_rates() -> list[Param]:
    # SRn_* stream rates (ArduPilot <= 4.6; 4.7 renamed them MAVn_*): zero on every port, so
    # nothing streams until a client asks with SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM.
    out = []
    for n in range(3):
        for s in ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2",
                  "EXTRA3", "PARAMS", "ADSB"):
            out.append(Param(f"SR{n}_{s}", 0, I16))
    return out


def arducopter_params(*, battery_cells: int = 4, capacity_mah: float = 5000.0,
                      sysid: int = 1, pitch_roll_ratio: float = 1.0) -> list[Param]:
    """ArduCopter 4.x parameter subset with its defaults, for a hexa-X frame.

    Units are the firmware's (cm, cm/s, cdeg, s, V, mAh), as a ground station shows them. The
    rate gains are ArduCopter's defaults for roll (ATC_RAT_RLL_P/I 0.135, D 0.0036) and those
    times ``pitch_roll_ratio`` for pitch: the simulated controller is tuned on the machine's
    own inertia in both axes (``Hexacopter._J_ctrl``), which on ArduCopter means pitch gains
    scaled as AUTOTUNE would (companion.tuning).
    """
    cells = float(battery_cells)
    k = float(pitch_roll_ratio)
    return [
        Param("FORMAT_VERSION", 120, I16),
        Param("SYSID_THISMAV", sysid, I16),
        Param("SYSID_MYGCS", 255, I16),
        Param("FRAME_CLASS", 2, I8),          # 2 = hexa
        Param("FRAME_TYPE", 1, I8),           # 1 = X
        # outputs 1-6 drive motors 1-6 (SRV_Channel k_motor1 = 33), 7-8 disabled
        *(Param(f"SERVO{n}_FUNCTION", 32 + n if n <= 6 else 0, I16) for n in range(1, 9)),
        Param("ARMING_CHECK", 1, I32),        # 1 = all checks
        Param("ARMING_REQUIRE", 1, I8),
        Param("DISARM_DELAY", 10, I8),        # s: auto-disarm on the ground
        Param("ANGLE_MAX", 3000, I16),        # cdeg
        Param("PILOT_TKOFF_ALT", 0, F),
        Param("PILOT_SPEED_UP", 250, I16),
        Param("PILOT_SPEED_DN", 0, I16),
        Param("WPNAV_SPEED", 500, F),         # cm/s
        Param("WPNAV_SPEED_UP", 250, F),
        Param("WPNAV_SPEED_DN", 150, F),
        Param("WPNAV_ACCEL", 250, F),
        Param("WPNAV_RADIUS", 200, F),
        Param("WP_YAW_BEHAVIOR", 2, I8),      # 2 = face next waypoint except RTL
        Param("LOIT_SPEED", 1250, F),
        Param("LAND_SPEED", 50, I16),         # cm/s below LAND_ALT_LOW
        Param("LAND_SPEED_HIGH", 0, I16),     # 0: use WPNAV_SPEED_DN
        Param("LAND_ALT_LOW", 1000, I16),     # cm
        Param("RTL_ALT", 1500, I32),          # cm
        Param("RTL_ALT_FINAL", 0, I16),
        Param("RTL_LOIT_TIME", 5000, I32),    # ms
        Param("RTL_SPEED", 0, I16),
        Param("RTL_CLIMB_MIN", 0, I16),
        Param("GUID_TIMEOUT", 3, F),          # s: velocity / accel commands time out
        Param("GUID_OPTIONS", 0, I32),
        Param("FS_GCS_ENABLE", 0, I8),        # 0 off, 1 RTL, 3 SmartRTL/RTL, 4 SmartRTL/Land,
        Param("FS_GCS_TIMEOUT", 5, F),        # 5 Land, 6 Auto DO_LAND_START/RTL, 7 Brake/Land
        Param("FS_OPTIONS", 16, I32),
        Param("FS_THR_ENABLE", 1, I8),
        Param("FS_EKF_ACTION", 1, I8),
        Param("FS_EKF_THRESH", 0.8, F),
        Param("FS_CRASH_CHECK", 1, I8),
        Param("BATT_MONITOR", 4, I8),
        Param("BATT_CAPACITY", int(capacity_mah), I32),
        Param("BATT_ARM_VOLT", 0, F),
        Param("BATT_ARM_MAH", 0, I32),
        # configured for the pack as an integrator would (factory: 10.5 V for 3S, source raw):
        # resting-voltage estimate (sag-compensated), 3.7 / 3.5 V per cell
        Param("BATT_FS_VOLTSRC", 1, I8),
        Param("BATT_LOW_VOLT", round(3.7 * cells, 2), F),
        Param("BATT_CRT_VOLT", round(3.5 * cells, 2), F),
        Param("BATT_LOW_MAH", 0, F),
        Param("BATT_CRT_MAH", 0, F),
        Param("BATT_LOW_TIMER", 10, I8),
        Param("BATT_FS_LOW_ACT", 0, I8),      # 0 warn, 1 Land, 2 RTL, 3 SmartRTL/RTL, 5 term.
        Param("BATT_FS_CRT_ACT", 0, I8),
        Param("FLTMODE_CH", 5, I8),
        Param("FLTMODE1", 0, I8), Param("FLTMODE2", 2, I8), Param("FLTMODE3", 5, I8),
        Param("FLTMODE4", 4, I8), Param("FLTMODE5", 6, I8), Param("FLTMODE6", 9, I8),
        Param("INITIAL_MODE", 0, I8),
        Param("EK3_ENABLE", 1, I8),
        Param("AHRS_EKF_TYPE", 3, I8),
        Param("GPS_TYPE", 1, I8),
        Param("GPS_HDOP_GOOD", 140, I16),
        Param("FENCE_ENABLE", 0, I8),
        Param("MOT_SPIN_ARM", 0.1, F),
        Param("MOT_SPIN_MIN", 0.15, F),
        Param("MOT_SPIN_MAX", 0.95, F),
        Param("MOT_THST_EXPO", 0.65, F),
        Param("MOT_THST_HOVER", 0.35, F),
        Param("MOT_PWM_MIN", 1000, I16),
        Param("MOT_PWM_MAX", 2000, I16),
        Param("PSC_POSXY_P", 1.0, F),
        Param("PSC_VELXY_P", 2.0, F),
        Param("PSC_POSZ_P", 1.0, F),
        Param("PSC_VELZ_P", 5.0, F),
        Param("ATC_ANG_RLL_P", 4.5, F),
        Param("ATC_ANG_PIT_P", 4.5, F),
        Param("ATC_ANG_YAW_P", 4.5, F),
        Param("ATC_RAT_RLL_P", 0.135, F),
        Param("ATC_RAT_RLL_I", 0.135, F),
        Param("ATC_RAT_RLL_D", 0.0036, F),
        Param("ATC_RAT_PIT_P", round(0.135 * k, 5), F),
        Param("ATC_RAT_PIT_I", round(0.135 * k, 5), F),
        Param("ATC_RAT_PIT_D", round(0.0036 * k, 6), F),
        Param("ATC_RATE_Y_MAX", 0, F),
        Param("ATC_SLEW_YAW", 6000, F),
        Param("SERIAL2_PROTOCOL", 2, I8),     # MAVLink2 on TELEM2 (companion port)
        Param("SERIAL2_BAUD", 921, I32),
        Param("LOG_BITMASK", 176126, I32),
        *_stream_rates(),
    ]


#: PX4's generic hexa-X (ROMFS airframes/6001_hexa_x): CA_ROTORi (PX, PY, KM), rotor i on
#: output i + 1; the same numbering as ArduPilot's hexa-X (right, left, front-left,
#: rear-right, front-right, rear-left), which is the plant's
PX4_HEXA_X_ROTORS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.5, -0.05), (0.0, -0.5, 0.05), (0.43, -0.25, -0.05), (-0.43, 0.25, 0.05),
    (0.43, 0.25, 0.05), (-0.43, -0.25, -0.05))


def _px4_hexa_x_rotors() -> list[Param]:
    out = [Param("CA_ROTOR_COUNT", len(PX4_HEXA_X_ROTORS), I32)]
    for i, (px, py, km) in enumerate(PX4_HEXA_X_ROTORS):
        out += [Param(f"CA_ROTOR{i}_PX", px, F), Param(f"CA_ROTOR{i}_PY", py, F),
                Param(f"CA_ROTOR{i}_KM", km, F)]
    for n in range(1, 9):   # pwm_out: Motor 1-6 (101-106) on MAIN 1-6; its PWM defaults
        out += [Param(f"PWM_MAIN_FUNC{n}", 100 + n if n <= 6 else 0, I32),
                Param(f"PWM_MAIN_MIN{n}", 1000, I32), Param(f"PWM_MAIN_MAX{n}", 2000, I32),
                Param(f"PWM_MAIN_DIS{n}", 1000, I32)]
    return out


def px4_params(*, battery_cells: int = 4, capacity_mah: float = 5000.0,
               sysid: int = 1, pitch_roll_ratio: float = 1.0) -> list[Param]:
    """PX4 (v1.14 class) parameter subset with its defaults. Units: m, m/s, s, V, mAh. The
    pitch rate P is the roll one (MC_ROLLRATE_P 0.15) times ``pitch_roll_ratio``, as in
    :func:`arducopter_params`."""
    return [
        Param("MAV_SYS_ID", sysid, I32),
        Param("MAV_COMP_ID", 1, I32),
        Param("MAV_TYPE", 13, I32),           # MAV_TYPE_HEXAROTOR
        Param("SYS_AUTOSTART", 6001, I32),    # generic hexa X
        *_px4_hexa_x_rotors(),
        Param("THR_MDL_FAC", 0.0, F),         # linear thrust model
        Param("MIS_TAKEOFF_ALT", 2.5, F),     # m above home
        Param("MPC_XY_VEL_MAX", 12.0, F),
        Param("MPC_XY_CRUISE", 5.0, F),
        Param("MPC_Z_VEL_MAX_UP", 3.0, F),
        Param("MPC_Z_VEL_MAX_DN", 1.5, F),
        Param("MPC_TKO_SPEED", 1.5, F),
        Param("MPC_LAND_SPEED", 0.7, F),
        Param("MPC_LAND_ALT1", 10.0, F),
        Param("MPC_LAND_ALT2", 5.0, F),
        Param("RTL_RETURN_ALT", 30.0, F),
        Param("RTL_DESCEND_ALT", 10.0, F),
        Param("RTL_LAND_DELAY", 0.0, F),
        Param("COM_OF_LOSS_T", 1.0, F),       # s without set-points before offboard failsafe
        Param("COM_OBL_RC_ACT", 0, I32),      # 0 Position (Hold w/o RC), 1 Alt, 2 Manual,
        Param("COM_DISARM_LAND", 2.0, F),     # 3 Return, 4 Land, 5 Hold, 6 Term., 7 Disarm
        Param("COM_DISARM_PRFLT", 10.0, F),
        Param("COM_DL_LOSS_T", 10, I32),
        Param("NAV_DLL_ACT", 0, I32),         # 0 off, 1 Hold, 2 Return, 3 Land, 5 Term., 6 Lock
        Param("NAV_RCL_ACT", 2, I32),
        Param("COM_RC_IN_MODE", 1, I32),      # joystick / no RC
        Param("COM_ARM_WO_GPS", 1, I32),
        Param("COM_LOW_BAT_ACT", 0, I32),     # 0 warning, 2 Land, 3 Return at critical
        Param("BAT1_N_CELLS", battery_cells, I32),
        Param("BAT1_CAPACITY", float(capacity_mah), F),
        Param("BAT1_V_EMPTY", 3.5, F),
        Param("BAT1_V_CHARGED", 4.05, F),
        Param("BAT_LOW_THR", 0.15, F),
        Param("BAT_CRIT_THR", 0.07, F),
        Param("BAT_EMERGEN_THR", 0.05, F),
        Param("EKF2_AID_MASK", 1, I32),
        Param("EKF2_GPS_CHECK", 245, I32),
        Param("GF_ACTION", 2, I32),
        Param("MC_ROLL_P", 6.5, F),
        Param("MC_PITCH_P", 6.5, F),
        Param("MC_ROLLRATE_P", 0.15, F),
        Param("MC_PITCHRATE_P", round(0.15 * pitch_roll_ratio, 5), F),
        Param("MC_YAW_P", 2.8, F),
        Param("MPC_XY_P", 0.95, F),
        Param("MPC_Z_P", 1.0, F),
        Param("SDLOG_MODE", 0, I32),
    ]
