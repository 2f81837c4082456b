"""Unit conversion at the link boundary: the only place MAVLink units enter."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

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
)
from mission.frames import quaternion_to_euler

__all__ = ["MSG_IDS", "mavlink_to_si", "quaternion_to_euler"]


def mavlink_to_si(m: Any, t: float) -> Any:
    """Convert one telemetry message to its SI record (the only place MAVLink units enter).

    ATTITUDE (rad, rad/s) -> :class:`Attitude`; LOCAL_POSITION_NED (m, m/s) ->
    :class:`LocalPosition`; GLOBAL_POSITION_INT (degE7, mm, cm/s, cdeg) ->
    :class:`GlobalPosition`; HOME_POSITION (degE7, mm, local m) -> :class:`Home`;
    GPS_GLOBAL_ORIGIN -> :class:`Origin`; BATTERY_STATUS / SYS_STATUS (mV, cA, %) ->
    :class:`Battery`; GPS_RAW_INT (eph/epv = DOP x 100, h_acc/v_acc mm) -> :class:`GpsInfo`;
    EKF_STATUS_REPORT -> :class:`EkfStatus`; ESTIMATOR_STATUS (m) -> :class:`EstimatorStatus`;
    NAV_CONTROLLER_OUTPUT (nav_roll, nav_pitch, nav_bearing deg) and ATTITUDE_TARGET
    (quaternion) -> :class:`AttitudeTarget`. ``t``: loop time (s) of reception.
    """
    mt = m.get_type()
    if mt == "ATTITUDE":
        return Attitude(t, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
    if mt == "LOCAL_POSITION_NED":
        return LocalPosition(t, np.array([m.x, m.y, m.z], float),
                             np.array([m.vx, m.vy, m.vz], float))
    if mt == "GLOBAL_POSITION_INT":
        hdg = None if m.hdg == 65535 else math.radians(m.hdg / 100.0)
        return GlobalPosition(t, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                              m.relative_alt * 1e-3,
                              np.array([m.vx, m.vy, m.vz], float) * 1e-2, hdg)
    if mt == "HOME_POSITION":
        return Home(t, m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3,
                    np.array([m.x, m.y, m.z], float))
    if mt == "GPS_GLOBAL_ORIGIN":
        return Origin(t, m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
    if mt == "BATTERY_STATUS":
        cells = [v for v in m.voltages if v != 65535]
        volts = sum(cells) * 1e-3 if cells else math.nan
        ext = [v for v in getattr(m, "voltages_ext", []) or [] if v not in (0, 65535)]
        volts += sum(ext) * 1e-3
        return Battery(t, volts, None if m.current_battery == -1 else m.current_battery * 1e-2,
                       None if m.battery_remaining == -1 else m.battery_remaining / 100.0,
                       "BATTERY_STATUS")
    if mt == "SYS_STATUS":
        return Battery(t, m.voltage_battery * 1e-3 if m.voltage_battery != 65535 else math.nan,
                       None if m.current_battery == -1 else m.current_battery * 1e-2,
                       None if m.battery_remaining == -1 else m.battery_remaining / 100.0)
    if mt == "GPS_RAW_INT":
        # eph/epv are DOP x 100, never metres (common.xml); the accuracy is the mm extension
        # h_acc, 0 when unknown (AP_GPS::send_mavlink_gps_raw sends hacc = 0 without one)
        def mm(v: Any) -> float | None:
            v = int(v or 0)
            return None if v <= 0 or v >= 0xFFFFFFFF else v * 1e-3
        sats = int(m.satellites_visible)
        return GpsInfo(t, int(m.fix_type), None if sats == 255 else sats,
                       None if m.eph == 65535 else m.eph * 1e-2,
                       mm(getattr(m, "h_acc", 0)), mm(getattr(m, "v_acc", 0)))
    if mt == "EKF_STATUS_REPORT":
        flags = int(m.flags)
        return EkfStatus(t, flags, bool(flags & mavlink2.EKF_POS_HORIZ_ABS),
                         bool(flags & mavlink2.EKF_CONST_POS_MODE), float(m.pos_horiz_variance))
    if mt == "ESTIMATOR_STATUS":
        def acc(v: float) -> float | None:
            return float(v) if math.isfinite(v) and v > 0 else None
        return EstimatorStatus(t, int(m.flags), acc(m.pos_horiz_accuracy),
                               acc(m.pos_vert_accuracy))
    if mt == "NAV_CONTROLLER_OUTPUT":
        return AttitudeTarget(t, math.radians(m.nav_roll), math.radians(m.nav_pitch),
                              math.radians(m.nav_bearing), "NAV_CONTROLLER_OUTPUT")
    if mt == "ATTITUDE_TARGET":
        r, p, y = quaternion_to_euler(*(float(v) for v in m.q))
        return AttitudeTarget(t, r, p, y, "ATTITUDE_TARGET")
    if mt == "SERVO_OUTPUT_RAW":
        return np.array([getattr(m, f"servo{i}_raw", 0) or 0 for i in range(1, 17)], float)
    if mt == "EXTENDED_SYS_STATE":
        return int(m.landed_state)
    raise ValueError(f"no SI conversion for {mt}")


MSG_IDS: dict[str, int] = {cls.msgname: mid for mid, cls in mavlink2.mavlink_map.items()}
