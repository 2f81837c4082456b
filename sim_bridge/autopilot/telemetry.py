"""Telemetry: the legacy REQUEST_DATA_STREAM groups and one builder per streamable message.
Units: MAVLink's wire units (1e7 deg, mm, cm/s, cdeg) are made here from the SI state."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mission.frames import euler_to_quaternion
from sim_bridge.autopilot.protocol import STREAM_GROUPS, STREAM_PARAM, Channel, M, i16, u16

__all__ = ["Telemetry", "euler_to_quaternion"]


class Telemetry:
    """Part of :class:`~sim_bridge.autopilot.SimAutopilot`: stream requests and the message
    builders."""

    def _on_request_data_stream(self, ch: Channel, m: Any) -> None:
        rate = float(m.req_message_rate) if m.start_stop else 0.0
        groups = list(STREAM_GROUPS) if m.req_stream_id == M.MAV_DATA_STREAM_ALL \
            else [m.req_stream_id]
        for g in groups:
            if g in STREAM_GROUPS:
                ch.group_rates[g] = rate
                if self.fw.stream_rate_params:
                    # ArduPilot stores the rate in this port's SRn_* parameter (not saved)
                    self.params.set(f"SR{ch.index % 3}_{STREAM_PARAM[g]}", rate)
        self._interval_changed.set()

    # ------------------------------------------------------------------ message builders
    def _boot_ms(self) -> int:
        return int(self.time_boot_s * 1000) & 0xFFFFFFFF

    def _msg_heartbeat(self) -> Any:
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_HEXAROTOR, self.fw.mav_autopilot,
                                           self.base_mode(), self.custom_mode(),
                                           self.system_status(), 3)

    def _sensor_bits(self) -> tuple[int, int, int]:
        base = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_AHRS
                | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK)
        present = base
        enabled = base
        health = base
        gps = self.world.sensors.gps()
        if gps.fix_type < M.GPS_FIX_TYPE_3D_FIX:
            health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
        if not self._ekf_ok():
            health &= ~(M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
        if "battery" in self.failsafe:
            health &= ~M.MAV_SYS_STATUS_SENSOR_BATTERY
        if not self.armed:
            enabled &= ~M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            if self._prearm_quiet():
                health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
        return present, enabled, health

    def _prearm_quiet(self) -> bool:
        """True if a pre-arm check fails now (no STATUSTEXT: for the SYS_STATUS bit)."""
        return bool(self._prearm_failures())

    def _msg_sys_status(self) -> Any:
        est = self._est()
        present, enabled, health = self._sensor_bits()
        remaining = round(100 * min(max(est.battery_remaining, 0.0), 1.0))
        return M.MAVLink_sys_status_message(
            present, enabled, health, 250, u16(est.battery_v * 1000),
            i16(est.battery_a * 100), remaining, 0, 0, 0, 0, 0, 0)

    def _msg_gps_raw_int(self) -> Any:
        g = self.world.sensors.gps()
        vn, ve, _ = g.vel_ned
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360 * 100) if speed > 0.2 else 65535
        # as AP_GPS::send_mavlink_gps_raw / PX4's GPS_RAW_INT stream fill it: eph/epv = DOP x
        # 100 (UINT16_MAX unknown), the accuracies in the mm extensions (0 = none), no
        # ellipsoid height (ArduPilot sends 0 without the receiver's undulation)
        def dop(v: float | None) -> int:
            return 65535 if v is None else min(u16(v * 100), 65534)

        def mm(v: float | None) -> int:
            return 0 if v is None else min(max(round(v * 1000), 1), 0xFFFFFFFE)
        return M.MAVLink_gps_raw_int_message(
            int(self.time_boot_s * 1e6), g.fix_type, round(g.lat_deg * 1e7),
            round(g.lon_deg * 1e7), round(g.alt_amsl_m * 1000), dop(g.hdop), dop(g.vdop),
            u16(speed * 100), cog, min(g.satellites, 255), 0, mm(g.h_acc_m), mm(g.v_acc_m),
            mm(g.vel_acc_m_s), 0, 0)

    def _msg_attitude(self) -> Any:
        est = self._est()
        r, p, y = (float(v) for v in est.rpy)
        w = est.omega_body
        return M.MAVLink_attitude_message(self._boot_ms(), r, p, y, float(w[0]), float(w[1]),
                                          float(w[2]))

    def _att_target(self) -> tuple[float, float, float] | None:
        """The vehicle's attitude-controller target (roll, pitch, yaw; rad, ZYX Euler, NED),
        None for a plant that does not expose one."""
        tgt = getattr(self.world.vehicle, "att_target", None)
        if tgt is None:
            return None
        r, p, y = (float(v) for v in tgt)
        return r, p, y

    def _msg_attitude_target(self) -> Any:
        # ArduCopter / PX4 send the attitude controller's target quaternion; this plant keeps no
        # target body rates, so their ignore bits are set rather than sending zeros as data
        tgt = self._att_target()
        if tgt is None:
            return None
        q = euler_to_quaternion(*tgt)
        thrust = float(np.mean(self._truth().motors)) if self.armed else 0.0
        mask = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        return M.MAVLink_attitude_target_message(self._boot_ms(), mask, list(q), 0.0, 0.0, 0.0,
                                                 min(max(thrust, 0.0), 1.0))

    def _msg_nav_controller_output(self) -> Any:
        # GCS_MAVLINK_Copter::send_nav_controller_output: nav_roll / nav_pitch / nav_bearing =
        # attitude_control->get_att_target_euler_cd() in deg; bearing and distance to the
        # position target, altitude error = target minus current height (m)
        tgt = self._att_target()
        if tgt is None:
            return None
        r, p, y = (math.degrees(v) for v in tgt)
        est = self._est()
        target = self._applied_target
        pos = getattr(target, "pos_ned", None) if target != "unset" else None
        wp_bearing, wp_dist, alt_err = 0, 0, 0.0
        if pos is not None:
            # plain floats: the same subtraction as numpy's, without its per-call cost (50 Hz)
            tn, te, td = (float(v) for v in pos)
            if math.isfinite(tn) and math.isfinite(te) and math.isfinite(td):
                en, ee, ed = (float(v) for v in est.pos_ned)
                dn, de = tn - en, te - ee
                wp_dist = u16(math.hypot(dn, de))
                wp_bearing = round(math.degrees(math.atan2(de, dn))) % 360
                alt_err = -(td - ed)
        return M.MAVLink_nav_controller_output_message(
            r, p, round(y) % 360, wp_bearing, wp_dist, alt_err, 0.0, 0.0)

    def _msg_global_position_int(self) -> Any:
        est = self._est()
        if self._origin_set:
            lat, lon, alt = self.ned_to_global(est.pos_ned)
            rel = -(float(est.pos_ned[2]) - float(self._home_ned[2]))  # type: ignore[index]
        else:
            lat = lon = alt = rel = 0.0   # no position yet: ArduPilot sends stale zeros
        v = est.vel_ned
        hdg = round(math.degrees(float(est.rpy[2])) % 360 * 100) % 36000
        return M.MAVLink_global_position_int_message(
            self._boot_ms(), round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000), round(rel * 1000), i16(v[0] * 100), i16(v[1] * 100),
            i16(v[2] * 100), hdg)

    def _msg_local_position_ned(self) -> Any:
        if not self._origin_set:
            return None   # no EKF origin yet: not sent (as ArduPilot)
        est = self._est()
        p, v = est.pos_ned, est.vel_ned
        return M.MAVLink_local_position_ned_message(
            self._boot_ms(), float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]),
            float(v[2]))

    def _msg_battery_status(self) -> Any:
        est = self._est()
        cells = [65535] * 10
        cells[0] = u16(est.battery_v * 1000)
        remaining = round(100 * min(max(est.battery_remaining, 0.0), 1.0))
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
            i16(est.battery_a * 100), int(self._consumed_mah), int(est.energy_j / 100),
            remaining, 0, M.MAV_BATTERY_CHARGE_STATE_OK if "battery" not in self.failsafe
            else M.MAV_BATTERY_CHARGE_STATE_LOW, [0, 0, 0, 0], 0, 0)

    def _landed_state(self) -> int:
        if not self.armed or self.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        kind = self._nav.get("kind")
        if kind == "land" or (kind == "rtl" and self._nav.get("stage") == "land"):
            return M.MAV_LANDED_STATE_LANDING
        if self._nav.get("sub") == "takeoff" or kind == "takeoff":
            return M.MAV_LANDED_STATE_TAKEOFF
        return M.MAV_LANDED_STATE_IN_AIR

    def _msg_extended_sys_state(self) -> Any:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                    self._landed_state())

    def _msg_home_position(self) -> Any:
        if self._home_ned is None:
            return None
        lat, lon, alt = self.ned_to_global(self._home_ned)
        h = self._home_ned
        return M.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), float(h[0]),
            float(h[1]), float(h[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            int(self.time_boot_s * 1e6))

    def _msg_gps_global_origin(self) -> Any:
        if not self._origin_set:
            return None
        lat, lon, alt = self.world.origin
        return M.MAVLink_gps_global_origin_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            int(self.time_boot_s * 1e6))

    def _msg_ekf_status_report(self) -> Any:
        if self._ekf_ok():
            flags = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_VELOCITY_VERT
                     | M.EKF_POS_HORIZ_REL | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS
                     | M.EKF_PRED_POS_HORIZ_REL | M.EKF_PRED_POS_HORIZ_ABS)
            var = 0.05
        else:
            flags = M.EKF_ATTITUDE | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS | \
                M.EKF_CONST_POS_MODE
            var = 1.0
        return M.MAVLink_ekf_status_report_message(flags, var, var, var * 0.5, 0.02, 0.0, 0.0)

    def _msg_estimator_status(self) -> Any:
        # PX4 (streams/ESTIMATOR_STATUS.hpp): ratios = innovation / gate (dimensionless),
        # pos_horiz/vert_accuracy = the EKF's 1-sigma position accuracy (m); before an
        # absolute position the accuracy is unknown: NaN, not a number that looks like one
        g = self.world.sensors.gps()
        ok = self._ekf_ok() and g.h_acc_m is not None
        flags = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_VERT | M.ESTIMATOR_POS_VERT_ABS
        if ok:
            flags |= (M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_POS_HORIZ_REL
                      | M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_PRED_POS_HORIZ_REL
                      | M.ESTIMATOR_PRED_POS_HORIZ_ABS)
        h = float(g.h_acc_m) if ok else math.nan
        v = float(g.v_acc_m) if ok and g.v_acc_m is not None else math.nan
        return M.MAVLink_estimator_status_message(
            int(self.time_boot_s * 1e6), flags, 0.1, 0.1 if ok else 1.0, 0.1, 0.1, 0.0, 0.0,
            h, v)

    def _msg_servo_output_raw(self) -> Any:
        st = self._truth()
        curve = self.fw.thrust_curve()
        lo = round(curve.pwm_min)
        pwm = [lo] * 8
        # the motors' PWM through the firmware's thrust curve (ArduCopter: MOT_THST_EXPO,
        # MOT_SPIN_MIN/MAX), disarmed at MOT_PWM_MIN
        # on the channels the firmware's output parameters give each rotor
        motors = np.asarray(st.motors, dtype=float)
        out = curve.pwm(motors) if self.armed else np.full(motors.shape, float(lo))
        for ch, k in enumerate(self.fw.motor_channels()):
            if k is not None and k < out.size:
                pwm[ch] = round(float(out[k]))
        return M.MAVLink_servo_output_raw_message(
            int(self.time_boot_s * 1e6) & 0xFFFFFFFF, 0, *pwm)

    def _msg_vfr_hud(self) -> Any:
        est = self._est()
        v = est.vel_ned
        gs = float(math.hypot(v[0], v[1]))
        hdg = round(math.degrees(float(est.rpy[2]))) % 360
        thr = round(100 * float(np.mean(self._truth().motors))) if self.armed else 0
        alt = self.ned_to_global(est.pos_ned)[2] if self._origin_set else 0.0
        return M.MAVLink_vfr_hud_message(gs, gs, hdg, thr, alt, -float(v[2]))

    def _msg_autopilot_version(self) -> Any:
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION)
        extra, version = self.fw.version()
        caps |= extra
        return M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741,
            0x5053_494D_0000_0000 | self.sysid)

