"""COMMAND_LONG / COMMAND_INT: each addressed command gets exactly one COMMAND_ACK at once;
unknown commands are MAV_RESULT_UNSUPPORTED; NaN parameters are tested before any int()."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from sim_bridge.autopilot.protocol import (
    MAGIC_FORCE_ARM,
    MAGIC_FORCE_DISARM,
    Channel,
    Cmd,
    Failed,
    M,
    finite,
)
from sim_bridge.contracts import PositionTarget, VehicleState


class Commands:
    """Part of :class:`~sim_bridge.autopilot.SimAutopilot`: the MAV_CMD handlers."""

    # ------------------------------------------------------------------ commands
    def _on_command_long(self, ch: Channel, m: Any) -> None:
        cmd = Cmd(m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6,
                               m.param7), None, m.get_srcSystem(), m.get_srcComponent(), False)
        self._command(ch, cmd)

    def _on_command_int(self, ch: Channel, m: Any) -> None:
        cmd = Cmd(m.command, (m.param1, m.param2, m.param3, m.param4, m.x * 1e-7, m.y * 1e-7,
                               m.z), m.frame, m.get_srcSystem(), m.get_srcComponent(), True,
                   m.x, m.y)
        self._command(ch, cmd)

    def _command(self, ch: Channel, cmd: Cmd) -> None:
        self.stats.commands[cmd.command] = self.stats.commands.get(cmd.command, 0) + 1
        handler = self._cmd_table.get(cmd.command)
        after: Callable[[], None] | None = None
        if handler is None:
            result = M.MAV_RESULT_UNSUPPORTED
        else:
            try:
                out = handler(ch, cmd)
                if isinstance(out, tuple):
                    result, after = out
                else:
                    result = M.MAV_RESULT_ACCEPTED if out is None else int(out)
            except Failed as f:
                result = f.result
                if f.text:
                    self.statustext(M.MAV_SEVERITY_WARNING, f.text)
        self._send(ch, M.MAVLink_command_ack_message(
            cmd.command, result, 0, 0, cmd.src_sys, cmd.src_comp))
        if after is not None:
            after()

    def _command_table(self) -> dict[int, Callable[[Channel, Cmd], Any]]:
        return {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            M.MAV_CMD_NAV_LAND: self._cmd_land,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._cmd_rtl,
            M.MAV_CMD_DO_REPOSITION: self._cmd_reposition,
            M.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            M.MAV_CMD_CONDITION_YAW: self._cmd_condition_yaw,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_autopilot_version,
            M.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home,
            M.MAV_CMD_DO_SET_HOME: self._cmd_set_home,
            M.MAV_CMD_DO_FLIGHTTERMINATION: self._cmd_terminate,
            M.MAV_CMD_MISSION_START: self._cmd_mission_start,
            M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self._cmd_reboot,
        }

    def _cmd_arm(self, ch: Channel, c: Cmd) -> int:
        p1, p2 = c.p[0], c.p[1]
        if not finite(p1):
            return M.MAV_RESULT_DENIED
        if p1 == 1.0:
            ok, _ = self.arm(force=finite(p2) and p2 in (MAGIC_FORCE_ARM, MAGIC_FORCE_DISARM))
            if ok:
                return M.MAV_RESULT_ACCEPTED
            return self.fw.rejected
        if p1 == 0.0:
            forced = finite(p2) and p2 == MAGIC_FORCE_DISARM
            if self._disarm("external command", force=forced):
                return M.MAV_RESULT_ACCEPTED
            return M.MAV_RESULT_FAILED
        return M.MAV_RESULT_DENIED

    def _cmd_set_mode(self, ch: Channel, c: Cmd) -> int:
        base = c.p[0]
        if not finite(base) or not (int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return self.fw.bad_base_mode
        name = self.fw.mode_from_numbers(c.p[1], c.p[2])
        if name is None:
            if finite(c.p[1]):
                self.fw.unknown_mode(int(c.p[1]))
            return self.fw.refused
        if self.set_mode(name):
            return M.MAV_RESULT_ACCEPTED
        return self.fw.rejected

    def _on_set_mode(self, ch: Channel, m: Any) -> None:
        # legacy SET_MODE message: ArduPilot acks it with command = the message id (11)
        ok = False
        if m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            name = self.fw.mode_from_custom_mode(int(m.custom_mode))
            ok = name is not None and self.set_mode(name)
        self._send(ch, M.MAVLink_command_ack_message(
            M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED, 0,
            0, m.get_srcSystem(), m.get_srcComponent()))

    def _cmd_takeoff(self, ch: Channel, c: Cmd) -> int:
        return self.fw.takeoff(c, self._est())

    def _cmd_land(self, ch: Channel, c: Cmd) -> int:
        if self.set_mode("LAND"):
            return M.MAV_RESULT_ACCEPTED
        return self.fw.rejected

    def _cmd_rtl(self, ch: Channel, c: Cmd) -> int:
        if self.set_mode("RTL"):
            return M.MAV_RESULT_ACCEPTED
        return self.fw.rejected

    def _cmd_location(self, c: Cmd, est: VehicleState) -> np.ndarray | None:
        """Target of a location command in local NED; NaN / zero lat-lon keep the current
        horizontal position, NaN altitude keeps the current altitude."""
        frame = c.frame if c.is_int else M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        lat, lon, z = c.p[4], c.p[5], c.p[6]
        if c.is_int:
            lat, lon = c.x_int * 1e-7, c.y_int * 1e-7
        cur_lat, cur_lon, cur_alt = self.ned_to_global(est.pos_ned)
        if not (finite(lat) and finite(lon)) or (lat == 0.0 and lon == 0.0):
            lat, lon = cur_lat, cur_lon
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return None
        if not finite(z):
            alt_amsl = cur_alt
        elif frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            alt_amsl = z
        elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            # flat world: terrain is at home altitude
            alt_amsl = self._home_amsl() + z
        else:
            return None
        return self.global_to_ned(lat, lon, alt_amsl)

    def _cmd_reposition(self, ch: Channel, c: Cmd) -> int:
        est = self._est()
        change_mode = finite(c.p[1]) and (int(c.p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        return self.fw.reposition(c, est, bool(change_mode))

    def _cmd_change_speed(self, ch: Channel, c: Cmd) -> int:
        """DO_CHANGE_SPEED: p1 speed type (0/1 horizontal, 2 climb, 3 descent), p2 m/s."""
        kind, speed = c.p[0], c.p[1]
        if not finite(speed) or speed <= 0:
            return self.fw.refused
        kind = kind if finite(kind) else 1.0
        if kind > 2.9:
            self._speed_z[False] = float(speed)
        elif kind > 1.9:
            self._speed_z[True] = float(speed)
        else:
            self._speed_xy = float(speed)
        nav = self._nav
        tgt = nav.get("target")
        if tgt is not None and tgt.pos_ned is not None:
            est = self._est()
            up = not np.isfinite(tgt.pos_ned[2]) or float(tgt.pos_ned[2]) < float(est.pos_ned[2])
            tgt.max_speed_xy = self._max_xy()
            tgt.max_speed_z = self._max_z(up)
            self._applied_target = "unset"
        return M.MAV_RESULT_ACCEPTED

    def _cmd_condition_yaw(self, ch: Channel, c: Cmd) -> int:
        if self.mode != "GUIDED" or not finite(c.p[0]):
            return M.MAV_RESULT_FAILED
        est = self._est()
        yaw = math.radians(c.p[0])
        if finite(c.p[3]) and c.p[3] != 0:
            direction = -1.0 if (finite(c.p[2]) and c.p[2] < 0) else 1.0
            yaw = float(est.rpy[2]) + direction * yaw
        nav = self._nav
        tgt = nav.get("target")
        if tgt is None:
            pos = nav.get("pos", est.pos_ned)
            tgt = self._pos_target(np.array(pos), None)
        tgt = PositionTarget(pos_ned=tgt.pos_ned, vel_ned=tgt.vel_ned, yaw=yaw, yaw_rate=None,
                             max_speed_xy=tgt.max_speed_xy, max_speed_z=tgt.max_speed_z)
        nav["target"] = tgt
        nav.setdefault("sub", "pos")
        return M.MAV_RESULT_ACCEPTED

    def _cmd_set_message_interval(self, ch: Channel, c: Cmd) -> int:
        msgid, interval = c.p[0], c.p[1]
        if not (finite(msgid) and finite(interval)):
            return M.MAV_RESULT_DENIED
        mid = int(msgid)
        if mid not in self._builders or mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            self.fw.unknown_interval(mid)
            return self.fw.refused
        if interval < 0:
            ch.intervals.pop(mid, None)
            ch.disabled.add(mid)
        elif interval == 0:
            # default rate: back to the stream-rate group (zero on a companion port)
            ch.intervals.pop(mid, None)
            ch.disabled.discard(mid)
        else:
            ch.intervals[mid] = max(interval * 1e-6, 0.0025)   # ArduPilot caps at 400 Hz
            ch.disabled.discard(mid)
            ch.next_due.pop(mid, None)
        self._interval_changed.set()
        return M.MAV_RESULT_ACCEPTED

    def _cmd_request_message(self, ch: Channel, c: Cmd) -> Any:
        if not finite(c.p[0]):
            return M.MAV_RESULT_DENIED
        mid = int(c.p[0])
        builder = self._builders.get(mid)
        if builder is None:
            return self.fw.refused

        def after() -> None:
            msg = builder()
            if msg is not None:   # e.g. HOME_POSITION before home is set: nothing (as AP)
                self._send(ch, msg)
        return M.MAV_RESULT_ACCEPTED, after

    def _cmd_request_autopilot_version(self, ch: Channel, c: Cmd) -> Any:
        return M.MAV_RESULT_ACCEPTED, lambda: self._send(ch, self._msg_autopilot_version())

    def _cmd_get_home(self, ch: Channel, c: Cmd) -> Any:
        def after() -> None:
            msg = self._msg_home_position()
            if msg is not None:
                self._send(ch, msg)
        return M.MAV_RESULT_ACCEPTED, after

    def _cmd_set_home(self, ch: Channel, c: Cmd) -> int:
        est = self._est()
        if not self._origin_set:
            return M.MAV_RESULT_FAILED
        if finite(c.p[0]) and c.p[0] == 1.0:
            self._set_home(est.pos_ned)
            return M.MAV_RESULT_ACCEPTED
        pos = self._cmd_location(c, est)
        if pos is None:
            return M.MAV_RESULT_DENIED
        if not c.is_int and finite(c.p[6]):
            # COMMAND_LONG DO_SET_HOME altitude is AMSL (MAVLink spec)
            pos[2] = float(self.world.origin[2] - c.p[6])
        self._set_home(pos)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_terminate(self, ch: Channel, c: Cmd) -> int:
        if finite(c.p[0]) and c.p[0] > 0.5:
            self._disarm("flight termination", force=True)
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_FAILED

    def _cmd_mission_start(self, ch: Channel, c: Cmd) -> int:
        # no mission is stored: refuse as the firmware does with an empty mission
        return self.fw.refused

    # ---------- reboot and battery swap
    REBOOT_S = 4.0
