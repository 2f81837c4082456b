"""SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT: frames, type-mask bits and validity checks shared
by both firmwares; what a valid set-point does is the flavour's (GUIDED target or offboard
stream)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mission.frames import body_xy_to_ned
from sim_bridge.autopilot.protocol import (
    ACC_IGNORE,
    FORCE_SET,
    POS_IGNORE,
    VEL_IGNORE,
    YAW_IGNORE,
    YAW_RATE_IGNORE,
    Channel,
    M,
    finite,
)
from sim_bridge.contracts import VehicleState


class Setpoints:
    """Part of :class:`~sim_bridge.autopilot.SimAutopilot`: SET_POSITION_TARGET_* handling."""

    # ------------------------------------------------------------------ set-points
    def _on_sp_local(self, ch: Channel, m: Any) -> None:
        est = self._est()
        frame = m.coordinate_frame
        yaw_now = float(est.rpy[2])
        if frame not in self.fw.local_frames:
            self.fw.frame_unsupported(frame, est)
            return
        body = frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
        offset = frame != M.MAV_FRAME_LOCAL_NED
        pos = None
        if not m.type_mask & POS_IGNORE and (self.fw.body_positions or not body):
            pos = np.array([m.x, m.y, m.z], dtype=float)
            if body:
                pos[:2] = body_xy_to_ned(pos[:2], yaw_now)
            if offset:
                pos = pos + est.pos_ned
        vel = None
        if not m.type_mask & VEL_IGNORE:
            vel = np.array([m.vx, m.vy, m.vz], dtype=float)
            if body:
                vel[:2] = body_xy_to_ned(vel[:2], yaw_now)
        self._setpoint(m.type_mask, pos, vel, m.yaw, m.yaw_rate, body, est)

    def _on_sp_global(self, ch: Channel, m: Any) -> None:
        est = self._est()
        frame = m.coordinate_frame
        pos = None
        if not m.type_mask & POS_IGNORE:
            lat, lon = m.lat_int * 1e-7, m.lon_int * 1e-7
            if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (m.lat_int == 0 and
                                                                  m.lon_int == 0):
                self._setpoint_invalid(est)
                return
            if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
                alt = m.alt
            elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                           M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
                alt = self._home_amsl() + m.alt
            else:
                self._setpoint_invalid(est)
                return
            if not finite(alt):
                self._setpoint_invalid(est)
                return
            pos = self.global_to_ned(lat, lon, alt)
        vel = None
        if not m.type_mask & VEL_IGNORE:
            vel = np.array([m.vx, m.vy, m.vz], dtype=float)
        self._setpoint(m.type_mask, pos, vel, m.yaw, m.yaw_rate, False, est)

    def _setpoint_invalid(self, est: VehicleState) -> None:
        self.fw.setpoint_invalid(est)

    def _setpoint(self, mask: int, pos: np.ndarray | None, vel: np.ndarray | None,
                  yaw: float, yaw_rate: float, body: bool, est: VehicleState) -> None:
        use_yaw = not mask & YAW_IGNORE and finite(yaw)
        use_rate = not mask & YAW_RATE_IGNORE and finite(yaw_rate)
        accel = not mask & ACC_IGNORE
        force = bool(mask & FORCE_SET)
        if (pos is not None and not np.all(np.isfinite(pos))) or \
                (vel is not None and not np.all(np.isfinite(vel))) or (force and accel):
            self._setpoint_invalid(est)
            return
        yaw_t = None
        if use_yaw:
            yaw_t = float(yaw) + (float(est.rpy[2]) if body else 0.0)
        rate_t = float(yaw_rate) if use_rate and not use_yaw else None
        self._last_setpoint_t = self._now
        self.fw.setpoint(pos, vel, yaw_t, rate_t, est)

    def _guided_position(self, pos: np.ndarray, vel: np.ndarray | None, yaw: float | None,
                         yaw_rate: float | None, est: VehicleState) -> None:
        if yaw is None and yaw_rate is None:
            yaw = self.fw.guided_yaw(pos, est)
        self._last_guided_cmd_t = self._now
        tgt = self._pos_target(pos, yaw, yaw_rate, vel)
        self._nav = {"kind": "guided", "sub": "posvel" if vel is not None else "pos",
                     "target": tgt, "pos": pos}

