"""A simulated autopilot that speaks MAVLink 2 like ArduCopter 4.x (or PX4) to unmodified clients.

:class:`SimAutopilot` owns the flight-mode logic (arming and its pre-arm checks, takeoff, guided
set-points, landing, RTL, failsafes) and the MAVLink protocol side (heartbeat, commands and their
COMMAND_ACKs, message intervals, the parameter and mission protocols, telemetry). It touches the
plant only through the contracts of :mod:`sim_bridge.contracts`: ``world.vehicle``
(:class:`VehicleModel`: ``set_armed``, ``set_target``, ``state``) and ``world.sensors``
(:class:`SensorSuite`: the EKF estimate, GPS, EKF readiness). Faults the autopilot itself carries
out (link loss, a pilot's mode change) are read from ``world.faults``.

The package: :mod:`.core` (this class: channels, dispatch, the run loops, reboot),
:mod:`.modes` (mode logic, arming, failsafes), :mod:`.commands` (COMMAND_LONG / COMMAND_INT),
:mod:`.setpoints` (SET_POSITION_TARGET_*), :mod:`.microservices` (parameter and mission
protocols, TIMESYNC, PING), :mod:`.telemetry` (message builders and stream requests),
:mod:`.protocol` (channels, counters, mask bits). Where ArduCopter and PX4 differ the code asks
its flavour object (:mod:`.flavour`; :mod:`.arducopter`, :mod:`.px4`), never a flag.

Transport is not its business: :mod:`sim_bridge.server` creates one :class:`Channel` per client
(UDP peer or TCP connection), feeds it received bytes with :meth:`SimAutopilot.feed` and the
autopilot writes replies and streams through the channel. Every channel has its own parser,
sequence numbers and message intervals, as every serial port / UDP link of ArduPilot has.

Semantics follow ArduPilot's GCS_MAVLINK / ArduCopter mode code and PX4's commander/navigator
where a client can see them:

- HEARTBEAT at 1 Hz from component 1: MAV_TYPE_HEXAROTOR, MAV_AUTOPILOT_ARDUPILOTMEGA (or PX4),
  base_mode as Copter computes it, custom_mode = the Copter mode number (PX4: main << 16 |
  sub << 24), system_status STANDBY on the ground, ACTIVE flying, CRITICAL in failsafe.
- Nothing else is streamed until asked for (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM, or the
  SRn_* stream-rate parameters, all zero by default as on a companion port).
- Every COMMAND_LONG / COMMAND_INT addressed to this system (target 0 or ours) gets exactly one
  COMMAND_ACK at once, from (sysid, 1), with target = the sender; unknown commands are
  MAV_RESULT_UNSUPPORTED. Parameters that may be NaN are tested before any int() conversion.
- Malformed frames, unknown message ids and handler errors are counted in :attr:`stats`, never
  raised.

Units: SI inside; MAVLink's wire units (1e7 deg, mm, cm/s, cdeg) only in the message builders.
Local frame: NED (m) about the EKF origin ``world.origin`` (lat deg, lon deg, alt m AMSL).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pymap3d

from mission.geodesy import ned_to_geodetic_point
from sim_bridge.autopilot.arducopter import ArduCopter
from sim_bridge.autopilot.commands import Commands
from sim_bridge.autopilot.flavour import Flavour
from sim_bridge.autopilot.microservices import Microservices
from sim_bridge.autopilot.modes import ModeLogic
from sim_bridge.autopilot.protocol import (
    STREAM_GROUPS,
    STREAM_PARAM,
    Channel,
    Cmd,
    LinkStats,
    M,
    finite,
)
from sim_bridge.autopilot.px4 import PX4
from sim_bridge.autopilot.setpoints import Setpoints
from sim_bridge.autopilot.telemetry import Telemetry
from sim_bridge.contracts import PositionTarget, VehicleState

__all__ = ["FLAVOURS", "SimAutopilot"]

log = logging.getLogger("sim_bridge.autopilot")

#: flavour name -> its strategy class; a new firmware is one module and one line here
FLAVOURS: dict[str, type[Flavour]] = {"arducopter": ArduCopter, "px4": PX4}



def _noop() -> None:
    pass


def _wake(fut: asyncio.Future[bool], value: bool) -> None:
    if not fut.done():
        fut.set_result(value)


class _Wakeup:
    """What the telemetry loop waits on: an :class:`asyncio.Event` (``set`` / ``clear`` /
    ``is_set``, set when a message interval changes) whose wait has a deadline.

    ``await asyncio.wait_for(event.wait(), timeout)`` costs a Task and its cancellation per wait
    (26k per flight); this costs one future and a timer. It resumes the waiter on the same
    event-loop iteration as wait_for does (after the timer: 4 iterations, after ``set``: 3) and
    keeps a callback where wait_for's inner Task would start, so that a lockstep run interleaves
    the other tasks with the telemetry exactly as before (tests/sim_bridge/test_sim_reference.py
    pins the flight bit for bit at its rounding)."""

    def __init__(self) -> None:
        self._value = False
        self._fut: asyncio.Future[bool] | None = None

    def set(self) -> None:
        self._value = True
        if self._fut is not None:
            _wake(self._fut, True)

    def clear(self) -> None:
        self._value = False

    def is_set(self) -> bool:
        return self._value

    async def wait_for(self, loop: asyncio.AbstractEventLoop, timeout: float) -> bool:
        """Wait until :meth:`set` or ``timeout`` (s, loop time) passes; True if set."""
        loop.call_soon(_noop)
        if timeout <= 0 or self._value:
            for _ in range(3):
                await asyncio.sleep(0)
            return self._value
        fut: asyncio.Future[bool] = loop.create_future()
        self._fut = fut
        timer = loop.call_later(timeout, _wake, fut, False)
        try:
            woke = await fut
        finally:
            timer.cancel()
            self._fut = None
        for _ in range(2 if woke else 3):
            await asyncio.sleep(0)
        return woke

class SimAutopilot(ModeLogic, Commands, Setpoints, Microservices, Telemetry):
    """ArduCopter 4.x (``flavor="arducopter"``) or PX4 (``"px4"``) emulation over MAVLink 2.

    ``world``: an object with ``vehicle`` (VehicleModel), ``sensors`` (SensorSuite), ``origin``
    (lat deg, lon deg, alt m AMSL of the local NED origin), optionally ``faults`` (the fault
    injector) and ``airframe``. ``params``: initial overrides {name: value} of the flavour's
    parameter table. ``sysid``: this system's MAVLink id (component is always 1).
    """

    CONTROL_HZ = 50.0

    @staticmethod
    def _pitch_roll_ratio(world: Any) -> float:
        """The pitch/roll rate-gain ratio an ArduCopter would need to fly as our controller
        does: it is tuned on the vehicle's nominal inertia in both axes (``_J_ctrl``)."""
        from mission.motors import roll_pitch_authority

        J = getattr(getattr(world, "vehicle", None), "_J_ctrl", None)
        if J is None:
            return 1.0
        a_roll, a_pitch = roll_pitch_authority()
        return float(J[1] / J[0] * a_roll / a_pitch)

    def __init__(self, world: Any, flavor: str = "arducopter", *, sysid: int = 1,
                 params: dict[str, float] | None = None,
                 signing_key: bytes | None = None) -> None:
        if flavor not in FLAVOURS:
            raise ValueError(f"flavor must be 'arducopter' or 'px4', got {flavor!r}")
        self.world = world
        self.flavor = flavor
        #: the firmware's behaviour where ArduCopter and PX4 differ (strategy object)
        self.fw: Flavour = FLAVOURS[flavor](self)
        self.sysid = int(sysid)
        self.compid = M.MAV_COMP_ID_AUTOPILOT1
        af = getattr(world, "airframe", None)
        cells = int(getattr(getattr(af, "battery", None), "cells", 4) or 4)
        cap = float(getattr(getattr(af, "battery", None), "capacity_mah", 5000.0) or 5000.0)
        self._batt_r = cells * float(getattr(getattr(af, "battery", None),
                                             "internal_resistance_ohm", 0.0) or 0.0)
        self.params = self.fw.params(battery_cells=cells, capacity_mah=cap, sysid=self.sysid,
                                     pitch_roll_ratio=self._pitch_roll_ratio(world))
        for k, v in (params or {}).items():
            if not self.params.set(k, float(v)):
                raise ValueError(f"unknown parameter {k!r} for flavor {flavor}")
        self.modes = self.fw.modes
        self.stats = LinkStats()
        self.channels: list[Channel] = []
        # MAVLink 2 signing as ArduPilot's GCS_Signing.cpp: one key for every link, signed
        # output, unsigned input refused but RADIO_STATUS and RADIO (radios cannot sign), and
        # one replay table (per link id, system, component) shared by all links
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
        self.signing_key = signing_key
        self._signing_streams: dict[Any, int] = {}
        self.statustexts: list[tuple[float, int, str]] = []   # (t, severity, text) sent
        self._group_of = {m: g for g, ms in STREAM_GROUPS.items() for m in ms}
        self._builders: dict[int, Callable[[], Any]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._msg_heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._msg_sys_status,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self._msg_gps_raw_int,
            M.MAVLINK_MSG_ID_ATTITUDE: self._msg_attitude,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._msg_global_position_int,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._msg_local_position_ned,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self._msg_battery_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._msg_extended_sys_state,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._msg_home_position,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self._msg_gps_global_origin,
            M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self._msg_ekf_status_report,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._msg_servo_output_raw,
            M.MAVLINK_MSG_ID_VFR_HUD: self._msg_vfr_hud,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._msg_autopilot_version,
            # the attitude controller's target: both firmwares send ATTITUDE_TARGET on request;
            # ArduCopter also NAV_CONTROLLER_OUTPUT (nav_roll/nav_pitch = the same target),
            # PX4 only for fixed-wing (position_controller_status), so not for this hexacopter
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._msg_attitude_target,
        }
        self._builders.update(self.fw.extra_builders())
        # vehicle-side state
        self.mode = self.fw.boot_mode
        self.armed = False
        self._auto_armed = False          # Copter: takeoff accepted since arming
        self._t0: float | None = None
        self._now = 0.0
        self._home_ned: np.ndarray | None = None
        self._origin_set = False
        self._nav: dict[str, Any] = {"kind": "hold"}
        self._applied_target: Any = "unset"
        self._landed_since: float | None = None
        self._armed_at = 0.0
        self._was_airborne = False
        self._last_guided_cmd_t = 0.0
        self._speed_xy: float | None = None      # DO_CHANGE_SPEED overrides (m/s)
        self._speed_z: dict[bool, float] = {}    # climb (True) / descent (False)
        self._last_setpoint_t = -1e9             # PX4 offboard stream
        self._offboard_target: PositionTarget | None = None
        self._gcs_last_hb: float | None = None
        self.failsafe: set[str] = set()
        self._batt_low_since: float | None = None
        self._consumed_mah = 0.0
        self._link_down = False
        self._booting_until = -math.inf   # reboot: silent until then (s, loop time)
        self._ekf_ready_at = -math.inf    # reboot: the EKF has no position before then
        self._tasks: list[asyncio.Task[Any]] = []
        self._bg: set[asyncio.Task[Any]] = set()
        self._interval_changed = _Wakeup()
        self._handler_table = self._handlers()
        self._cmd_table = self._command_table()

    # ------------------------------------------------------------------ channels and input
    def add_channel(self, send_bytes: Callable[[bytes], None], *, name: str,
                    datagram: bool) -> Channel:
        """Create a link to one client (called by the server). Returns the channel to feed."""
        ch = Channel(name, send_bytes, sysid=self.sysid, compid=self.compid, datagram=datagram,
                     index=len(self.channels))
        self._stream_rates_from_params(ch)
        if self.signing_key is not None:
            _sign_channel(ch, self.signing_key, self._signing_streams)
        self.channels.append(ch)
        self._interval_changed.set()
        return ch

    def _stream_rates_from_params(self, ch: Channel) -> None:
        # ArduPilot: link n streams the legacy groups at its SRn_* rates from the start
        if not self.fw.stream_rate_params:
            return
        for g, suffix in STREAM_PARAM.items():
            hz = self.params.get(f"SR{ch.index % 3}_{suffix}", 0.0) or 0.0
            if hz > 0:
                ch.group_rates[g] = hz

    def remove_channel(self, ch: Channel) -> None:
        """Forget a link (TCP connection closed)."""
        ch.closed = True
        if ch in self.channels:
            self.channels.remove(ch)

    def feed(self, ch: Channel, data: bytes) -> None:
        """Bytes received on ``ch``: parse, dispatch, count. Never raises."""
        try:
            msgs = ch.mav.parse_buffer(data) or []
        except Exception:  # pymavlink should not raise with robust_parsing; never trust it
            self.stats.malformed += 1
            ch.reset_parser()
            msgs = []
        if ch.datagram and ch.mav.buf_len() > 0:
            self.stats.truncated += 1
            ch.reset_parser()
        if self._link_down:
            # injected link loss: the radio hears nothing (counted, never acted on)
            self.stats.dropped_rx += len(msgs)
            return
        for msg in msgs:
            self._dispatch(ch, msg)

    def _dispatch(self, ch: Channel, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")).lower():
                self.stats.rejected_unsigned += 1   # unsigned, wrongly signed or a replay
            else:
                self.stats.malformed += 1
            return
        if mtype.startswith("UNKNOWN_"):
            self.stats.unknown += 1
            return
        self.stats.packets += 1
        self.stats.by_type[mtype] = self.stats.by_type.get(mtype, 0) + 1
        handler = self._handler_table.get(mtype)
        if handler is None:
            self.stats.unhandled += 1
            return
        # addressed messages: only those for us (target 0 = broadcast)
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        if mtype != "PING" and ts is not None and ts not in (0, self.sysid):
            self.stats.not_for_us += 1
            return
        if mtype != "PING" and tc is not None and tc not in (0, self.compid):
            self.stats.not_for_us += 1
            return
        try:
            handler(ch, msg)
        except Exception:
            self.stats.handler_errors += 1
            log.exception("handler for %s failed", mtype)

    def _handlers(self) -> dict[str, Callable[[Channel, Any], None]]:
        return {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_sp_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_sp_global,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_REQUEST_INT": self._on_mission_request,
            "MISSION_REQUEST": self._on_mission_request,
            "MISSION_CLEAR_ALL": self._on_mission_clear_all,
            "MISSION_COUNT": self._on_mission_count,
            "MISSION_ACK": lambda ch, m: None,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
        }

    # ------------------------------------------------------------------ output
    def _send(self, ch: Channel, msg: Any) -> None:
        if msg is None:
            return
        if self._link_down:
            self.stats.dropped_tx += 1
            return
        try:
            ch.mav.send(msg)
        except Exception:
            self.stats.handler_errors += 1
            log.exception("sending %s failed", msg.get_type())

    def _broadcast(self, msg: Any) -> None:
        for ch in list(self.channels):
            self._send(ch, msg)

    def statustext(self, severity: int, text: str) -> None:
        """Send STATUSTEXT to every link (and keep it in :attr:`statustexts`)."""
        self.statustexts.append((self._now, severity, text))
        log.info("STATUSTEXT %d: %s", severity, text)
        self._broadcast(M.MAVLink_statustext_message(severity, text[:50].encode()))

    # ------------------------------------------------------------------ time and state
    @property
    def time_boot_s(self) -> float:
        """Seconds since the autopilot started (its boot clock)."""
        return self._now - (self._t0 if self._t0 is not None else self._now)

    def _est(self) -> VehicleState:
        return self.world.sensors.estimated_state()

    def _truth(self) -> VehicleState:
        return self.world.vehicle.state

    @property
    def landed(self) -> bool:
        """The land detector's verdict (ArduCopter ap.land_complete)."""
        return bool(self._truth().landed)

    def _ekf_ok(self) -> bool:
        if self._now < self._ekf_ready_at:
            return False   # rebooted: the EKF is initialising again
        try:
            ok = bool(self.world.sensors.ekf_position_ok())
        except Exception:
            return False
        if ok and not self._origin_set:
            # the EKF origin (and home) is set the moment the EKF has a position, so no
            # client can see "position ok" before GPS_GLOBAL_ORIGIN / HOME_POSITION exist
            self._origin_set = True
            self._set_home(self._est().pos_ned)
        return ok

    def ned_to_global(self, ned: np.ndarray) -> tuple[float, float, float]:
        """Local NED (m) about the EKF origin -> (lat deg, lon deg, alt m AMSL)."""
        lat0, lon0, h0 = self.world.origin
        return ned_to_geodetic_point(float(ned[0]), float(ned[1]), float(ned[2]),
                                     (lat0, lon0, h0))

    def global_to_ned(self, lat: float, lon: float, alt_amsl: float) -> np.ndarray:
        """(lat deg, lon deg, alt m AMSL) -> local NED (m) about the EKF origin."""
        lat0, lon0, h0 = self.world.origin
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt_amsl, lat0, lon0, h0)
        return np.array([float(n), float(e), float(d)])

    @property
    def home_ned(self) -> np.ndarray | None:
        """Home in local NED (m), None until the EKF has an origin."""
        return None if self._home_ned is None else self._home_ned.copy()

    def _home_amsl(self) -> float:
        h = self._home_ned if self._home_ned is not None else np.zeros(3)
        return float(self.world.origin[2] - h[2])

    def custom_mode(self) -> int:
        """custom_mode word of the current mode for HEARTBEAT."""
        return self.fw.custom_mode(self.mode)

    def base_mode(self) -> int:
        """HEARTBEAT base_mode flags as the real firmware computes them."""
        return self.fw.base_mode()

    def system_status(self) -> int:
        """MAV_STATE. ArduCopter: CRITICAL while any failsafe is on, STANDBY while landed
        (armed or not), else ACTIVE. PX4: CRITICAL in failsafe when armed, ACTIVE when armed,
        STANDBY disarmed."""
        return self.fw.system_status()

    @property
    def px4(self) -> bool:
        """The flavour is PX4 (for callers that report it; the code asks :attr:`fw`)."""
        return self.fw.name == "px4"

    # ------------------------------------------------------------------ running
    async def run(self) -> None:
        """Run heartbeat, telemetry and the mode logic on the current loop until cancelled."""
        loop = asyncio.get_running_loop()
        self._t0 = loop.time()
        self._now = self._t0
        self._interval_changed = _Wakeup()
        tasks = [asyncio.create_task(self._heartbeat_loop(), name="ap-heartbeat"),
                 asyncio.create_task(self._telemetry_loop(), name="ap-telemetry"),
                 asyncio.create_task(self._control_loop(), name="ap-control")]
        self._tasks = tasks
        try:
            await asyncio.gather(*tasks)
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _heartbeat_loop(self) -> None:
        while True:
            self._now = asyncio.get_running_loop().time()
            try:
                self._broadcast(self._msg_heartbeat())
            except Exception:
                self.stats.handler_errors += 1
                log.exception("heartbeat failed")
            await asyncio.sleep(1.0)

    async def _control_loop(self) -> None:
        loop = asyncio.get_running_loop()
        dt = 1.0 / self.CONTROL_HZ
        last = loop.time()
        while True:
            await asyncio.sleep(dt)
            now = loop.time()
            self._now = now
            try:
                self.update(now, now - last)
            except Exception:
                self.stats.handler_errors += 1
                log.exception("autopilot update failed")
            last = now

    async def _telemetry_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            now = loop.time()
            self._now = now
            soonest = now + 0.5
            group_of = self._group_of
            for ch in list(self.channels):
                # Channel.period inlined (15 messages x 60 wake-ups a second)
                disabled, intervals, group_rates = ch.disabled, ch.intervals, ch.group_rates
                next_due = ch.next_due
                for msgid, builder in self._builders.items():
                    if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
                        continue
                    if msgid in disabled:
                        period = None
                    elif msgid in intervals:
                        period = intervals[msgid]
                    else:
                        period = None
                        g = group_of.get(msgid)
                        if g is not None:
                            hz = group_rates.get(g, 0.0)
                            if hz > 0:
                                period = 1.0 / hz
                    if period is None:
                        next_due.pop(msgid, None)
                        continue
                    due = next_due.get(msgid)
                    if due is None:
                        due = now
                    if due <= now + 1e-9:
                        try:
                            msg = builder()
                        except Exception:   # a broken plant value must not stop telemetry
                            self.stats.handler_errors += 1
                            log.exception("building message %d failed", msgid)
                            msg = None
                        self._send(ch, msg)
                        due = due + period if due + period > now else now + period
                        next_due[msgid] = due
                    else:
                        next_due[msgid] = due
                    soonest = min(soonest, due)
            self._interval_changed.clear()
            await self._interval_changed.wait_for(loop, max(soonest - loop.time(), 0.0))

    # ------------------------------------------------------------------ mode logic

    """Silence from a reboot to the first HEARTBEAT of the new boot (s): a Pixhawk-class board
    takes a few seconds; longer than a companion's usual 3 s link timeout, so the client sees
    the link drop and come back."""

    @property
    def rebooting(self) -> bool:
        """True while the autopilot is rebooting (silent on every link)."""
        return self._now < self._booting_until

    def _reboot_refusal(self) -> str | None:
        if self.armed:
            return "armed"
        if not self.landed:
            return "in the air"
        return None

    def reboot(self) -> None:
        """Reboot the autopilot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN param1 = 1, or a power
        cycle): only disarmed on the ground, else RuntimeError naming why.

        What lives in RAM starts over, as on ArduCopter / PX4: silent on every link for
        :attr:`REBOOT_S`; the boot clock from zero; the boot mode, disarmed; every latched
        failsafe cleared and the consumed charge back to 0 mAh; the EKF initialising again (no
        position, so no origin or home and no position modes, for ``world.sensors.ekf_delay_s``
        after the boot; home is set again where the EKF first has a position); every link's
        message intervals forgotten (back to the SRn_* stream rates: a client must ask for its
        telemetry again) and its sequence numbers from 0; set-point, speed and GCS-heartbeat
        state gone. Parameters are kept (they live in EEPROM). The local frame stays about
        ``world.origin`` (a real EKF takes its new origin at its first position after boot).
        """
        why = self._reboot_refusal()
        if why is not None:
            raise RuntimeError(f"reboot refused: the vehicle is {why}")
        try:
            now = asyncio.get_running_loop().time()
        except RuntimeError:   # called outside the loop (synchronous tests)
            now = self._now
        self._now = now
        self._booting_until = now + self.REBOOT_S
        ekf_delay = float(getattr(getattr(self.world, "sensors", None), "ekf_delay_s", 3.0))
        self._ekf_ready_at = self._booting_until + ekf_delay
        self._t0 = now
        self._link_down = True
        self.mode = self.fw.boot_mode
        self._auto_armed = False
        self._home_ned = None
        self._origin_set = False
        self._nav = {"kind": "hold"}
        self._applied_target = "unset"
        self.world.vehicle.set_target(None)
        self._landed_since = None
        self._was_airborne = False
        self._last_guided_cmd_t = 0.0
        self._speed_xy = None
        self._speed_z = {}
        self._last_setpoint_t = -1e9
        self._offboard_target = None
        self._gcs_last_hb = None
        self.failsafe.clear()
        self._batt_low_since = None
        self._consumed_mah = 0.0
        for ch in self.channels:
            ch.intervals.clear()
            ch.disabled.clear()
            ch.group_rates.clear()
            ch.next_due.clear()
            ch.mav.seq = 0
            ch.reset_parser()
            self._stream_rates_from_params(ch)
        self._interval_changed.set()
        log.info("rebooting: silent for %.1f s, EKF position from t=%.1f", self.REBOOT_S,
                 self._ekf_ready_at)

    def swap_battery(self, soc: float = 1.0) -> None:
        """A battery change between sorties: disarmed on the ground only (RuntimeError
        otherwise, nothing changed); the pack full again (``world.swap_battery``) and the
        autopilot, which the pack powers, rebooted (:meth:`reboot`: the latched battery
        failsafe and the consumed charge cleared, the EKF and the links starting over)."""
        why = self._reboot_refusal()
        if why is not None:
            raise RuntimeError(f"battery swap refused: the vehicle is {why}")
        self.world.swap_battery(soc)
        self.reboot()

    def _cmd_reboot(self, ch: Channel, c: Cmd) -> Any:
        # GCS_MAVLINK::handle_preflight_reboot: param1 1 = reboot (3 = into the bootloader,
        # not simulated); refused while armed (ArduPilot FAILED, PX4 DENIED); the ACK goes out
        # before the reboot
        if not finite(c.p[0]) or c.p[0] != 1.0:
            return M.MAV_RESULT_UNSUPPORTED
        why = self._reboot_refusal()
        if why is not None:
            self.statustext(M.MAV_SEVERITY_WARNING, f"Reboot refused: {why}")
            return self.fw.refused
        return M.MAV_RESULT_ACCEPTED, self.reboot


_UNSIGNED_OK = frozenset({M.MAVLINK_MSG_ID_RADIO_STATUS, M.MAVLINK_MSG_ID_RADIO})


def _sign_channel(ch: Channel, key: bytes, streams: dict[Any, int]) -> None:
    """Sign ``ch`` as ArduPilot does (GCS_Signing.cpp): sign outgoing with link id = the
    channel index, accept unsigned only RADIO_STATUS and RADIO, replay table ``streams`` shared
    by every channel. The timestamp starts at wall time (MAVLink: 10 µs units since 2015)."""
    import time as _time

    sg = ch.mav.signing
    sg.secret_key = key
    sg.link_id = ch.index % 256
    sg.sign_outgoing = True
    sg.timestamp = int((_time.time() - 1420070400) * 1e5)
    sg.stream_timestamps = streams
    sg.allow_unsigned_callback = lambda _mav, msg_id: msg_id in _UNSIGNED_OK
