"""PX4 1.14: OFFBOARD flight on a set-point stream, the TAKEOFF mode, the commander's checks and
failsafes (commander, navigator, MavlinkReceiver)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from sim_bridge.autopilot.flavour import Flavour
from sim_bridge.autopilot.protocol import Cmd, M, finite
from sim_bridge.contracts import PositionTarget, VehicleState
from sim_bridge.params import ParamStore, px4_params

__all__ = ["PX4", "PX4_MODES", "px4_custom_mode"]

# PX4 main / sub modes (px4_custom_mode.h)
PX4_MODES: dict[str, tuple[tuple[int, int], str, bool]] = {
    "MANUAL": ((1, 0), "hold", False),
    "ALTCTL": ((2, 0), "hold", False),
    "POSCTL": ((3, 0), "hold", True),
    "TAKEOFF": ((4, 2), "takeoff", True),
    "HOLD": ((4, 3), "hold", True),          # AUTO.LOITER
    "MISSION": ((4, 4), "auto", True),
    "RTL": ((4, 5), "rtl", True),
    "LAND": ((4, 6), "land", False),
    "ACRO": ((5, 0), "hold", False),
    "OFFBOARD": ((6, 0), "offboard", True),
    "STABILIZED": ((7, 0), "hold", False),
}


def px4_custom_mode(main: int, sub: int) -> int:
    """PX4 custom_mode word: main mode in bits 16-23, sub mode in bits 24-31."""
    return (main << 16) | (sub << 24)



class PX4(Flavour):
    """PX4 1.14 as a companion sees it."""

    name = "px4"
    mav_autopilot = M.MAV_AUTOPILOT_PX4
    modes = PX4_MODES
    boot_mode = "HOLD"
    rejected = M.MAV_RESULT_TEMPORARILY_REJECTED
    refused = M.MAV_RESULT_DENIED
    bad_base_mode = M.MAV_RESULT_DENIED
    answers_ping = True
    no_mission_why = "no mission"
    pilot_aliases: ClassVar[Mapping[str, str]] = {
        "LOITER": "HOLD", "AUTO.LOITER": "HOLD", "AUTO.RTL": "RTL", "AUTO.LAND": "LAND",
        "AUTO.TAKEOFF": "TAKEOFF", "AUTO.MISSION": "MISSION", "POSITION": "POSCTL",
        "ALTITUDE": "ALTCTL", "RETURN": "RTL"}

    #: mavlink_receiver.cpp takes LOCAL_NED and BODY_NED only, and no position in BODY_NED
    local_frames = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED)
    body_positions = False

    def extra_builders(self) -> dict:
        # EKF2's accuracy (streams/ESTIMATOR_STATUS.hpp); PX4 has no EKF_STATUS_REPORT stream
        return {M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.ap._msg_estimator_status}

    def frame_unsupported(self, frame: int, est: VehicleState) -> None:
        self.ap.statustext(M.MAV_SEVERITY_CRITICAL,
                           f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported")

    def params(self, *, battery_cells: int, capacity_mah: float, sysid: int,
               pitch_roll_ratio: float = 1.0) -> ParamStore:
        return ParamStore(px4_params(battery_cells=battery_cells, capacity_mah=capacity_mah,
                                     sysid=sysid,
                                     pitch_roll_ratio=pitch_roll_ratio), bytewise=True)

    def custom_mode(self, mode: str) -> int:
        main, sub = PX4_MODES[mode][0]
        return px4_custom_mode(main, sub)

    def base_mode(self) -> int:
        ap = self.ap
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if ap.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        kind = PX4_MODES[ap.mode][1]
        if ap.mode in ("MANUAL", "STABILIZED", "ACRO", "ALTCTL"):
            bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif ap.mode == "POSCTL":
            bm |= (M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | M.MAV_MODE_FLAG_GUIDED_ENABLED)
        elif kind:
            bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | M.MAV_MODE_FLAG_GUIDED_ENABLED)
        return bm

    def system_status(self) -> int:
        # CRITICAL in failsafe when armed, ACTIVE when armed, STANDBY disarmed
        ap = self.ap
        if not ap.armed:
            return M.MAV_STATE_STANDBY
        return M.MAV_STATE_CRITICAL if ap.failsafe else M.MAV_STATE_ACTIVE

    def mode_from_numbers(self, custom: float, sub: float) -> str | None:
        if not finite(custom):
            return None
        main = int(custom)
        s = int(sub) if finite(sub) else 0
        for name, ((mm, ss), _, _) in PX4_MODES.items():
            if mm == main and (ss == s or (mm != 4 and s == 0)):
                return name
        return None

    def mode_from_custom_mode(self, custom_mode: int) -> str | None:
        return self.mode_from_numbers((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    # ---- mode changes
    def can_enter(self, kind: str) -> bool:
        ap = self.ap
        if kind == "offboard" and not self.offboard_stream_live():
            ap.statustext(M.MAV_SEVERITY_CRITICAL,
                          "Switching to Offboard is currently not available")
            return False
        return not (kind == "takeoff" and not ap.armed)

    def mode_failed(self, name: str, why: str) -> None:
        self.ap.statustext(M.MAV_SEVERITY_CRITICAL,
                           f"Switching to {name} is not available: {why}")

    def enter(self, kind: str) -> bool:
        ap = self.ap
        if kind == "offboard":
            ap._nav = {"kind": "offboard"}
            if ap._offboard_target is not None:
                ap._apply(ap._offboard_target)
            return True
        return kind == "takeoff"   # the takeoff command sets the target

    def run(self, kind: str, now: float, est: VehicleState) -> bool:
        if kind == "offboard":
            self._run_offboard(now)
            return True
        if kind == "takeoff":
            self._run_takeoff(est)
            return True
        return False

    def offboard_stream_live(self) -> bool:
        # PX4 needs the set-point stream at > 2 Hz: the last one no older than 0.5 s
        return self.ap._now - self.ap._last_setpoint_t <= 0.5

    def _run_offboard(self, now: float) -> None:
        ap = self.ap
        if now - ap._last_setpoint_t > ap._param("COM_OF_LOSS_T", 1.0):
            act = int(ap._param("COM_OBL_RC_ACT", 0))
            ap.statustext(M.MAV_SEVERITY_CRITICAL, "Failsafe: offboard control lost")
            ap.failsafe.add("offboard")
            target = {3: "RTL", 4: "LAND"}.get(act, "HOLD")   # no RC: Position -> Hold
            if act == 7:
                ap._disarm("offboard loss", force=True)
                target = "HOLD"
            ap._force_mode(target)
            return
        if ap._offboard_target is not None:
            ap._apply(ap._offboard_target)

    def _run_takeoff(self, est: VehicleState) -> None:
        ap = self.ap
        tgt = ap._nav.get("target")
        if tgt is None:
            return
        ap._apply(tgt)
        if abs(float(est.pos_ned[2]) - float(tgt.pos_ned[2])) < 0.2:
            # takeoff done: PX4 switches to AUTO.LOITER at the takeoff point
            ap.mode = "HOLD"
            ap._nav = {"kind": "hold"}
            ap._apply(ap._pos_target(tgt.pos_ned, tgt.yaw))

    # ---- speeds and flight
    def max_xy(self) -> float:
        return self.ap._param("MPC_XY_CRUISE", 5.0)

    def max_z(self, up: bool) -> float:
        return self.ap._param("MPC_Z_VEL_MAX_UP" if up else "MPC_Z_VEL_MAX_DN", 1.5)

    def land_speed(self, alt: float) -> float:
        p = self.ap._param
        return p("MPC_LAND_SPEED", 0.7) if alt < p("MPC_LAND_ALT2", 5.0) else self.ap._max_z(
            False)

    def rtl_return_alt(self, alt_now: float) -> float:
        return max(self.ap._param("RTL_RETURN_ALT", 60.0), alt_now)

    def rtl_loiter_s(self) -> float:
        return self.ap._param("RTL_LAND_DELAY", 0.0)

    # ---- arming
    def prearm_failures(self, est: VehicleState, kind: str, needs_pos: bool) -> list[str]:
        ap = self.ap
        p = ap._param
        fails: list[str] = []
        if needs_pos and not ap._ekf_ok():
            fails.append("Preflight Fail: No valid global position")
        v_empty = p("BAT1_V_EMPTY", 3.5) * p("BAT1_N_CELLS", 4)
        if est.battery_remaining < p("BAT_LOW_THR", 0.15) or est.battery_v < v_empty:
            fails.append("Preflight Fail: low battery")
        if "gcs" in ap.failsafe:
            fails.append("Preflight Fail: No connection to the ground control station")
        if kind in ("land", "rtl", "auto"):
            fails.append(f"Arming denied: not possible in {ap.mode}")
        return fails

    def armed_text(self) -> str:
        return "Armed by external command"

    def disarmed(self, why: str) -> None:
        ap = self.ap
        ap.statustext(M.MAV_SEVERITY_INFO, f"Disarmed by {why}")
        if ap.mode in ("LAND", "TAKEOFF", "RTL"):
            ap.mode = "HOLD"
            ap._nav = {"kind": "hold"}

    def auto_disarm_delay(self) -> float:
        p = self.ap._param
        return p("COM_DISARM_LAND", 2.0) if self.ap._was_airborne else p("COM_DISARM_PRFLT",
                                                                         10.0)

    # ---- failsafes
    def battery_failsafe(self, now: float, est: VehicleState) -> None:
        ap = self.ap
        low = est.battery_remaining < ap._param("BAT_LOW_THR", 0.15)
        if low and "battery" not in ap.failsafe:
            ap.failsafe.add("battery")
            ap.statustext(M.MAV_SEVERITY_WARNING, "Low battery level! Return advised")
            act = int(ap._param("COM_LOW_BAT_ACT", 0))
            if ap.armed and not ap.landed and act in (2, 3):
                ap._force_mode("LAND" if act == 2 else "RTL")

    def is_gcs_heartbeat(self, msg: object) -> bool:
        return msg.type == M.MAV_TYPE_GCS  # type: ignore[attr-defined]

    def gcs_failsafe_settings(self) -> tuple[int, float]:
        return int(self.ap._param("NAV_DLL_ACT", 0)), self.ap._param("COM_DL_LOSS_T", 10.0)

    def gcs_texts(self) -> tuple[str, str]:
        return "Connection to ground station lost", "Data link regained"

    def gcs_failsafe_action(self, action: int) -> None:
        target = {1: "HOLD", 2: "RTL", 3: "LAND"}.get(action)
        if action == 5:
            self.ap._disarm("gcs failsafe", force=True)
        elif target:
            self.ap._force_mode(target)

    # ---- commands
    def takeoff(self, c: Cmd, est: VehicleState) -> int:
        ap = self.ap
        if not ap._ekf_ok():
            ap.statustext(M.MAV_SEVERITY_CRITICAL, "Takeoff denied: no global position")
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if not ap.armed:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if not ap.landed:
            return M.MAV_RESULT_DENIED
        home_amsl = ap._home_amsl()
        alt_amsl = c.p[6] if finite(c.p[6]) else home_amsl + ap._param("MIS_TAKEOFF_ALT", 2.5)
        if alt_amsl <= home_amsl:
            return M.MAV_RESULT_DENIED
        pos = est.pos_ned.copy()
        if finite(c.p[4]) and finite(c.p[5]) and not (c.p[4] == 0 and c.p[5] == 0):
            pos = ap.global_to_ned(c.p[4], c.p[5], alt_amsl)
        yaw = math.radians(c.p[3]) if finite(c.p[3]) else float(est.rpy[2])
        z = float(ap.world.origin[2] - alt_amsl)
        tgt = PositionTarget(pos_ned=np.array([pos[0], pos[1], z]), yaw=yaw,
                             max_speed_xy=ap._max_xy(),
                             max_speed_z=ap._param("MPC_TKO_SPEED", 1.5))
        ap.mode = "TAKEOFF"
        ap._nav = {"kind": "takeoff", "target": tgt}
        ap._landed_since = None
        ap._apply(tgt)
        return M.MAV_RESULT_ACCEPTED

    def reposition(self, c: Cmd, est: VehicleState, change_mode: bool) -> int:
        ap = self.ap
        if not ap.armed:
            return M.MAV_RESULT_DENIED
        pos = ap._cmd_location(c, est)
        if pos is None:
            return M.MAV_RESULT_DENIED
        if ap.mode != "HOLD":
            if not change_mode:
                # PX4 acks it; the navigator only acts on a reposition in HOLD
                return M.MAV_RESULT_ACCEPTED
            if not ap.set_mode("HOLD"):
                ap.statustext(M.MAV_SEVERITY_CRITICAL, "Reposition command rejected")
                return M.MAV_RESULT_TEMPORARILY_REJECTED
        yaw = c.p[3] if finite(c.p[3]) else None
        tgt = ap._pos_target(pos, yaw if yaw is not None else float(est.rpy[2]))
        ap._nav = {"kind": "hold", "target": tgt}
        ap._apply(tgt)
        return M.MAV_RESULT_ACCEPTED

    # ---- set-points
    def setpoint(self, pos: np.ndarray | None, vel: np.ndarray | None, yaw: float | None,
                 yaw_rate: float | None, est: VehicleState) -> None:
        # every set-point feeds the offboard stream, in any mode
        ap = self.ap
        if pos is None and vel is None:
            return  # attitude / acceleration-only set-points are not simulated
        if yaw is None and yaw_rate is None:
            yaw = float(est.rpy[2]) if ap._offboard_target is None else ap._offboard_target.yaw
        up = pos is None or float(pos[2]) < float(est.pos_ned[2])
        ap._offboard_target = PositionTarget(
            pos_ned=pos, vel_ned=vel, yaw=yaw, yaw_rate=yaw_rate,
            max_speed_xy=ap._param("MPC_XY_VEL_MAX", 12.0), max_speed_z=ap._max_z(up))

    # ---- missions and telemetry
    def mission_count(self, mission_type: int) -> int:
        return 0   # PX4's empty mission has no items

    def pwm_range(self) -> tuple[int, int]:
        return (int(self.ap._param("PWM_MAIN_MIN1", 1000.0)),
                int(self.ap._param("PWM_MAIN_MAX1", 2000.0)))

    def motor_channels(self) -> tuple[int | None, ...]:
        # PWM_MAIN_FUNCn = 101 + i drives CA rotor i; the plant's rotor nearest its bearing
        p = self.ap._param
        rotors = self.ap.world.vehicle.rotor_positions
        bearings = [math.atan2(y, x) for x, y in rotors]
        out: list[int | None] = []
        for n in range(1, 9):
            i = int(p(f"PWM_MAIN_FUNC{n}", 0.0)) - 101
            if not 0 <= i < int(p("CA_ROTOR_COUNT", 0.0)):
                out.append(None)
                continue
            b = math.atan2(p(f"CA_ROTOR{i}_PY"), p(f"CA_ROTOR{i}_PX"))
            out.append(min(range(len(bearings)), key=lambda k: abs(
                math.remainder(bearings[k] - b, math.tau))))
        return tuple(out)

    def version(self) -> tuple[int, int]:
        return (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                (1 << 24) | (14 << 16) | (0 << 8) | 255)       # v1.14.0 release
