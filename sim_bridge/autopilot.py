"""A simulated autopilot that speaks MAVLink 2 like ArduCopter 4.x (or PX4) to unmodified clients.

:class:`SimAutopilot` owns the flight-mode logic (arming and its pre-arm checks, takeoff, guided
set-points, landing, RTL, failsafes) and the MAVLink protocol side (heartbeat, commands and their
COMMAND_ACKs, message intervals, the parameter and mission protocols, telemetry). It touches the
plant only through the contracts of :mod:`sim_bridge.contracts`: ``world.vehicle``
(:class:`VehicleModel`: ``set_armed``, ``set_target``, ``state``) and ``world.sensors``
(:class:`SensorSuite`: the EKF estimate, GPS, EKF readiness). Faults the autopilot itself carries
out (link loss, a pilot's mode change) are read from ``world.faults``.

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
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.contracts import PositionTarget, VehicleState
from sim_bridge.params import ParamStore, arducopter_params, px4_params

__all__ = [
    "ARDUCOPTER_MODES",
    "PX4_MODES",
    "Channel",
    "LinkStats",
    "SimAutopilot",
    "euler_to_quaternion",
    "px4_custom_mode",
]

log = logging.getLogger(__name__)

M = mavlink  # short alias for the enums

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


# type_mask bits of SET_POSITION_TARGET_* (POSITION_TARGET_TYPEMASK)
_POS_IGNORE = 0b111
_VEL_IGNORE = 0b111000
_ACC_IGNORE = 0b111000000
_FORCE_SET = 1 << 9
_YAW_IGNORE = 1 << 10
_YAW_RATE_IGNORE = 1 << 11

_MAGIC_FORCE_ARM = 2989.0
_MAGIC_FORCE_DISARM = 21196.0

# legacy REQUEST_DATA_STREAM groups (ArduPilot's STREAM_* tables, the messages we can build)
_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    # NAV_CONTROLLER_OUTPUT rides in EXTENDED_STATUS on ArduPilot (STREAM_EXTENDED_STATUS_msgs)
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
# SRn_* parameter suffix of each group
_STREAM_PARAM = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT", M.MAV_DATA_STREAM_POSITION: "POSITION",
    M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN", M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    M.MAV_DATA_STREAM_EXTRA2: "EXTRA2", M.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}


@dataclass
class LinkStats:
    """Counters of what came in and what was dropped (all links together)."""

    packets: int = 0            # decoded messages
    malformed: int = 0          # bad CRC, bad length, junk bytes (pymavlink BAD_DATA)
    truncated: int = 0          # datagrams ending in an incomplete frame
    unknown: int = 0            # well-formed frames of message ids not in the dialect
    unhandled: int = 0          # known messages this autopilot does not act on
    not_for_us: int = 0         # addressed to another system or component
    handler_errors: int = 0     # a handler raised (logged, never propagated)
    dropped_rx: int = 0         # messages lost to an injected link loss, inbound
    dropped_tx: int = 0         # messages lost to an injected link loss, outbound
    commands: dict[int, int] = field(default_factory=dict)  # command id -> count
    by_type: dict[str, int] = field(default_factory=dict)   # message name -> count


class Channel:
    """One MAVLink link to one client: its own parser, sequence numbers and stream intervals.

    ``send_bytes`` writes a packet to the transport. ``datagram`` channels (UDP) parse each
    datagram on its own: an incomplete frame at a datagram's end is dropped, not glued to the
    next datagram. ``index`` selects the SRn_* stream-rate parameters of this link.
    """

    def __init__(self, name: str, send_bytes: Callable[[bytes], None], *, sysid: int,
                 compid: int, datagram: bool, index: int = 0) -> None:
        self.name = name
        self._send_bytes = send_bytes
        self.datagram = datagram
        self.index = index
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.intervals: dict[int, float] = {}      # msgid -> s, explicit (SET_MESSAGE_INTERVAL)
        self.disabled: set[int] = set()            # msgids explicitly switched off (-1)
        self.group_rates: dict[int, float] = {}    # MAV_DATA_STREAM -> Hz
        self.next_due: dict[int, float] = {}
        self.closed = False

    def write(self, buf: bytes) -> None:
        """File-like sink for pymavlink's ``MAVLink.send``."""
        if self.closed:
            return
        try:
            self._send_bytes(bytes(buf))
        except OSError as exc:  # peer not listening yet (ConnectionRefused), buffer full
            log.debug("%s: send failed: %s", self.name, exc)

    def reset_parser(self) -> int:
        """Drop a partial frame; returns the number of bytes dropped."""
        left = self.mav.buf_len()
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return left

    def period(self, msgid: int, group_of: dict[int, int]) -> float | None:
        """Current streaming period (s) of ``msgid`` on this link, None if not streamed."""
        if msgid in self.disabled:
            return None
        if msgid in self.intervals:
            return self.intervals[msgid]
        g = group_of.get(msgid)
        if g is not None:
            hz = self.group_rates.get(g, 0.0)
            if hz > 0:
                return 1.0 / hz
        return None


@dataclass
class _Cmd:
    """A COMMAND_LONG or COMMAND_INT, normalised. x, y: lat/lon (deg) for location commands."""

    command: int
    p: tuple[float, float, float, float, float, float, float]
    frame: int | None      # COMMAND_INT's frame; None for COMMAND_LONG
    src_sys: int
    src_comp: int
    is_int: bool
    x_int: int = 0
    y_int: int = 0


class _Failed(Exception):
    """A command refused: carries the MAV_RESULT."""

    def __init__(self, result: int, text: str | None = None) -> None:
        super().__init__(text or "")
        self.result = result
        self.text = text


def _finite(v: float) -> bool:
    return v is not None and math.isfinite(v)


class SimAutopilot:
    """ArduCopter 4.x (``flavor="arducopter"``) or PX4 (``"px4"``) emulation over MAVLink 2.

    ``world``: an object with ``vehicle`` (VehicleModel), ``sensors`` (SensorSuite), ``origin``
    (lat deg, lon deg, alt m AMSL of the local NED origin), optionally ``faults`` (the fault
    injector) and ``airframe``. ``params``: initial overrides {name: value} of the flavour's
    parameter table. ``sysid``: this system's MAVLink id (component is always 1).
    """

    CONTROL_HZ = 50.0

    def __init__(self, world: Any, flavor: str = "arducopter", *, sysid: int = 1,
                 params: dict[str, float] | None = None) -> None:
        if flavor not in ("arducopter", "px4"):
            raise ValueError(f"flavor must be 'arducopter' or 'px4', got {flavor!r}")
        self.world = world
        self.flavor = flavor
        self.px4 = flavor == "px4"
        self.sysid = int(sysid)
        self.compid = M.MAV_COMP_ID_AUTOPILOT1
        af = getattr(world, "airframe", None)
        cells = int(getattr(getattr(af, "battery", None), "cells", 4) or 4)
        cap = float(getattr(getattr(af, "battery", None), "capacity_mah", 5000.0) or 5000.0)
        self._batt_r = cells * float(getattr(getattr(af, "battery", None),
                                             "internal_resistance_ohm", 0.0) or 0.0)
        table = (px4_params if self.px4 else arducopter_params)(
            battery_cells=cells, capacity_mah=cap, sysid=self.sysid)
        self.params = ParamStore(table, bytewise=self.px4)
        for k, v in (params or {}).items():
            if not self.params.set(k, float(v)):
                raise ValueError(f"unknown parameter {k!r} for flavor {flavor}")
        self.modes = PX4_MODES if self.px4 else ARDUCOPTER_MODES
        self.stats = LinkStats()
        self.channels: list[Channel] = []
        self.statustexts: list[tuple[float, int, str]] = []   # (t, severity, text) sent
        self._group_of = {m: g for g, ms in _STREAM_GROUPS.items() for m in ms}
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
        if not self.px4:
            self._builders[M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT] = \
                self._msg_nav_controller_output
        # vehicle-side state
        boot_mode = "HOLD" if self.px4 else "STABILIZE"
        self.mode = boot_mode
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
        self._interval_changed = asyncio.Event()
        self._handler_table = self._handlers()
        self._cmd_table = self._command_table()

    # ------------------------------------------------------------------ channels and input
    def add_channel(self, send_bytes: Callable[[bytes], None], *, name: str,
                    datagram: bool) -> Channel:
        """Create a link to one client (called by the server). Returns the channel to feed."""
        ch = Channel(name, send_bytes, sysid=self.sysid, compid=self.compid, datagram=datagram,
                     index=len(self.channels))
        if not self.px4:
            for g, suffix in _STREAM_PARAM.items():
                hz = self.params.get(f"SR{ch.index % 3}_{suffix}", 0.0) or 0.0
                if hz > 0:
                    ch.group_rates[g] = hz
        self.channels.append(ch)
        self._interval_changed.set()
        return ch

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
        lat, lon, h = pymap3d.ned2geodetic(float(ned[0]), float(ned[1]), float(ned[2]),
                                           lat0, lon0, h0)
        return float(lat), float(lon), float(h)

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
        if self.px4:
            main, sub = PX4_MODES[self.mode][0]
            return px4_custom_mode(main, sub)
        return ARDUCOPTER_MODES[self.mode][0]

    def base_mode(self) -> int:
        """HEARTBEAT base_mode flags as the real firmware computes them."""
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.px4:
            kind = PX4_MODES[self.mode][1]
            if self.mode in ("MANUAL", "STABILIZED", "ACRO", "ALTCTL"):
                bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            elif self.mode == "POSCTL":
                bm |= (M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                       | M.MAV_MODE_FLAG_GUIDED_ENABLED)
            elif kind:
                bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                       | M.MAV_MODE_FLAG_GUIDED_ENABLED)
            return bm
        bm |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in ("AUTO", "RTL", "LOITER", "GUIDED", "POSHOLD", "BRAKE"):
            bm |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        return bm

    def system_status(self) -> int:
        """MAV_STATE. ArduCopter: CRITICAL while any failsafe is on, STANDBY while landed
        (armed or not), else ACTIVE. PX4: CRITICAL in failsafe when armed, ACTIVE when armed,
        STANDBY disarmed."""
        if self.px4:
            if not self.armed:
                return M.MAV_STATE_STANDBY
            return M.MAV_STATE_CRITICAL if self.failsafe else M.MAV_STATE_ACTIVE
        if self.failsafe:
            return M.MAV_STATE_CRITICAL
        if not self.armed or self.landed:
            return M.MAV_STATE_STANDBY
        return M.MAV_STATE_ACTIVE

    # ------------------------------------------------------------------ running
    async def run(self) -> None:
        """Run heartbeat, telemetry and the mode logic on the current loop until cancelled."""
        loop = asyncio.get_running_loop()
        self._t0 = loop.time()
        self._now = self._t0
        self._interval_changed = asyncio.Event()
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
            for ch in list(self.channels):
                for msgid, builder in self._builders.items():
                    if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
                        continue
                    period = ch.period(msgid, self._group_of)
                    if period is None:
                        ch.next_due.pop(msgid, None)
                        continue
                    due = ch.next_due.get(msgid)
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
                        ch.next_due[msgid] = due
                    else:
                        ch.next_due[msgid] = due
                    soonest = min(soonest, due)
            self._interval_changed.clear()
            try:
                await asyncio.wait_for(self._interval_changed.wait(),
                                       timeout=max(soonest - loop.time(), 0.0))
            except TimeoutError:
                pass

    # ------------------------------------------------------------------ mode logic
    def update(self, now: float, dt: float) -> None:
        """One step of the autopilot's own logic (called at CONTROL_HZ): faults, EKF origin and
        home, failsafes, mode state machines, land detector, auto-disarm."""
        self._now = now
        self._poll_faults(now)
        est = self._est()
        self._ekf_ok()
        self._consumed_mah += max(est.battery_a, 0.0) * dt / 3.6
        self._battery_failsafe(now, est)
        self._gcs_failsafe(now)
        self._run_mode(now, est)
        self._auto_disarm(now)

    def _set_home(self, pos_ned: np.ndarray) -> None:
        self._home_ned = np.array(pos_ned, dtype=float)
        # ArduPilot sends the new home and origin on every link when they are set (AP_AHRS)
        self._broadcast(self._msg_home_position())
        self._broadcast(self._msg_gps_global_origin())

    def _poll_faults(self, now: float) -> None:
        """Carry out the autopilot-side faults of ``world.faults`` (sim_bridge.faults):
        ``link_down(t)`` drops all traffic both ways, ``take_mode_change()`` is the pilot's
        RC mode switch."""
        faults = getattr(self.world, "faults", None)
        booting = self._now < self._booting_until   # a rebooting autopilot is silent
        if faults is None:
            self._link_down = booting
            return
        down = bool(faults.link_down()) or booting   # on the world's own clock
        if down != self._link_down:
            self._link_down = down
            log.info("link %s", "lost" if down else "restored")
        while (req := faults.take_mode_change()) is not None:
            self._pilot_mode_change(str(req))

    def _pilot_mode_change(self, name: str) -> None:
        name = name.upper()
        if self.px4:
            aliases = {"LOITER": "HOLD", "AUTO.LOITER": "HOLD", "AUTO.RTL": "RTL",
                       "AUTO.LAND": "LAND", "AUTO.TAKEOFF": "TAKEOFF", "AUTO.MISSION": "MISSION",
                       "POSITION": "POSCTL", "ALTITUDE": "ALTCTL", "RETURN": "RTL"}
        else:
            aliases = {"HOLD": "LOITER", "RETURN": "RTL", "POSITION": "LOITER"}
        name = aliases.get(name, name)
        if name not in self.modes:
            log.warning("pilot mode change to unknown mode %s ignored", name)
            return
        # the RC mode switch goes through the same checks as any mode change
        self.set_mode(name, reason="RC")

    def _param(self, name: str, default: float = 0.0) -> float:
        v = self.params.get(name, default)
        return default if v is None else float(v)

    # ---------- mode changes
    def set_mode(self, name: str, *, reason: str = "GCS") -> bool:
        """Change flight mode with the firmware's checks; False (and a STATUSTEXT) if refused."""
        if name not in self.modes:
            self.statustext(M.MAV_SEVERITY_WARNING, f"No such mode {name}")
            return False
        _, kind, needs_pos = self.modes[name]
        if name == self.mode:
            return True
        if needs_pos and not self._ekf_ok():
            self._mode_failed(name, "requires position")
            return False
        if kind == "auto":
            # no mission is ever stored in the simulator (see mission protocol)
            self._mode_failed(name, "init failed" if not self.px4 else "no mission")
            return False
        if kind == "rtl" and self._home_ned is None:
            self._mode_failed(name, "init failed")
            return False
        if kind == "offboard" and not self._offboard_stream_live():
            self.statustext(M.MAV_SEVERITY_CRITICAL,
                            "Switching to Offboard is currently not available")
            return False
        if kind == "takeoff" and not self.armed:
            return False
        self.mode = name
        self._enter(kind)
        log.info("mode %s (%s)", name, reason)
        return True

    def _mode_failed(self, name: str, why: str) -> None:
        if self.px4:
            self.statustext(M.MAV_SEVERITY_CRITICAL, f"Switching to {name} is not available: "
                            f"{why}")
        else:
            self.statustext(M.MAV_SEVERITY_WARNING, f"Mode change to {name} failed: {why}")

    def _enter(self, kind: str) -> None:
        est = self._est()
        yaw = float(est.rpy[2])
        if kind == "hold":
            self._nav = {"kind": "hold"}
            self._apply(None)
        elif kind == "guided":
            # entering GUIDED holds where we are (ModeGuided::init -> pos_control_start)
            self._nav = {"kind": "guided", "sub": "pos", "pos": est.pos_ned.copy(), "yaw": yaw}
            self._apply(None)
        elif kind == "land":
            self._nav = {"kind": "land", "xy": est.pos_ned[:2].copy(), "yaw": yaw}
        elif kind == "rtl":
            self._start_rtl(est)
        elif kind == "offboard":
            self._nav = {"kind": "offboard"}
            if self._offboard_target is not None:
                self._apply(self._offboard_target)
        elif kind == "takeoff":
            pass  # _start_px4_takeoff sets the target

    # ---------- per-mode behaviour
    def _apply(self, target: PositionTarget | None) -> None:
        """Hand a target to the vehicle's position controller (only when it changed)."""
        if target is self._applied_target:
            return
        self._applied_target = target
        self.world.vehicle.set_target(target)

    def _max_xy(self) -> float:
        if self._speed_xy is not None:
            return self._speed_xy
        if self.px4:
            return self._param("MPC_XY_CRUISE", 5.0)
        return self._param("WPNAV_SPEED", 500.0) / 100.0

    def _max_z(self, up: bool) -> float:
        if up in self._speed_z:
            return self._speed_z[up]
        if self.px4:
            return self._param("MPC_Z_VEL_MAX_UP" if up else "MPC_Z_VEL_MAX_DN", 1.5)
        return self._param("WPNAV_SPEED_UP" if up else "WPNAV_SPEED_DN", 150.0) / 100.0

    def _pos_target(self, pos: np.ndarray, yaw: float | None, yaw_rate: float | None = None,
                    vel: np.ndarray | None = None) -> PositionTarget:
        est = self._est()
        up = float(pos[2]) < float(est.pos_ned[2]) if np.isfinite(pos[2]) else True
        return PositionTarget(pos_ned=np.array(pos, dtype=float),
                              vel_ned=None if vel is None else np.array(vel, dtype=float),
                              yaw=yaw, yaw_rate=yaw_rate, max_speed_xy=self._max_xy(),
                              max_speed_z=self._max_z(up))

    def _run_mode(self, now: float, est: VehicleState) -> None:
        kind = self._nav.get("kind")
        landed = self.landed
        if self.armed and not landed:
            self._was_airborne = True
        if kind == "guided":
            self._run_guided(now, est)
        elif kind == "land":
            self._run_land(est)
        elif kind == "rtl":
            self._run_rtl(now, est)
        elif kind == "offboard":
            self._run_offboard(now)
        elif kind == "takeoff":
            self._run_px4_takeoff(est)
        elif kind == "hold" and self._nav.get("sub") == "takeoff":
            # user takeoff in LOITER / POSHOLD / ALT_HOLD: done at altitude, then hold there
            tgt = self._nav["target"]
            if abs(float(est.pos_ned[2]) - float(tgt.pos_ned[2])) < 0.15:
                self._nav = {"kind": "hold", "target": tgt}

    def _run_guided(self, now: float, est: VehicleState) -> None:
        nav = self._nav
        if not self.armed:
            return
        sub = nav.get("sub")
        if self.landed and not self._auto_armed and not self.px4:
            # Copter ignores set-points on the ground until a takeoff (ap.auto_armed)
            self._apply(None)
            return
        if sub == "takeoff":
            tgt = nav["target"]
            if abs(float(est.pos_ned[2]) - float(tgt.pos_ned[2])) < 0.15:
                nav["sub"] = "pos"
                nav["pos"] = tgt.pos_ned.copy()
            self._apply(tgt)
        elif sub in ("vel", "posvel"):
            timeout = self._param("GUID_TIMEOUT", 3.0)
            if now - self._last_guided_cmd_t > timeout and not nav.get("timed_out"):
                # velocity commands time out (ModeGuided::get_timeout_ms): a velocity target
                # goes to zero, a position+velocity target keeps its position only
                nav["timed_out"] = True
                tgt = nav["target"]
                if sub == "vel":
                    nav["target"] = PositionTarget(
                        pos_ned=None, vel_ned=np.zeros(3), yaw=float(est.rpy[2]),
                        max_speed_xy=self._max_xy(), max_speed_z=self._max_z(True))
                else:
                    nav["target"] = PositionTarget(
                        pos_ned=tgt.pos_ned, vel_ned=None, yaw=tgt.yaw, yaw_rate=None,
                        max_speed_xy=tgt.max_speed_xy, max_speed_z=tgt.max_speed_z)
            self._apply(nav["target"])
        elif "target" in nav:
            self._apply(nav["target"])
        else:
            self._apply(None)

    def _run_land(self, est: VehicleState) -> None:
        if not self.armed:
            return
        if self.landed:
            if self._was_airborne or self._landed_since is not None:
                # LAND disarms as soon as the land detector has triggered
                self._disarm("landed")
            return
        home_z = float(self._home_ned[2]) if self._home_ned is not None else 0.0
        alt = home_z - float(est.pos_ned[2])
        if self.px4:
            speed = (self._param("MPC_LAND_SPEED", 0.7) if alt < self._param("MPC_LAND_ALT2", 5.0)
                     else self._max_z(False))
        else:
            high = self._param("LAND_SPEED_HIGH", 0.0) / 100.0 or self._max_z(False)
            speed = (self._param("LAND_SPEED", 50.0) / 100.0
                     if alt < self._param("LAND_ALT_LOW", 1000.0) / 100.0 else high)
        xy = self._nav["xy"]
        key = round(speed, 3)
        if self._nav.get("speed") != key:
            self._nav["speed"] = key
            self._apply(PositionTarget(pos_ned=np.array([xy[0], xy[1], np.nan]),
                                       vel_ned=np.array([0.0, 0.0, speed]),
                                       yaw=self._nav["yaw"], max_speed_xy=self._max_xy(),
                                       max_speed_z=speed))

    def _start_rtl(self, est: VehicleState) -> None:
        home = self._home_ned if self._home_ned is not None else est.pos_ned.copy()
        alt_now = float(home[2] - est.pos_ned[2])
        if self.px4:
            ret_alt = max(self._param("RTL_RETURN_ALT", 60.0), alt_now)
        else:
            ret_alt = max(self._param("RTL_ALT", 1500.0) / 100.0, alt_now
                          + self._param("RTL_CLIMB_MIN", 0.0) / 100.0)
        z_ret = float(home[2]) - ret_alt
        self._nav = {"kind": "rtl", "stage": "climb", "z": z_ret, "home": home.copy(),
                     "yaw": float(est.rpy[2]), "t": self._now}
        if self.landed:
            self._nav["stage"] = "land"

    def _run_rtl(self, now: float, est: VehicleState) -> None:
        nav = self._nav
        if not self.armed:
            return
        home = nav["home"]
        stage = nav["stage"]
        if stage == "climb":
            p = est.pos_ned
            self._apply(self._cached("climb", lambda: self._pos_target(
                np.array([p[0], p[1], nav["z"]]), nav["yaw"])))
            if float(est.pos_ned[2]) <= nav["z"] + 0.3:
                nav["stage"] = "return"
        elif stage == "return":
            self._apply(self._cached("return", lambda: self._pos_target(
                np.array([home[0], home[1], nav["z"]]), nav["yaw"])))
            d = math.hypot(float(est.pos_ned[0] - home[0]), float(est.pos_ned[1] - home[1]))
            if d < 1.0 and float(np.linalg.norm(est.vel_ned[:2])) < 0.5:
                nav["stage"] = "loiter"
                nav["t"] = now
        elif stage == "loiter":
            loiter = (self._param("RTL_LAND_DELAY", 0.0) if self.px4
                      else self._param("RTL_LOIT_TIME", 5000.0) / 1000.0)
            if now - nav["t"] >= loiter:
                final = 0.0 if self.px4 else self._param("RTL_ALT_FINAL", 0.0) / 100.0
                if final > 0:
                    nav["stage"] = "final"
                    self._apply(self._pos_target(
                        np.array([home[0], home[1], float(home[2]) - final]), nav["yaw"]))
                else:
                    nav["stage"] = "land"
        elif stage == "land":
            if "xy" not in nav:
                nav["xy"] = np.array(home[:2])
            self._run_land(est)

    def _cached(self, key: str, make: Callable[[], PositionTarget]) -> PositionTarget:
        c = self._nav.setdefault("_cache", {})
        if key not in c:
            c[key] = make()
        return c[key]

    def _offboard_stream_live(self) -> bool:
        # PX4 needs the set-point stream at > 2 Hz: the last one no older than 0.5 s
        return self._now - self._last_setpoint_t <= 0.5

    def _run_offboard(self, now: float) -> None:
        if now - self._last_setpoint_t > self._param("COM_OF_LOSS_T", 1.0):
            act = int(self._param("COM_OBL_RC_ACT", 0))
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Failsafe: offboard control lost")
            self.failsafe.add("offboard")
            target = {3: "RTL", 4: "LAND"}.get(act, "HOLD")   # no RC: Position -> Hold
            if act == 7:
                self._disarm("offboard loss", force=True)
                target = "HOLD"
            self._force_mode(target)
            return
        if self._offboard_target is not None:
            self._apply(self._offboard_target)

    def _force_mode(self, name: str) -> None:
        """Failsafe mode change: no position check can stop a failsafe from acting."""
        _, kind, needs_pos = self.modes[name]
        if needs_pos and not self._ekf_ok():
            name, kind = "LAND", "land"
        self.mode = name
        self._enter(kind)

    def _run_px4_takeoff(self, est: VehicleState) -> None:
        tgt = self._nav.get("target")
        if tgt is None:
            return
        self._apply(tgt)
        if abs(float(est.pos_ned[2]) - float(tgt.pos_ned[2])) < 0.2:
            # takeoff done: PX4 switches to AUTO.LOITER at the takeoff point
            self.mode = "HOLD"
            self._nav = {"kind": "hold"}
            self._apply(self._pos_target(tgt.pos_ned, tgt.yaw))

    # ---------- arming
    def _prearm_failures(self) -> list[str]:
        fails: list[str] = []
        est = self._est()
        _, kind, needs_pos = self.modes[self.mode]
        if self.px4:
            if needs_pos and not self._ekf_ok():
                fails.append("Preflight Fail: No valid global position")
            v_empty = self._param("BAT1_V_EMPTY", 3.5) * self._param("BAT1_N_CELLS", 4)
            if est.battery_remaining < self._param("BAT_LOW_THR", 0.15) or \
                    est.battery_v < v_empty:
                fails.append("Preflight Fail: low battery")
            if "gcs" in self.failsafe:
                fails.append("Preflight Fail: No connection to the ground control station")
            if kind in ("land", "rtl", "auto"):
                fails.append(f"Arming denied: not possible in {self.mode}")
            return fails
        checks = int(self._param("ARMING_CHECK", 1))
        # mandatory checks (run even with ARMING_CHECK = 0)
        if needs_pos and not self._ekf_ok():
            fails.append("PreArm: Need Position Estimate")
        if self.mode in _AC_NOT_ARMABLE:
            fails.append("Arm: Mode not armable")
        if checks == 0:
            return fails
        arm_v = self._param("BATT_ARM_VOLT", 0.0)
        low_v = self._param("BATT_LOW_VOLT", 0.0)
        if arm_v > 0 and est.battery_v < arm_v:
            fails.append("PreArm: Battery 1 below minimum arming voltage")
        if "battery" in self.failsafe or (low_v > 0 and self._batt_volts(est) < low_v):
            fails.append("PreArm: Battery 1 low voltage failsafe")
        cap = self._param("BATT_CAPACITY", 0.0)
        arm_mah = self._param("BATT_ARM_MAH", 0.0)
        if arm_mah > 0 and cap - self._consumed_mah < arm_mah:
            fails.append("PreArm: Battery 1 below minimum arming capacity")
        if "gcs" in self.failsafe:
            fails.append("PreArm: GCS failsafe on")
        if needs_pos:
            gps = self.world.sensors.gps()
            if gps.fix_type < M.GPS_FIX_TYPE_3D_FIX:
                fails.append("PreArm: GPS 1: Bad fix")
        return fails

    def arm(self, force: bool = False) -> tuple[bool, list[str]]:
        """Arm with the pre-arm checks (unless ``force``); returns (ok, failure texts)."""
        if self.armed:
            return True, []
        fails = [] if force else self._prearm_failures()
        if fails:
            for f in fails:
                self.statustext(M.MAV_SEVERITY_CRITICAL, f)
            return False, fails
        self.armed = True
        self._auto_armed = False
        self._armed_at = self._now
        self._landed_since = self._now if self.landed else None
        self._was_airborne = not self.landed
        self.world.vehicle.set_armed(True)
        self._applied_target = "unset"
        if self.landed and self._origin_set:
            # ArduPilot moves home to where the vehicle is armed (once it has a position)
            self._set_home(self._est().pos_ned)
        _, kind, _ = self.modes[self.mode]
        self._enter(kind)
        self.statustext(M.MAV_SEVERITY_INFO, "Arming motors" if not self.px4 else "Armed by "
                        "external command")
        return True, []

    def _disarm(self, why: str, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not force and not self.landed:
            return False
        self.armed = False
        self._auto_armed = False
        self._was_airborne = False
        self.world.vehicle.set_armed(False)
        self._applied_target = "unset"
        self.statustext(M.MAV_SEVERITY_INFO, "Disarming motors" if not self.px4
                        else f"Disarmed by {why}")
        if self.px4 and self.mode in ("LAND", "TAKEOFF", "RTL"):
            self.mode = "HOLD"
            self._nav = {"kind": "hold"}
        return True

    def _auto_disarm(self, now: float) -> None:
        if not self.armed:
            self._landed_since = None
            return
        if not self.landed:
            self._landed_since = None
            return
        if self._nav.get("sub") == "takeoff" or self._nav.get("kind") == "takeoff":
            self._landed_since = None
            return
        if self._landed_since is None:
            self._landed_since = now
        if self.px4:
            delay = (self._param("COM_DISARM_LAND", 2.0) if self._was_airborne
                     else self._param("COM_DISARM_PRFLT", 10.0))
        else:
            delay = self._param("DISARM_DELAY", 10.0)
        if delay > 0 and now - self._landed_since >= delay:
            self._disarm("auto disarm")

    # ---------- failsafes
    def _battery_failsafe(self, now: float, est: VehicleState) -> None:
        if self.px4:
            low = est.battery_remaining < self._param("BAT_LOW_THR", 0.15)
            if low and "battery" not in self.failsafe:
                self.failsafe.add("battery")
                self.statustext(M.MAV_SEVERITY_WARNING, "Low battery level! Return advised")
                act = int(self._param("COM_LOW_BAT_ACT", 0))
                if self.armed and not self.landed and act in (2, 3):
                    self._force_mode("LAND" if act == 2 else "RTL")
            return
        low_v = self._param("BATT_LOW_VOLT", 0.0)
        low_mah = self._param("BATT_LOW_MAH", 0.0)
        cap = self._param("BATT_CAPACITY", 0.0)
        low = (low_v > 0 and self._batt_volts(est) < low_v) or \
            (low_mah > 0 and cap - self._consumed_mah < low_mah)
        if not low:
            self._batt_low_since = None
            return
        if self._batt_low_since is None:
            self._batt_low_since = now
        if "battery" in self.failsafe or now - self._batt_low_since < self._param(
                "BATT_LOW_TIMER", 10.0):
            return
        self.failsafe.add("battery")
        self.statustext(M.MAV_SEVERITY_CRITICAL,
                        f"Battery 1 is low {est.battery_v:.2f}V used {self._consumed_mah:.0f} mAh")
        act = int(self._param("BATT_FS_LOW_ACT", 0))
        if not self.armed or self.landed:
            return
        if act == 1:
            self._force_mode("LAND")
        elif act in (2, 3):
            self._force_mode("RTL")
        elif act == 4:
            self._force_mode("LAND")
        elif act == 5:
            self._disarm("battery failsafe", force=True)

    def _batt_volts(self, est: VehicleState) -> float:
        """Voltage the battery failsafe compares (V): raw, or with BATT_FS_VOLTSRC = 1 the
        resting estimate V + I·R (AP_BattMonitor's sag compensation, R of the airframe)."""
        if int(self._param("BATT_FS_VOLTSRC", 0)) == 1:
            return float(est.battery_v + max(est.battery_a, 0.0) * self._batt_r)
        return float(est.battery_v)

    def _on_heartbeat(self, ch: Channel, msg: Any) -> None:
        hb_sys = msg.get_srcSystem()
        if self.px4:
            if msg.type == M.MAV_TYPE_GCS:
                self._gcs_last_hb = self._now
        elif hb_sys == int(self._param("SYSID_MYGCS", 255)):
            # only heartbeats of SYSID_MYGCS count for the GCS failsafe (GCS_MAVLINK)
            self._gcs_last_hb = self._now

    def _gcs_failsafe(self, now: float) -> None:
        if self._gcs_last_hb is None:
            return  # never heard our GCS: the failsafe cannot trigger
        if self.px4:
            action = int(self._param("NAV_DLL_ACT", 0))
            timeout = self._param("COM_DL_LOSS_T", 10.0)
        else:
            action = int(self._param("FS_GCS_ENABLE", 0))
            timeout = self._param("FS_GCS_TIMEOUT", 5.0)
        lost = now - self._gcs_last_hb > timeout
        if not lost:
            if "gcs" in self.failsafe:
                self.failsafe.discard("gcs")
                self.statustext(M.MAV_SEVERITY_CRITICAL, "GCS Failsafe Cleared"
                                if not self.px4 else "Data link regained")
            return
        if "gcs" in self.failsafe or action == 0:
            return
        self.failsafe.add("gcs")
        self.statustext(M.MAV_SEVERITY_CRITICAL, "GCS Failsafe" if not self.px4
                        else "Connection to ground station lost")
        if not self.armed:
            return
        if self.landed:
            self._disarm("gcs failsafe")
            return
        if self.px4:
            target = {1: "HOLD", 2: "RTL", 3: "LAND"}.get(action)
            if action == 5:
                self._disarm("gcs failsafe", force=True)
            elif target:
                self._force_mode(target)
        else:
            opts = int(self._param("FS_OPTIONS", 0))
            # FS_OPTIONS: bit 1 continue in AUTO, bit 3 continue landing, bit 4 continue in
            # pilot-controlled modes (the default 16: a pilot flying by hand keeps control)
            if (opts & 2 and self.mode == "AUTO") or (opts & 8 and self.mode == "LAND") or \
                    (opts & 16 and self.mode in ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD")):
                return
            # 1 RTL, 3 SmartRTL->RTL, 4 SmartRTL->Land, 5 Land, 6 RTL, 7 Brake->Land
            target = {1: "RTL", 2: "RTL", 3: "RTL", 4: "LAND", 5: "LAND", 6: "RTL",
                      7: "BRAKE"}.get(action)
            if target:
                self._force_mode(target)

    # ------------------------------------------------------------------ commands
    def _on_command_long(self, ch: Channel, m: Any) -> None:
        cmd = _Cmd(m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6,
                               m.param7), None, m.get_srcSystem(), m.get_srcComponent(), False)
        self._command(ch, cmd)

    def _on_command_int(self, ch: Channel, m: Any) -> None:
        cmd = _Cmd(m.command, (m.param1, m.param2, m.param3, m.param4, m.x * 1e-7, m.y * 1e-7,
                               m.z), m.frame, m.get_srcSystem(), m.get_srcComponent(), True,
                   m.x, m.y)
        self._command(ch, cmd)

    def _command(self, ch: Channel, cmd: _Cmd) -> None:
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
            except _Failed as f:
                result = f.result
                if f.text:
                    self.statustext(M.MAV_SEVERITY_WARNING, f.text)
        self._send(ch, M.MAVLink_command_ack_message(
            cmd.command, result, 0, 0, cmd.src_sys, cmd.src_comp))
        if after is not None:
            after()

    def _command_table(self) -> dict[int, Callable[[Channel, _Cmd], Any]]:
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

    def _cmd_arm(self, ch: Channel, c: _Cmd) -> int:
        p1, p2 = c.p[0], c.p[1]
        if not _finite(p1):
            return M.MAV_RESULT_DENIED
        if p1 == 1.0:
            ok, _ = self.arm(force=_finite(p2) and p2 in (_MAGIC_FORCE_ARM, _MAGIC_FORCE_DISARM))
            if ok:
                return M.MAV_RESULT_ACCEPTED
            return M.MAV_RESULT_TEMPORARILY_REJECTED if self.px4 else M.MAV_RESULT_FAILED
        if p1 == 0.0:
            forced = _finite(p2) and p2 == _MAGIC_FORCE_DISARM
            if self._disarm("external command", force=forced):
                return M.MAV_RESULT_ACCEPTED
            return M.MAV_RESULT_FAILED
        return M.MAV_RESULT_DENIED

    def _mode_from_numbers(self, custom: float, sub: float) -> str | None:
        if not _finite(custom):
            return None
        if self.px4:
            main = int(custom)
            s = int(sub) if _finite(sub) else 0
            for name, ((mm, ss), _, _) in PX4_MODES.items():
                if mm == main and (ss == s or (mm != 4 and s == 0)):
                    return name
            return None
        num = int(custom)
        for name, (n, _, _) in ARDUCOPTER_MODES.items():
            if n == num:
                return name
        return None

    def _cmd_set_mode(self, ch: Channel, c: _Cmd) -> int:
        base = c.p[0]
        if not _finite(base) or not (int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return M.MAV_RESULT_UNSUPPORTED if not self.px4 else M.MAV_RESULT_DENIED
        name = self._mode_from_numbers(c.p[1], c.p[2])
        if name is None:
            if not self.px4 and _finite(c.p[1]):
                self.statustext(M.MAV_SEVERITY_WARNING, f"No such mode {int(c.p[1])}")
            return M.MAV_RESULT_FAILED if not self.px4 else M.MAV_RESULT_DENIED
        if self.set_mode(name):
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_TEMPORARILY_REJECTED if self.px4 else M.MAV_RESULT_FAILED

    def _on_set_mode(self, ch: Channel, m: Any) -> None:
        # legacy SET_MODE message: ArduPilot acks it with command = the message id (11)
        ok = False
        if m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if self.px4:
                main = (m.custom_mode >> 16) & 0xFF
                sub = (m.custom_mode >> 24) & 0xFF
                name = self._mode_from_numbers(main, sub)
            else:
                name = self._mode_from_numbers(m.custom_mode, 0)
            ok = name is not None and self.set_mode(name)
        self._send(ch, M.MAVLink_command_ack_message(
            M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED, 0,
            0, m.get_srcSystem(), m.get_srcComponent()))

    def _cmd_takeoff(self, ch: Channel, c: _Cmd) -> int:
        est = self._est()
        if self.px4:
            return self._px4_takeoff(c, est)
        # Copter: COMMAND_INT must be relative-alt; COMMAND_LONG is taken as relative
        if c.is_int and c.frame not in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return M.MAV_RESULT_DENIED
        alt = c.p[6]
        if not _finite(alt):
            return M.MAV_RESULT_DENIED
        must_navigate = not (_finite(c.p[2]) and c.p[2] != 0.0)
        if not self.armed or not self.landed:
            return M.MAV_RESULT_FAILED
        if self.mode != "GUIDED" and (must_navigate or self.mode not in (
                "LOITER", "ALT_HOLD", "POSHOLD")):
            return M.MAV_RESULT_FAILED
        home_z = float(self._home_ned[2]) if self._home_ned is not None else float(
            est.pos_ned[2])
        if alt <= home_z - float(est.pos_ned[2]):
            return M.MAV_RESULT_FAILED   # can't take off downwards
        if self.mode == "GUIDED" and not self._ekf_ok():
            return M.MAV_RESULT_FAILED
        target = np.array([est.pos_ned[0], est.pos_ned[1], home_z - alt])
        tgt = PositionTarget(pos_ned=target, yaw=float(est.rpy[2]), max_speed_xy=self._max_xy(),
                             max_speed_z=self._max_z(True))
        self._auto_armed = True
        self._landed_since = None
        if self.mode == "GUIDED":
            self._nav = {"kind": "guided", "sub": "takeoff", "target": tgt}
        else:
            self._nav = {"kind": "hold", "sub": "takeoff", "target": tgt}
            self._apply(tgt)
        return M.MAV_RESULT_ACCEPTED

    def _px4_takeoff(self, c: _Cmd, est: VehicleState) -> int:
        if not self._ekf_ok():
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Takeoff denied: no global position")
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if not self.armed:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if not self.landed:
            return M.MAV_RESULT_DENIED
        home_amsl = self._home_amsl()
        alt_amsl = c.p[6] if _finite(c.p[6]) else home_amsl + self._param("MIS_TAKEOFF_ALT", 2.5)
        if alt_amsl <= home_amsl:
            return M.MAV_RESULT_DENIED
        pos = est.pos_ned.copy()
        if _finite(c.p[4]) and _finite(c.p[5]) and not (c.p[4] == 0 and c.p[5] == 0):
            pos = self.global_to_ned(c.p[4], c.p[5], alt_amsl)
        yaw = math.radians(c.p[3]) if _finite(c.p[3]) else float(est.rpy[2])
        z = float(self.world.origin[2] - alt_amsl)
        tgt = PositionTarget(pos_ned=np.array([pos[0], pos[1], z]), yaw=yaw,
                             max_speed_xy=self._max_xy(),
                             max_speed_z=self._param("MPC_TKO_SPEED", 1.5))
        self.mode = "TAKEOFF"
        self._nav = {"kind": "takeoff", "target": tgt}
        self._landed_since = None
        self._apply(tgt)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_land(self, ch: Channel, c: _Cmd) -> int:
        if self.set_mode("LAND"):
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_TEMPORARILY_REJECTED if self.px4 else M.MAV_RESULT_FAILED

    def _cmd_rtl(self, ch: Channel, c: _Cmd) -> int:
        if self.set_mode("RTL"):
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_TEMPORARILY_REJECTED if self.px4 else M.MAV_RESULT_FAILED

    def _cmd_location(self, c: _Cmd, est: VehicleState) -> np.ndarray | None:
        """Target of a location command in local NED; NaN / zero lat-lon keep the current
        horizontal position, NaN altitude keeps the current altitude."""
        frame = c.frame if c.is_int else M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        lat, lon, z = c.p[4], c.p[5], c.p[6]
        if c.is_int:
            lat, lon = c.x_int * 1e-7, c.y_int * 1e-7
        cur_lat, cur_lon, cur_alt = self.ned_to_global(est.pos_ned)
        if not (_finite(lat) and _finite(lon)) or (lat == 0.0 and lon == 0.0):
            lat, lon = cur_lat, cur_lon
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return None
        if not _finite(z):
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

    def _cmd_reposition(self, ch: Channel, c: _Cmd) -> int:
        est = self._est()
        change_mode = _finite(c.p[1]) and (int(c.p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        if self.px4:
            if not self.armed:
                return M.MAV_RESULT_DENIED
            pos = self._cmd_location(c, est)
            if pos is None:
                return M.MAV_RESULT_DENIED
            if self.mode != "HOLD":
                if not change_mode:
                    # PX4 acks it; the navigator only acts on a reposition in HOLD
                    return M.MAV_RESULT_ACCEPTED
                if not self.set_mode("HOLD"):
                    self.statustext(M.MAV_SEVERITY_CRITICAL, "Reposition command rejected")
                    return M.MAV_RESULT_TEMPORARILY_REJECTED
            yaw = c.p[3] if _finite(c.p[3]) else None
            tgt = self._pos_target(pos, yaw if yaw is not None else float(est.rpy[2]))
            self._nav = {"kind": "hold", "target": tgt}
            self._apply(tgt)
            return M.MAV_RESULT_ACCEPTED
        # ArduCopter handle_command_int_do_reposition
        if self.mode != "GUIDED" and not change_mode:
            return M.MAV_RESULT_DENIED
        if not self.armed:
            return M.MAV_RESULT_FAILED
        pos = self._cmd_location(c, est)
        if pos is None:
            return M.MAV_RESULT_DENIED
        if self.mode != "GUIDED" and not self.set_mode("GUIDED"):
            return M.MAV_RESULT_FAILED
        self._guided_position(pos, None, None, None, est)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_change_speed(self, ch: Channel, c: _Cmd) -> int:
        """DO_CHANGE_SPEED: p1 speed type (0/1 horizontal, 2 climb, 3 descent), p2 m/s."""
        kind, speed = c.p[0], c.p[1]
        if not _finite(speed) or speed <= 0:
            return M.MAV_RESULT_FAILED if not self.px4 else M.MAV_RESULT_DENIED
        kind = kind if _finite(kind) else 1.0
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

    def _cmd_condition_yaw(self, ch: Channel, c: _Cmd) -> int:
        if self.mode != "GUIDED" or not _finite(c.p[0]):
            return M.MAV_RESULT_FAILED
        est = self._est()
        yaw = math.radians(c.p[0])
        if _finite(c.p[3]) and c.p[3] != 0:
            direction = -1.0 if (_finite(c.p[2]) and c.p[2] < 0) else 1.0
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

    def _cmd_set_message_interval(self, ch: Channel, c: _Cmd) -> int:
        msgid, interval = c.p[0], c.p[1]
        if not (_finite(msgid) and _finite(interval)):
            return M.MAV_RESULT_DENIED
        mid = int(msgid)
        if mid not in self._builders or mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if not self.px4:
                self.statustext(M.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({mid})")
            return M.MAV_RESULT_FAILED if not self.px4 else M.MAV_RESULT_DENIED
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

    def _cmd_request_message(self, ch: Channel, c: _Cmd) -> Any:
        if not _finite(c.p[0]):
            return M.MAV_RESULT_DENIED
        mid = int(c.p[0])
        builder = self._builders.get(mid)
        if builder is None:
            return M.MAV_RESULT_FAILED if not self.px4 else M.MAV_RESULT_DENIED

        def after() -> None:
            msg = builder()
            if msg is not None:   # e.g. HOME_POSITION before home is set: nothing (as AP)
                self._send(ch, msg)
        return M.MAV_RESULT_ACCEPTED, after

    def _cmd_request_autopilot_version(self, ch: Channel, c: _Cmd) -> Any:
        return M.MAV_RESULT_ACCEPTED, lambda: self._send(ch, self._msg_autopilot_version())

    def _cmd_get_home(self, ch: Channel, c: _Cmd) -> Any:
        def after() -> None:
            msg = self._msg_home_position()
            if msg is not None:
                self._send(ch, msg)
        return M.MAV_RESULT_ACCEPTED, after

    def _cmd_set_home(self, ch: Channel, c: _Cmd) -> int:
        est = self._est()
        if not self._origin_set:
            return M.MAV_RESULT_FAILED
        if _finite(c.p[0]) and c.p[0] == 1.0:
            self._set_home(est.pos_ned)
            return M.MAV_RESULT_ACCEPTED
        pos = self._cmd_location(c, est)
        if pos is None:
            return M.MAV_RESULT_DENIED
        if not c.is_int and _finite(c.p[6]):
            # COMMAND_LONG DO_SET_HOME altitude is AMSL (MAVLink spec)
            pos[2] = float(self.world.origin[2] - c.p[6])
        self._set_home(pos)
        return M.MAV_RESULT_ACCEPTED

    def _cmd_terminate(self, ch: Channel, c: _Cmd) -> int:
        if _finite(c.p[0]) and c.p[0] > 0.5:
            self._disarm("flight termination", force=True)
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_FAILED

    def _cmd_mission_start(self, ch: Channel, c: _Cmd) -> int:
        # no mission is stored: refuse as the firmware does with an empty mission
        return M.MAV_RESULT_FAILED if not self.px4 else M.MAV_RESULT_DENIED

    # ---------- reboot and battery swap
    REBOOT_S = 4.0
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
        self.mode = "HOLD" if self.px4 else "STABILIZE"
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
            if not self.px4:
                for g, suffix in _STREAM_PARAM.items():
                    hz = self.params.get(f"SR{ch.index % 3}_{suffix}", 0.0) or 0.0
                    if hz > 0:
                        ch.group_rates[g] = hz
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

    def _cmd_reboot(self, ch: Channel, c: _Cmd) -> Any:
        # GCS_MAVLINK::handle_preflight_reboot: param1 1 = reboot (3 = into the bootloader,
        # not simulated); refused while armed (ArduPilot FAILED, PX4 DENIED); the ACK goes out
        # before the reboot
        if not _finite(c.p[0]) or c.p[0] != 1.0:
            return M.MAV_RESULT_UNSUPPORTED
        why = self._reboot_refusal()
        if why is not None:
            self.statustext(M.MAV_SEVERITY_WARNING, f"Reboot refused: {why}")
            return M.MAV_RESULT_DENIED if self.px4 else M.MAV_RESULT_FAILED
        return M.MAV_RESULT_ACCEPTED, self.reboot

    # ------------------------------------------------------------------ set-points
    def _on_sp_local(self, ch: Channel, m: Any) -> None:
        est = self._est()
        frame = m.coordinate_frame
        yaw_now = float(est.rpy[2])
        if frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED,
                         M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            self._setpoint_invalid(est)
            return
        body = frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
        offset = frame != M.MAV_FRAME_LOCAL_NED
        pos = None
        if not m.type_mask & _POS_IGNORE:
            pos = np.array([m.x, m.y, m.z], dtype=float)
            if body:
                pos[:2] = _rotate(pos[:2], yaw_now)
            if offset:
                pos = pos + est.pos_ned
        vel = None
        if not m.type_mask & _VEL_IGNORE:
            vel = np.array([m.vx, m.vy, m.vz], dtype=float)
            if body:
                vel[:2] = _rotate(vel[:2], yaw_now)
        self._setpoint(m.type_mask, pos, vel, m.yaw, m.yaw_rate, body, est)

    def _on_sp_global(self, ch: Channel, m: Any) -> None:
        est = self._est()
        frame = m.coordinate_frame
        pos = None
        if not m.type_mask & _POS_IGNORE:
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
            if not _finite(alt):
                self._setpoint_invalid(est)
                return
            pos = self.global_to_ned(lat, lon, alt)
        vel = None
        if not m.type_mask & _VEL_IGNORE:
            vel = np.array([m.vx, m.vy, m.vz], dtype=float)
        self._setpoint(m.type_mask, pos, vel, m.yaw, m.yaw_rate, False, est)

    def _setpoint_invalid(self, est: VehicleState) -> None:
        # ArduCopter: "input is not valid so stop" (guided init: hold position)
        if self.mode == "GUIDED" and not self.px4:
            self._nav = {"kind": "guided", "sub": "pos", "pos": est.pos_ned.copy(),
                         "yaw": float(est.rpy[2])}
            self._apply(None)

    def _setpoint(self, mask: int, pos: np.ndarray | None, vel: np.ndarray | None,
                  yaw: float, yaw_rate: float, body: bool, est: VehicleState) -> None:
        use_yaw = not mask & _YAW_IGNORE and _finite(yaw)
        use_rate = not mask & _YAW_RATE_IGNORE and _finite(yaw_rate)
        accel = not mask & _ACC_IGNORE
        force = bool(mask & _FORCE_SET)
        if (pos is not None and not np.all(np.isfinite(pos))) or \
                (vel is not None and not np.all(np.isfinite(vel))) or (force and accel):
            self._setpoint_invalid(est)
            return
        yaw_t = None
        if use_yaw:
            yaw_t = float(yaw) + (float(est.rpy[2]) if body else 0.0)
        rate_t = float(yaw_rate) if use_rate and not use_yaw else None
        self._last_setpoint_t = self._now
        if self.px4:
            if pos is None and vel is None:
                return  # attitude / acceleration-only set-points are not simulated
            if yaw_t is None and rate_t is None:
                yaw_t = float(est.rpy[2]) if self._offboard_target is None else \
                    self._offboard_target.yaw
            up = pos is None or float(pos[2]) < float(est.pos_ned[2])
            self._offboard_target = PositionTarget(
                pos_ned=pos, vel_ned=vel, yaw=yaw_t, yaw_rate=rate_t,
                max_speed_xy=self._param("MPC_XY_VEL_MAX", 12.0),
                max_speed_z=self._max_z(up))
            return
        if self.mode != "GUIDED":
            return  # Copter acts on set-points only in GUIDED
        if pos is not None:
            self._guided_position(pos, vel, yaw_t, rate_t, est)
        elif vel is not None:
            if yaw_t is None and rate_t is None:
                yaw_t = float(est.rpy[2])
            self._last_guided_cmd_t = self._now
            self._nav = {"kind": "guided", "sub": "vel", "target": PositionTarget(
                pos_ned=None, vel_ned=vel, yaw=yaw_t, yaw_rate=rate_t,
                max_speed_xy=max(self._max_xy(), float(np.linalg.norm(vel[:2]))),
                max_speed_z=max(self._max_z(True), abs(float(vel[2]))))}
        else:
            # acceleration-only / yaw-only set-points are not simulated: stop (guided init)
            self._setpoint_invalid(est)

    def _guided_position(self, pos: np.ndarray, vel: np.ndarray | None, yaw: float | None,
                         yaw_rate: float | None, est: VehicleState) -> None:
        if yaw is None and yaw_rate is None:
            yaw = float(est.rpy[2])
            d = pos[:2] - est.pos_ned[:2]
            if not self.px4 and int(self._param("WP_YAW_BEHAVIOR", 0)) != 0 and \
                    float(np.hypot(*d)) > 2.0:
                yaw = math.atan2(float(d[1]), float(d[0]))
        self._last_guided_cmd_t = self._now
        tgt = self._pos_target(pos, yaw, yaw_rate, vel)
        self._nav = {"kind": "guided", "sub": "posvel" if vel is not None else "pos",
                     "target": tgt, "pos": pos}

    def _on_request_data_stream(self, ch: Channel, m: Any) -> None:
        rate = float(m.req_message_rate) if m.start_stop else 0.0
        groups = list(_STREAM_GROUPS) if m.req_stream_id == M.MAV_DATA_STREAM_ALL \
            else [m.req_stream_id]
        for g in groups:
            if g in _STREAM_GROUPS:
                ch.group_rates[g] = rate
                if not self.px4:
                    # ArduPilot stores the rate in this port's SRn_* parameter (not saved)
                    self.params.set(f"SR{ch.index % 3}_{_STREAM_PARAM[g]}", rate)
        self._interval_changed.set()

    # ------------------------------------------------------------------ parameters
    def _param_value_msg(self, name: str) -> Any:
        p = self.params.by_name(name)
        assert p is not None
        idx = self.params.index_of(name)
        return M.MAVLink_param_value_message(p.name.encode(), self.params.encode(p), p.ptype,
                                             len(self.params), idx)

    def _on_param_request_list(self, ch: Channel, m: Any) -> None:
        names = [self.params.by_index(i).name for i in range(len(self.params))]  # type: ignore

        async def stream() -> None:
            # paced like the firmware's parameter queue, so a client's buffer keeps up
            for i, name in enumerate(names):
                self._send(ch, self._param_value_msg(name))
                if i % 10 == 9:
                    await asyncio.sleep(0.005)
        try:
            task = asyncio.get_running_loop().create_task(stream())
            self._bg.add(task)
            task.add_done_callback(self._bg.discard)
        except RuntimeError:
            for name in names:
                self._send(ch, self._param_value_msg(name))

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", errors="replace")
        return str(raw).split("\x00", 1)[0].strip()

    def _on_param_request_read(self, ch: Channel, m: Any) -> None:
        if m.param_index >= 0:
            p = self.params.by_index(m.param_index)
        else:
            p = self.params.by_name(self._param_name(m.param_id))
        if p is None:
            return   # unknown: no reply at all, as the firmware
        self._send(ch, self._param_value_msg(p.name))

    def _on_param_set(self, ch: Channel, m: Any) -> None:
        name = self._param_name(m.param_id)
        p = self.params.by_name(name)
        if p is None:
            return   # unknown name: silently ignored
        value = self.params.decode(p, m.param_value, m.param_type)
        if not math.isfinite(value):
            return
        self.params.set(name, value)
        self._on_param_changed(name)
        self._broadcast(self._param_value_msg(name))

    def _on_param_changed(self, name: str) -> None:
        if name.startswith("SR") and "_" in name and not self.px4:
            n_str, suffix = name[2:].split("_", 1)
            groups = [g for g, s in _STREAM_PARAM.items() if s == suffix]
            if n_str.isdigit() and groups:
                for ch in self.channels:
                    if ch.index % 3 == int(n_str):
                        ch.group_rates[groups[0]] = self._param(name)
                self._interval_changed.set()

    # ------------------------------------------------------------------ mission protocol
    def _mission_count(self, mission_type: int) -> int:
        # ArduPilot's mission always holds home as item 0; PX4's empty mission has no items
        if mission_type == M.MAV_MISSION_TYPE_MISSION and not self.px4:
            return 1
        return 0

    def _on_mission_request_list(self, ch: Channel, m: Any) -> None:
        mt = getattr(m, "mission_type", 0)
        self._send(ch, M.MAVLink_mission_count_message(
            m.get_srcSystem(), m.get_srcComponent(), self._mission_count(mt), mt))

    def _on_mission_request(self, ch: Channel, m: Any) -> None:
        mt = getattr(m, "mission_type", 0)
        src = (m.get_srcSystem(), m.get_srcComponent())
        if m.seq >= self._mission_count(mt):
            self._send(ch, M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_INVALID_SEQUENCE,
                                                         mt))
            return
        home = self._home_ned if self._home_ned is not None else np.zeros(3)
        lat, lon, alt = self.ned_to_global(home) if self._origin_set else (0.0, 0.0, 0.0)
        if m.get_type() == "MISSION_REQUEST_INT":
            item = M.MAVLink_mission_item_int_message(
                *src, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                round(lat * 1e7), round(lon * 1e7), alt, mt)
        else:
            item = M.MAVLink_mission_item_message(
                *src, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                lat, lon, alt, mt)
        self._send(ch, item)

    def _on_mission_clear_all(self, ch: Channel, m: Any) -> None:
        mt = getattr(m, "mission_type", 0)
        self._send(ch, M.MAVLink_mission_ack_message(
            m.get_srcSystem(), m.get_srcComponent(), M.MAV_MISSION_ACCEPTED, mt))

    def _on_mission_count(self, ch: Channel, m: Any) -> None:
        # an empty upload is accepted; the simulator stores no mission items (no AUTO flight)
        mt = getattr(m, "mission_type", 0)
        result = M.MAV_MISSION_ACCEPTED if m.count == 0 else M.MAV_MISSION_NO_SPACE
        self._send(ch, M.MAVLink_mission_ack_message(
            m.get_srcSystem(), m.get_srcComponent(), result, mt))

    # ------------------------------------------------------------------ misc
    def _on_timesync(self, ch: Channel, m: Any) -> None:
        if m.tc1 == 0:
            now_ns = int(self.time_boot_s * 1e9)
            self._send(ch, M.MAVLink_timesync_message(now_ns, m.ts1, m.get_srcSystem(),
                                                      m.get_srcComponent()))

    def _on_ping(self, ch: Channel, m: Any) -> None:
        # a ping request has target 0/0; answer addressed to the sender (PX4 MavlinkReceiver)
        if not self.px4 or m.target_system != 0 or m.target_component != 0:
            return
        self._send(ch, M.MAVLink_ping_message(m.time_usec, m.seq, m.get_srcSystem(),
                                              m.get_srcComponent()))

    # ------------------------------------------------------------------ message builders
    def _boot_ms(self) -> int:
        return int(self.time_boot_s * 1000) & 0xFFFFFFFF

    def _msg_heartbeat(self) -> Any:
        autopilot = M.MAV_AUTOPILOT_PX4 if self.px4 else M.MAV_AUTOPILOT_ARDUPILOTMEGA
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_HEXAROTOR, autopilot, self.base_mode(),
                                           self.custom_mode(), self.system_status(), 3)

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
            present, enabled, health, 250, _u16(est.battery_v * 1000),
            _i16(est.battery_a * 100), remaining, 0, 0, 0, 0, 0, 0)

    def _msg_gps_raw_int(self) -> Any:
        g = self.world.sensors.gps()
        vn, ve, _ = g.vel_ned
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360 * 100) if speed > 0.2 else 65535
        return M.MAVLink_gps_raw_int_message(
            int(self.time_boot_s * 1e6), g.fix_type, round(g.lat_deg * 1e7),
            round(g.lon_deg * 1e7), round(g.alt_amsl_m * 1000), _u16(g.eph_m * 100),
            _u16(g.epv_m * 100), _u16(speed * 100), cog, min(g.satellites, 255))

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
        if pos is not None and np.all(np.isfinite(np.asarray(pos, float))):
            d = np.asarray(pos, float) - est.pos_ned
            wp_dist = _u16(math.hypot(d[0], d[1]))
            wp_bearing = round(math.degrees(math.atan2(d[1], d[0]))) % 360
            alt_err = -float(d[2])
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
            round(alt * 1000), round(rel * 1000), _i16(v[0] * 100), _i16(v[1] * 100),
            _i16(v[2] * 100), hdg)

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
        cells[0] = _u16(est.battery_v * 1000)
        remaining = round(100 * min(max(est.battery_remaining, 0.0), 1.0))
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
            _i16(est.battery_a * 100), int(self._consumed_mah), int(est.energy_j / 100),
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

    def _msg_servo_output_raw(self) -> Any:
        st = self._truth()
        lo = int(self._param("MOT_PWM_MIN", 1000.0)) if not self.px4 else 1000
        hi = int(self._param("MOT_PWM_MAX", 2000.0)) if not self.px4 else 2000
        pwm = [lo] * 8
        for i, m in enumerate(list(st.motors)[:8]):
            pwm[i] = round(lo + (hi - lo) * min(max(float(m), 0.0), 1.0)) if self.armed \
                else lo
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
        if self.px4:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            version = (1 << 24) | (14 << 16) | (0 << 8) | 255       # v1.14.0 release
        else:
            caps |= (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                     | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                     | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
            version = (4 << 24) | (5 << 16) | (7 << 8) | 255        # 4.5.7 official
        return M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741,
            0x5053_494D_0000_0000 | self.sysid)


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float,
                                                                         float]:
    """ZYX Euler angles (rad, body FRD in NED) -> unit quaternion (w, x, y, z), MAVLink's
    order for ATTITUDE_TARGET.q."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _rotate(v: np.ndarray, yaw: float) -> np.ndarray:
    """Rotate a horizontal body-frame (forward, right) vector to (north, east) by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _u16(v: float) -> int:
    if not math.isfinite(v):
        return 65535
    return int(min(max(round(v), 0), 65535))


def _i16(v: float) -> int:
    if not math.isfinite(v):
        return 0
    return int(min(max(round(v), -32768), 32767))
