"""Telemetry: the message intervals it asks for (and again after the link comes back), the SI
telemetry cache, mode / armed changes from the HEARTBEAT, STATUSTEXT reassembly, readiness."""

from __future__ import annotations

import asyncio
import inspect
import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from companion.link import (
    CommandError,
    LinkEvent,
    LinkState,
    Subscription,
    mavlink2,
)
from companion.vehicle.convert import MSG_IDS, mavlink_to_si
from companion.vehicle.errors import VehicleError, VehicleNotReady
from companion.vehicle.modes import Flavor, decode_mode
from companion.vehicle.plugin import Plugin
from companion.vehicle.records import Readiness, StateChange, StatusText

log = logging.getLogger("companion.vehicle")

__all__ = ["DEFAULT_RATES_HZ", "TelemetryPlugin"]

#: Message rates requested with SET_MESSAGE_INTERVAL (Hz).
DEFAULT_RATES_HZ: dict[str, float] = {
    "ATTITUDE": 50.0,  # pitch feeds the dynamic CoG law
    "LOCAL_POSITION_NED": 20.0,
    "GLOBAL_POSITION_INT": 5.0,
    "SYS_STATUS": 2.0,
    "BATTERY_STATUS": 1.0,
    "GPS_RAW_INT": 2.0,
    "EXTENDED_SYS_STATE": 2.0,
    "HOME_POSITION": 0.5,
    "EKF_STATUS_REPORT": 2.0,  # ArduPilot only (asked of ArduCopter only)
    "ESTIMATOR_STATUS": 2.0,  # PX4 only: pos_horiz_accuracy (m), the EKF's own 1-sigma
    "SERVO_OUTPUT_RAW": 10.0,  # motor outputs: the rotor imbalance the CoG law removes
    # the attitude controller's target, at the ATTITUDE rate so that pitch minus target pitch
    # pairs samples at most one period apart. ArduCopter: NAV_CONTROLLER_OUTPUT (nav_roll,
    # nav_pitch = AC_AttitudeControl's target, every Copter version); PX4: ATTITUDE_TARGET
    # (vehicle_attitude_setpoint; PX4 sends NAV_CONTROLLER_OUTPUT for fixed-wing only)
    "NAV_CONTROLLER_OUTPUT": 50.0,  # ArduPilot only
    "ATTITUDE_TARGET": 50.0,  # PX4 only
}
ARDUPILOT_ONLY = frozenset({"EKF_STATUS_REPORT", "NAV_CONTROLLER_OUTPUT"})
PX4_ONLY = frozenset({"ATTITUDE_TARGET", "ESTIMATOR_STATUS"})
TELEMETRY_TYPES = ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                    "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "SYS_STATUS", "BATTERY_STATUS",
                    "GPS_RAW_INT", "EKF_STATUS_REPORT", "EXTENDED_SYS_STATE", "STATUSTEXT",
                    "SERVO_OUTPUT_RAW", "NAV_CONTROLLER_OUTPUT", "ATTITUDE_TARGET",
                    "ESTIMATOR_STATUS", "DISTANCE_SENSOR")
# ATTITUDE_TARGET.type_mask bit 7: the quaternion is not valid (rate/thrust-only target)
ATT_TARGET_ATTITUDE_IGNORE = 128

# telemetry messages kept as they come: message type -> Telemetry field (SI record)
RECORD_FIELD = {
    "ATTITUDE": "attitude",
    "LOCAL_POSITION_NED": "local_position",
    "GLOBAL_POSITION_INT": "global_position",
    "HOME_POSITION": "home",
    "GPS_GLOBAL_ORIGIN": "origin",
    "BATTERY_STATUS": "battery",
    "GPS_RAW_INT": "gps",
    "EKF_STATUS_REPORT": "ekf",
    "NAV_CONTROLLER_OUTPUT": "attitude_target",
    "ESTIMATOR_STATUS": "estimator",
}


class TelemetryPlugin(Plugin):
    """Telemetry of the vehicle (MAVSDK's telemetry plugin)."""

    async def request_message_intervals(self, timeout: float = 1.0) -> dict[str, str]:
        """SET_MESSAGE_INTERVAL for each message of ``rates_hz`` (rate 0 = skipped).

        Returns (and keeps in ``interval_results``) message -> "ok" or the error; a refused
        interval is reported, never fatal (the autopilot may still stream it by its own
        stream-rate parameters).
        """
        self.ap.interval_rounds += 1
        for name, hz in self.ap.rates_hz.items():
            if hz <= 0 or (name in ARDUPILOT_ONLY and self.ap.flavor is not Flavor.ARDUCOPTER) \
                    or (name in PX4_ONLY and self.ap.flavor is not Flavor.PX4):
                continue
            interval_us = round(1e6 / hz)
            try:
                await self.ap.link.command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                             [MSG_IDS[name], interval_us, 0, 0, 0, 0, 0],
                                             timeout=timeout)
                self.ap.interval_results[name] = "ok"
            except CommandError as exc:
                self.ap.interval_results[name] = str(exc)
                log.warning("SET_MESSAGE_INTERVAL %s refused: %s", name, exc)
        return dict(self.ap.interval_results)

    async def _request_once(self, name: str, timeout: float = 1.0) -> bool:
        try:
            await self.ap.link.command_long(mavlink2.MAV_CMD_REQUEST_MESSAGE, [MSG_IDS[name]],
                                         timeout=timeout, retries=1)
            return True
        except CommandError as exc:
            log.info("REQUEST_MESSAGE %s: %s", name, exc)
            return False

    def _on_link_change(self, ev: LinkEvent) -> Any:
        if ev.state is LinkState.REGAINED and not self.ap._closed:
            # an autopilot that rebooted forgot our intervals: ask again
            return self._rerequest()
        return None

    async def _rerequest(self) -> None:
        await self.request_message_intervals()
        await self._request_once("HOME_POSITION")

    async def _telemetry_loop(self) -> None:
        assert self.ap._sub is not None
        async for m in self.ap._sub:
            try:
                self._update(m)
            except Exception:  # a malformed field must not stop telemetry
                self.ap.link.stats.handler_errors += 1
                log.exception("telemetry update from %s", m.get_type())

    def _update(self, m: Any) -> None:
        t = asyncio.get_running_loop().time()
        mtype = m.get_type()
        tm = self.ap.telemetry
        if mtype == "HEARTBEAT":
            self._on_heartbeat(m)
        elif mtype == "STATUSTEXT":
            self._on_statustext(m, t)
        elif mtype in RECORD_FIELD:
            setattr(tm, RECORD_FIELD[mtype], mavlink_to_si(m, t))
        elif mtype == "DISTANCE_SENSOR":
            # the autopilot's own rangefinder (issue 17): handed as it comes to whoever reads
            # it (hardware.pi.rangefinder.AutopilotRangefinder.update picks its sensor)
            for listener in self.ap.distance_listeners:
                listener(m)
        elif mtype == "SYS_STATUS":
            tm.sensors_health = int(m.onboard_control_sensors_health)
            if tm.battery is None or tm.battery.source != "BATTERY_STATUS":
                tm.battery = mavlink_to_si(m, t)
        elif mtype == "EXTENDED_SYS_STATE":
            tm.landed_state = int(m.landed_state)
        elif mtype == "SERVO_OUTPUT_RAW":
            tm.servo_pwm_us, tm.servo_t = mavlink_to_si(m, t), t
        elif mtype == "ATTITUDE_TARGET":
            if not int(m.type_mask) & ATT_TARGET_ATTITUDE_IGNORE:
                tm.attitude_target = mavlink_to_si(m, t)

    def _on_heartbeat(self, m: Any) -> None:
        if m.get_srcComponent() != self.ap.link.target_component:
            return
        t = asyncio.get_running_loop().time()
        if self.ap.flavor is None:
            if m.autopilot == mavlink2.MAV_AUTOPILOT_PX4:
                self.ap.flavor = Flavor.PX4
            elif m.autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
                self.ap.flavor = Flavor.ARDUCOPTER
            else:
                log.warning("autopilot type %d unknown; assuming ArduCopter", m.autopilot)
                self.ap.flavor = Flavor.ARDUCOPTER
        mode = decode_mode(self.ap.flavor, int(m.base_mode), int(m.custom_mode))
        armed = bool(m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        before_mode, before_armed = self.ap.mode, self.ap.armed
        self.ap.mode, self.ap.armed, self.ap.custom_mode = mode, armed, int(m.custom_mode)
        self.ap.heartbeat_t = t
        first = not self.ap._first_hb.is_set()
        self.ap._first_hb.set()
        if first or (mode == before_mode and armed == before_armed):
            return
        ev = StateChange(t, before_mode, mode, before_armed, armed, self.ap.in_control,
                         requested=(mode in self.ap._requested or mode == before_mode))
        log.info("vehicle %s%s -> %s%s", before_mode, " armed" if before_armed else "",
                 mode, " armed" if armed else "")
        for s in list(self.ap._state_subs):
            s._push(ev)
        for cb in list(self.ap._state_callbacks):
            try:
                r = cb(ev)
                if inspect.isawaitable(r):
                    self.ap.link._spawn(r)
            except Exception:
                self.ap.link.stats.handler_errors += 1
                log.exception("state callback raised")

    def _on_statustext(self, m: Any, t: float) -> None:
        text = m.text if isinstance(m.text, str) else bytes(m.text).decode("ascii", "replace")
        text = text.split("\x00", 1)[0]
        mid = int(getattr(m, "id", 0) or 0)
        if mid == 0:
            self.ap.statustexts.append(StatusText(t, int(m.severity), text))
            return
        # chunked (MAVLink 2 id/chunk_seq): a chunk shorter than 50 chars ends the text
        parts = self.ap._chunks.setdefault(mid, [])
        parts.append(text)
        if len(text) < 50 or len(parts) > 20:
            self.ap.statustexts.append(StatusText(t, int(m.severity), "".join(parts)))
            del self.ap._chunks[mid]

    def subscribe_state(self, maxsize: int = 32) -> Subscription:
        """A queue of :class:`StateChange` (mode / armed), delivered within one heartbeat."""
        sub = Subscription(self.ap.link, None, None, maxsize)
        self.ap._state_subs.append(sub)
        return sub

    def on_state_change(self, callback: Callable[[StateChange], Any]) -> None:
        """Call ``callback(change)`` (sync or async) on every mode / armed change."""
        self.ap._state_callbacks.append(callback)

    def position_ned(self) -> np.ndarray:
        """Latest local NED position (m); raises if none received yet."""
        lp = self.ap.telemetry.local_position
        if lp is None:
            raise VehicleError("no LOCAL_POSITION_NED received yet")
        return lp.pos_ned.copy()

    def attitude_target(self, max_age_s: float | None = None
                        ) -> tuple[float, float, float] | None:
        """The autopilot's latest attitude target (roll rad, pitch rad, reception loop time s),
        ZYX Euler of body FRD in NED, or None if none arrived within ``max_age_s`` (default:
        three periods of the requested rate, at least 0.2 s): a stale target is no reference
        for a pitch error."""
        at = self.ap.telemetry.attitude_target
        if at is None:
            return None
        if max_age_s is None:
            name = "ATTITUDE_TARGET" if self.ap.flavor is Flavor.PX4 else "NAV_CONTROLLER_OUTPUT"
            hz = self.ap.rates_hz.get(name, 0.0)
            max_age_s = max(0.2, 3.0 / hz) if hz > 0 else 1.0
        if asyncio.get_running_loop().time() - at.t > max_age_s:
            return None
        return at.roll, at.pitch, at.t

    def yaw(self) -> float:
        """Latest yaw (rad, from north, clockwise)."""
        att = self.ap.telemetry.attitude
        if att is None:
            raise VehicleError("no ATTITUDE received yet")
        return att.yaw

    def readiness(self) -> Readiness:
        """Current readiness checks: link, attitude, position, GPS 3D fix, EKF absolute
        position (ArduCopter; PX4: global position valid), home known."""
        tm = self.ap.telemetry
        checks = {
            "link": self.ap.link.is_connected,
            "attitude": tm.attitude is not None,
            "local_position": tm.local_position is not None,
            "global_position": tm.global_position is not None,
            "gps_3d_fix": tm.gps is not None and tm.gps.fix_type >= 3,
            "home": tm.home is not None,
        }
        if self.ap.flavor is Flavor.ARDUCOPTER:
            checks["ekf_position"] = tm.ekf is not None and tm.ekf.pos_horiz_abs
        return Readiness(asyncio.get_running_loop().time(), checks)

    async def wait_ready(self, timeout: float, poll_s: float = 0.25) -> Readiness:
        """Wait (at most ``timeout`` s) until every readiness check passes; re-asks for home.

        Raises :class:`VehicleNotReady` naming the unmet checks.
        """
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        next_home = loop.time()
        while True:
            r = self.readiness()
            if r.ok:
                return r
            if loop.time() >= deadline:
                raise VehicleNotReady(r.missing, timeout)
            if not r.checks["home"] and loop.time() >= next_home and self.ap.link.is_connected:
                next_home = loop.time() + 2.0
                await self._request_once("HOME_POSITION", timeout=min(1.0, poll_s * 4))
            await asyncio.sleep(min(poll_s, max(0.0, deadline - loop.time())))
