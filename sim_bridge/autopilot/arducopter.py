"""ArduCopter 4.x: GUIDED flight, SRn_* stream rates, the Copter pre-arm checks and failsafes
(ArduCopter/mode*.cpp, AP_Arming, AP_BattMonitor, GCS_MAVLINK_Copter)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from mission.motors import ThrustCurve
from sim_bridge.autopilot.flavour import Flavour
from sim_bridge.autopilot.protocol import Cmd, M, finite
from sim_bridge.contracts import PositionTarget, VehicleState
from sim_bridge.params import ParamStore, arducopter_params

__all__ = ["ARDUCOPTER_MODES", "ArduCopter"]


# ArduCopter mode numbers (ArduCopter/mode.h): name -> (custom_mode, behaviour, needs position)
ARDUCOPTER_MODES: dict[str, tuple[int, str, bool]] = {
    "STABILIZE": (0, "hold", False),
    "ALT_HOLD": (2, "hold", False),
    "AUTO": (3, "auto", True),
    "GUIDED": (4, "guided", True),
    "LOITER": (5, "hold", True),
    "RTL": (6, "rtl", True),
    "LAND": (9, "land", False),
    "POSHOLD": (16, "hold", True),
    "BRAKE": (17, "hold", True),
}
# Copter modes a pilot cannot arm in (Mode::allows_arming() false)
_AC_NOT_ARMABLE = {"AUTO", "RTL", "LAND", "BRAKE"}


class ArduCopter(Flavour):
    """ArduCopter 4.5 as a companion sees it."""

    name = "arducopter"
    mav_autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes = ARDUCOPTER_MODES
    boot_mode = "STABILIZE"
    rejected = M.MAV_RESULT_FAILED
    refused = M.MAV_RESULT_FAILED
    bad_base_mode = M.MAV_RESULT_UNSUPPORTED
    stream_rate_params = True
    setpoints_need_takeoff = True
    pilot_aliases: ClassVar[Mapping[str, str]] = {"HOLD": "LOITER", "RETURN": "RTL",
                                                  "POSITION": "LOITER"}

    def params(self, *, battery_cells: int, capacity_mah: float, sysid: int,
               pitch_roll_ratio: float = 1.0) -> ParamStore:
        return ParamStore(arducopter_params(battery_cells=battery_cells,
                                            capacity_mah=capacity_mah, sysid=sysid,
                                            pitch_roll_ratio=pitch_roll_ratio), bytewise=False)

    def extra_builders(self) -> dict:
        # NAV_CONTROLLER_OUTPUT: nav_roll / nav_pitch are the attitude controller's target
        return {M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.ap._msg_nav_controller_output}

    def custom_mode(self, mode: str) -> int:
        return ARDUCOPTER_MODES[mode][0]

    def base_mode(self) -> int:
        ap = self.ap
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if ap.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        bm |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if ap.mode in ("AUTO", "RTL", "LOITER", "GUIDED", "POSHOLD", "BRAKE"):
            bm |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        return bm

    def system_status(self) -> int:
        # CRITICAL while any failsafe is on, STANDBY while landed (armed or not), else ACTIVE
        ap = self.ap
        if ap.failsafe:
            return M.MAV_STATE_CRITICAL
        if not ap.armed or ap.landed:
            return M.MAV_STATE_STANDBY
        return M.MAV_STATE_ACTIVE

    def mode_from_numbers(self, custom: float, sub: float) -> str | None:
        if not finite(custom):
            return None
        num = int(custom)
        for name, (n, _, _) in ARDUCOPTER_MODES.items():
            if n == num:
                return name
        return None

    def mode_from_custom_mode(self, custom_mode: int) -> str | None:
        return self.mode_from_numbers(custom_mode, 0)

    def mode_failed(self, name: str, why: str) -> None:
        self.ap.statustext(M.MAV_SEVERITY_WARNING, f"Mode change to {name} failed: {why}")

    # ---- speeds and flight
    def max_xy(self) -> float:
        return self.ap._param("WPNAV_SPEED", 500.0) / 100.0

    def max_z(self, up: bool) -> float:
        return self.ap._param("WPNAV_SPEED_UP" if up else "WPNAV_SPEED_DN", 150.0) / 100.0

    def land_speed(self, alt: float) -> float:
        p = self.ap._param
        high = p("LAND_SPEED_HIGH", 0.0) / 100.0 or self.ap._max_z(False)
        return p("LAND_SPEED", 50.0) / 100.0 if alt < p("LAND_ALT_LOW", 1000.0) / 100.0 else high

    def rtl_return_alt(self, alt_now: float) -> float:
        p = self.ap._param
        return max(p("RTL_ALT", 1500.0) / 100.0, alt_now + p("RTL_CLIMB_MIN", 0.0) / 100.0)

    def rtl_loiter_s(self) -> float:
        return self.ap._param("RTL_LOIT_TIME", 5000.0) / 1000.0

    def rtl_final_alt(self) -> float:
        return self.ap._param("RTL_ALT_FINAL", 0.0) / 100.0

    def guided_yaw(self, pos: np.ndarray, est: VehicleState) -> float:
        # WP_YAW_BEHAVIOR != 0: face the next waypoint when it is more than 2 m away
        d = pos[:2] - est.pos_ned[:2]
        if int(self.ap._param("WP_YAW_BEHAVIOR", 0)) != 0 and float(np.hypot(*d)) > 2.0:
            return math.atan2(float(d[1]), float(d[0]))
        return float(est.rpy[2])

    # ---- arming
    def prearm_failures(self, est: VehicleState, kind: str, needs_pos: bool) -> list[str]:
        ap = self.ap
        p = ap._param
        fails: list[str] = []
        checks = int(p("ARMING_CHECK", 1))
        # mandatory checks (run even with ARMING_CHECK = 0)
        if needs_pos and not ap._ekf_ok():
            fails.append("PreArm: Need Position Estimate")
        if ap.mode in _AC_NOT_ARMABLE:
            fails.append("Arm: Mode not armable")
        if checks == 0:
            return fails
        arm_v = p("BATT_ARM_VOLT", 0.0)
        low_v = p("BATT_LOW_VOLT", 0.0)
        if arm_v > 0 and est.battery_v < arm_v:
            fails.append("PreArm: Battery 1 below minimum arming voltage")
        if "battery" in ap.failsafe or (low_v > 0 and ap._batt_volts(est) < low_v):
            fails.append("PreArm: Battery 1 low voltage failsafe")
        cap = p("BATT_CAPACITY", 0.0)
        arm_mah = p("BATT_ARM_MAH", 0.0)
        if arm_mah > 0 and cap - ap._consumed_mah < arm_mah:
            fails.append("PreArm: Battery 1 below minimum arming capacity")
        if "gcs" in ap.failsafe:
            fails.append("PreArm: GCS failsafe on")
        if needs_pos:
            gps = ap.world.sensors.gps()
            if gps.fix_type < M.GPS_FIX_TYPE_3D_FIX:
                fails.append("PreArm: GPS 1: Bad fix")
        return fails

    def armed_text(self) -> str:
        return "Arming motors"

    def disarmed(self, why: str) -> None:
        self.ap.statustext(M.MAV_SEVERITY_INFO, "Disarming motors")

    def auto_disarm_delay(self) -> float:
        return self.ap._param("DISARM_DELAY", 10.0)

    # ---- failsafes
    def battery_failsafe(self, now: float, est: VehicleState) -> None:
        ap = self.ap
        p = ap._param
        low_v = p("BATT_LOW_VOLT", 0.0)
        low_mah = p("BATT_LOW_MAH", 0.0)
        cap = p("BATT_CAPACITY", 0.0)
        low = (low_v > 0 and ap._batt_volts(est) < low_v) or \
            (low_mah > 0 and cap - ap._consumed_mah < low_mah)
        if not low:
            ap._batt_low_since = None
            return
        if ap._batt_low_since is None:
            ap._batt_low_since = now
        if "battery" in ap.failsafe or now - ap._batt_low_since < p("BATT_LOW_TIMER", 10.0):
            return
        ap.failsafe.add("battery")
        ap.statustext(M.MAV_SEVERITY_CRITICAL,
                      f"Battery 1 is low {est.battery_v:.2f}V used {ap._consumed_mah:.0f} mAh")
        act = int(p("BATT_FS_LOW_ACT", 0))
        if not ap.armed or ap.landed:
            return
        if act == 1:
            ap._force_mode("LAND")
        elif act in (2, 3):
            ap._force_mode("RTL")
        elif act == 4:
            ap._force_mode("LAND")
        elif act == 5:
            ap._disarm("battery failsafe", force=True)

    def is_gcs_heartbeat(self, msg: object) -> bool:
        # only heartbeats of SYSID_MYGCS count for the GCS failsafe (GCS_MAVLINK)
        return msg.get_srcSystem() == int(self.ap._param("SYSID_MYGCS", 255))  # type: ignore

    def gcs_failsafe_settings(self) -> tuple[int, float]:
        return int(self.ap._param("FS_GCS_ENABLE", 0)), self.ap._param("FS_GCS_TIMEOUT", 5.0)

    def gcs_texts(self) -> tuple[str, str]:
        return "GCS Failsafe", "GCS Failsafe Cleared"

    def gcs_failsafe_action(self, action: int) -> None:
        ap = self.ap
        opts = int(ap._param("FS_OPTIONS", 0))
        # FS_OPTIONS: bit 1 continue in AUTO, bit 3 continue landing, bit 4 continue in
        # pilot-controlled modes (the default 16: a pilot flying by hand keeps control)
        if (opts & 2 and ap.mode == "AUTO") or (opts & 8 and ap.mode == "LAND") or \
                (opts & 16 and ap.mode in ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD")):
            return
        # 1 RTL, 3 SmartRTL->RTL, 4 SmartRTL->Land, 5 Land, 6 RTL, 7 Brake->Land
        target = {1: "RTL", 2: "RTL", 3: "RTL", 4: "LAND", 5: "LAND", 6: "RTL",
                  7: "BRAKE"}.get(action)
        if target:
            ap._force_mode(target)

    # ---- commands
    def takeoff(self, c: Cmd, est: VehicleState) -> int:
        ap = self.ap
        # Copter: COMMAND_INT must be relative-alt; COMMAND_LONG is taken as relative
        if c.is_int and c.frame not in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return M.MAV_RESULT_DENIED
        alt = c.p[6]
        if not finite(alt):
            return M.MAV_RESULT_DENIED
        must_navigate = not (finite(c.p[2]) and c.p[2] != 0.0)
        if not ap.armed or not ap.landed:
            return M.MAV_RESULT_FAILED
        if ap.mode != "GUIDED" and (must_navigate or ap.mode not in (
                "LOITER", "ALT_HOLD", "POSHOLD")):
            return M.MAV_RESULT_FAILED
        home_z = float(ap._home_ned[2]) if ap._home_ned is not None else float(est.pos_ned[2])
        if alt <= home_z - float(est.pos_ned[2]):
            return M.MAV_RESULT_FAILED   # can't take off downwards
        if ap.mode == "GUIDED" and not ap._ekf_ok():
            return M.MAV_RESULT_FAILED
        target = np.array([est.pos_ned[0], est.pos_ned[1], home_z - alt])
        tgt = PositionTarget(pos_ned=target, yaw=float(est.rpy[2]), max_speed_xy=ap._max_xy(),
                             max_speed_z=ap._max_z(True))
        ap._auto_armed = True
        ap._landed_since = None
        if ap.mode == "GUIDED":
            ap._nav = {"kind": "guided", "sub": "takeoff", "target": tgt}
        else:
            ap._nav = {"kind": "hold", "sub": "takeoff", "target": tgt}
            ap._apply(tgt)
        return M.MAV_RESULT_ACCEPTED

    def reposition(self, c: Cmd, est: VehicleState, change_mode: bool) -> int:
        # handle_command_int_do_reposition
        ap = self.ap
        if ap.mode != "GUIDED" and not change_mode:
            return M.MAV_RESULT_DENIED
        if not ap.armed:
            return M.MAV_RESULT_FAILED
        pos = ap._cmd_location(c, est)
        if pos is None:
            return M.MAV_RESULT_DENIED
        if ap.mode != "GUIDED" and not ap.set_mode("GUIDED"):
            return M.MAV_RESULT_FAILED
        ap._guided_position(pos, None, None, None, est)
        return M.MAV_RESULT_ACCEPTED

    def unknown_mode(self, number: int) -> None:
        self.ap.statustext(M.MAV_SEVERITY_WARNING, f"No such mode {number}")

    def unknown_interval(self, msgid: int) -> None:
        self.ap.statustext(M.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({msgid})")

    # ---- set-points
    def setpoint(self, pos: np.ndarray | None, vel: np.ndarray | None, yaw: float | None,
                 yaw_rate: float | None, est: VehicleState) -> None:
        ap = self.ap
        if ap.mode != "GUIDED":
            return  # Copter acts on set-points only in GUIDED
        if pos is not None:
            ap._guided_position(pos, vel, yaw, yaw_rate, est)
        elif vel is not None:
            if yaw is None and yaw_rate is None:
                yaw = float(est.rpy[2])
            ap._last_guided_cmd_t = ap._now
            ap._nav = {"kind": "guided", "sub": "vel", "target": PositionTarget(
                pos_ned=None, vel_ned=vel, yaw=yaw, yaw_rate=yaw_rate,
                max_speed_xy=max(ap._max_xy(), float(np.linalg.norm(vel[:2]))),
                max_speed_z=max(ap._max_z(True), abs(float(vel[2]))))}
        else:
            # acceleration-only / yaw-only set-points are not simulated: stop (guided init)
            self.setpoint_invalid(est)

    def setpoint_invalid(self, est: VehicleState) -> None:
        # "input is not valid so stop" (guided init: hold position)
        ap = self.ap
        if ap.mode == "GUIDED":
            ap._nav = {"kind": "guided", "sub": "pos", "pos": est.pos_ned.copy(),
                       "yaw": float(est.rpy[2])}
            ap._apply(None)

    # ---- missions and telemetry
    def mission_count(self, mission_type: int) -> int:
        # ArduPilot's mission always holds home as item 0
        return 1 if mission_type == M.MAV_MISSION_TYPE_MISSION else 0

    def pwm_range(self) -> tuple[int, int]:
        return int(self.ap._param("MOT_PWM_MIN", 1000.0)), int(self.ap._param("MOT_PWM_MAX",
                                                                                2000.0))

    def motor_channels(self) -> tuple[int | None, ...]:
        # SERVOn_FUNCTION 33 + k drives motor k + 1, which is the plant's rotor k
        out: list[int | None] = []
        for n in range(1, 9):
            k = int(self.ap._param(f"SERVO{n}_FUNCTION", 0.0)) - 33
            out.append(k if 0 <= k < 6 else None)
        return tuple(out)

    def thrust_curve(self) -> ThrustCurve:
        # AP_MotorsMulticopter: thrust -> MOT_THST_EXPO curve -> MOT_SPIN_MIN..MAX -> PWM
        p = self.ap._param
        lo, hi = self.pwm_range()
        return ThrustCurve(expo=p("MOT_THST_EXPO", 0.65), spin_min=p("MOT_SPIN_MIN", 0.15),
                           spin_max=p("MOT_SPIN_MAX", 0.95), pwm_min=lo, pwm_max=hi)

    def version(self) -> tuple[int, int]:
        caps = (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
        return caps, (4 << 24) | (5 << 16) | (7 << 8) | 255        # 4.5.7 official
