"""The ``Autopilot`` facade: what the mission executor needs from the flight controller.

One object over one :class:`companion.link.MavLink`, for both autopilot flavours:

* ArduCopter: the companion flies in GUIDED; position targets are SET_POSITION_TARGET_LOCAL_NED
  (they hold, so they are re-sent at a low rate only to survive lost packets).
* PX4: the companion flies in OFFBOARD, which needs a continuous set-point stream above 2 Hz
  before and during the mode (COM_OF_LOSS_T); the set-point task streams at 20 Hz.

It requests every message it needs with SET_MESSAGE_INTERVAL (real ArduCopter streams nothing
on a companion port) and again after the link comes back, keeps a telemetry cache in SI units
and the local NED frame, confirms mode changes from the HEARTBEAT (never from the COMMAND_ACK
alone), retries arming with backoff and reports the autopilot's STATUSTEXT reasons, and
announces mode / armed changes within one heartbeat. Every wait has a timeout.

Library choice: everything here is pymavlink through our own link, not MAVSDK-Python. MAVSDK
4.x owns its own connection (a second UDP port or a mavlink-router endpoint), runs its own
threads in real time (it cannot run on the lockstep virtual-time loop of ``sim_bridge.clock``),
cannot be given our signing key or tlog, and hides the ACK/heartbeat details the pilot-takeover
and retry logic need. One link keeps one system/component identity, one signed channel and one
complete log.

Units: SI (m, m/s, rad, rad/s, s, V, A) in the local NED frame of the autopilot (origin = EKF
origin); degrees only in lat/lon (WGS-84, deg) and in mode names at the edges.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import enum
import inspect
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.link import (
    CommandDenied,
    CommandError,
    CommandFailed,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
    LinkError,
    LinkEvent,
    LinkState,
    MavLink,
    Subscription,
    mavlink2,
)

__all__ = [
    "ARDUCOPTER_MODES",
    "DEFAULT_RATES_HZ",
    "POSITION_VELOCITY_YAW_MASK",
    "POSITION_YAW_MASK",
    "PX4_MODES",
    "ArmingError",
    "Attitude",
    "AttitudeTarget",
    "Autopilot",
    "Battery",
    "EkfStatus",
    "Flavor",
    "GlobalPosition",
    "GpsInfo",
    "Home",
    "LocalPosition",
    "ModeChangeError",
    "NotInControlError",
    "Origin",
    "Readiness",
    "StateChange",
    "StatusText",
    "TakeoffError",
    "Telemetry",
    "VehicleError",
    "VehicleNotReady",
    "VehicleTimeout",
    "decode_mode",
    "encode_mode",
    "mavlink_to_si",
    "quaternion_to_euler",
]

log = logging.getLogger(__name__)


class Flavor(enum.StrEnum):
    """Autopilot firmware family."""

    ARDUCOPTER = "arducopter"
    PX4 = "px4"


#: ArduCopter flight modes: name -> custom_mode (ArduCopter/mode.h)
ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16,
    "BRAKE": 17, "THROW": 18, "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21,
    "FLOWHOLD": 22, "FOLLOW": 23, "ZIGZAG": 24, "SYSTEMID": 25, "AUTOROTATE": 26,
    "AUTO_RTL": 27,
}
#: PX4 flight modes: name -> (main mode, sub mode) (px4_custom_mode.h)
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4), "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6), "AUTO.FOLLOW_TARGET": (4, 8), "AUTO.PRECLAND": (4, 9), "ACRO": (5, 0),
    "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
# the same intent by a generic name on each flavour
_ALIASES: dict[Flavor, dict[str, str]] = {
    Flavor.ARDUCOPTER: {"HOLD": "LOITER", "OFFBOARD": "GUIDED"},
    Flavor.PX4: {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "RTL": "AUTO.RTL",
                 "LAND": "AUTO.LAND", "TAKEOFF": "AUTO.TAKEOFF", "MISSION": "AUTO.MISSION",
                 "GUIDED": "OFFBOARD", "POSHOLD": "POSCTL"},
}
_CONTROL_MODE = {Flavor.ARDUCOPTER: "GUIDED", Flavor.PX4: "OFFBOARD"}
_LAND_MODE = {Flavor.ARDUCOPTER: "LAND", Flavor.PX4: "AUTO.LAND"}
_RTL_MODES = {Flavor.ARDUCOPTER: ("RTL", "SMART_RTL", "LAND"), Flavor.PX4: ("AUTO.RTL",
                                                                            "AUTO.LAND")}

#: SET_POSITION_TARGET type_mask: position + yaw (ignore velocity, acceleration, yaw rate)
POSITION_YAW_MASK = 0b0000_1001_1111_1000  # 2552, what MAVSDK sends
#: position + velocity feed-forward + yaw
POSITION_VELOCITY_YAW_MASK = 0b0000_1001_1100_0000  # 2496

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
    "SERVO_OUTPUT_RAW": 10.0,  # motor outputs: the rotor imbalance the CoG law removes
    # the attitude controller's target, at the ATTITUDE rate so that pitch minus target pitch
    # pairs samples at most one period apart. ArduCopter: NAV_CONTROLLER_OUTPUT (nav_roll,
    # nav_pitch = AC_AttitudeControl's target, every Copter version); PX4: ATTITUDE_TARGET
    # (vehicle_attitude_setpoint; PX4 sends NAV_CONTROLLER_OUTPUT for fixed-wing only)
    "NAV_CONTROLLER_OUTPUT": 50.0,  # ArduPilot only
    "ATTITUDE_TARGET": 50.0,  # PX4 only
}
_ARDUPILOT_ONLY = frozenset({"EKF_STATUS_REPORT", "NAV_CONTROLLER_OUTPUT"})
_PX4_ONLY = frozenset({"ATTITUDE_TARGET"})
_TELEMETRY_TYPES = ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                    "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "SYS_STATUS", "BATTERY_STATUS",
                    "GPS_RAW_INT", "EKF_STATUS_REPORT", "EXTENDED_SYS_STATE", "STATUSTEXT",
                    "SERVO_OUTPUT_RAW", "NAV_CONTROLLER_OUTPUT", "ATTITUDE_TARGET")
# ATTITUDE_TARGET.type_mask bit 7: the quaternion is not valid (rate/thrust-only target)
_ATT_TARGET_ATTITUDE_IGNORE = 128


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------
class VehicleError(LinkError):
    """Base of the facade's errors."""


class VehicleTimeout(VehicleError, TimeoutError):
    """A wait on the vehicle ran out of time (what was waited for is in the message)."""


class VehicleNotReady(VehicleTimeout):
    """``wait_ready`` timed out; ``missing`` lists the unmet conditions."""

    def __init__(self, missing: Sequence[str], timeout: float):
        self.missing = list(missing)
        super().__init__(f"vehicle not ready after {timeout:.3g} s: {', '.join(self.missing)}")


class ModeChangeError(VehicleError):
    """The mode did not change (refused, or accepted but not shown by the HEARTBEAT)."""


class ArmingError(VehicleError):
    """Arming failed; ``reasons`` are the autopilot's STATUSTEXTs (e.g. 'PreArm: ...')."""

    def __init__(self, message: str, reasons: Sequence[str]):
        self.reasons = list(reasons)
        why = f"; autopilot says: {' | '.join(self.reasons)}" if self.reasons else ""
        super().__init__(message + why)


class TakeoffError(VehicleError):
    """Take-off refused or not completed."""


class NotInControlError(VehicleError):
    """The vehicle is not in the companion's control mode (GUIDED / OFFBOARD): the pilot or a
    failsafe has it. ``mode`` is the mode it is in."""

    def __init__(self, mode: str, what: str):
        self.mode = mode
        super().__init__(f"cannot {what}: vehicle is in {mode}, not under companion control")


# --------------------------------------------------------------------------------------------
# telemetry records (SI, local NED)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Attitude:
    """Body FRD in NED, ZYX Euler (rad) and body rates p, q, r (rad/s); ``t`` loop time (s)."""

    t: float
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float


@dataclass(frozen=True)
class AttitudeTarget:
    """The autopilot's attitude-controller target: body FRD in NED, ZYX Euler (rad); ``t`` loop
    time (s) of reception; ``source``: NAV_CONTROLLER_OUTPUT (ArduCopter, deg on the wire) or
    ATTITUDE_TARGET (quaternion)."""

    t: float
    roll: float
    pitch: float
    yaw: float
    source: str


@dataclass(frozen=True)
class LocalPosition:
    """Position (m) and velocity (m/s) in the local NED frame (origin = EKF origin)."""

    t: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray


@dataclass(frozen=True)
class GlobalPosition:
    """WGS-84 lat/lon (deg), altitude AMSL (m), height above home (m), NED velocity (m/s),
    heading (rad, None when unknown)."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    vel_ned: np.ndarray
    heading_rad: float | None


@dataclass(frozen=True)
class Home:
    """Home: WGS-84 lat/lon (deg), altitude AMSL (m) and its local NED position (m)."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_ned: np.ndarray


@dataclass(frozen=True)
class Origin:
    """EKF origin (GPS_GLOBAL_ORIGIN): lat/lon (deg), altitude AMSL (m)."""

    t: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True)
class Battery:
    """Voltage (V), current (A, None unknown), remaining fraction 0..1 (None unknown);
    ``source``: the message it came from (BATTERY_STATUS preferred over SYS_STATUS)."""

    t: float
    voltage_v: float
    current_a: float | None
    remaining: float | None
    source: str = "SYS_STATUS"


@dataclass(frozen=True)
class EkfStatus:
    """ArduPilot EKF_STATUS_REPORT flags; ``pos_horiz_abs``: absolute horizontal position."""

    t: float
    flags: int
    pos_horiz_abs: bool
    const_pos_mode: bool


@dataclass(frozen=True)
class GpsInfo:
    """GPS fix type (GPS_FIX_TYPE: 3 = 3D), satellites, horizontal accuracy (m, None)."""

    t: float
    fix_type: int
    satellites: int
    eph_m: float | None


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT from the autopilot (chunks reassembled). ``severity``: MAV_SEVERITY."""

    t: float
    severity: int
    text: str


@dataclass(frozen=True)
class StateChange:
    """Mode and/or armed state changed (seen in one HEARTBEAT at loop time ``t``).

    ``in_control``: the new mode is the companion's control mode; ``requested``: the change is
    one the companion asked for (False = pilot, RC switch or failsafe).
    """

    t: float
    mode_before: str
    mode: str
    armed_before: bool
    armed: bool
    in_control: bool
    requested: bool


@dataclass
class Telemetry:
    """Latest value of each telemetry record (None until first received)."""

    attitude: Attitude | None = None
    attitude_target: AttitudeTarget | None = None
    local_position: LocalPosition | None = None
    global_position: GlobalPosition | None = None
    home: Home | None = None
    origin: Origin | None = None
    battery: Battery | None = None
    ekf: EkfStatus | None = None
    gps: GpsInfo | None = None
    landed_state: int | None = None  # MAV_LANDED_STATE
    sensors_health: int | None = None  # SYS_STATUS onboard_control_sensors_health
    servo_pwm_us: np.ndarray | None = None  # SERVO_OUTPUT_RAW servo1..16 (µs, 0 = unused)
    servo_t: float | None = None

    def motor_outputs(self, n_motors: int = 6) -> np.ndarray | None:
        """Normalised rotor commands 0..1 of the first ``n_motors`` outputs (PWM 1000..2000
        µs), or None before any SERVO_OUTPUT_RAW."""
        if self.servo_pwm_us is None:
            return None
        return np.clip((self.servo_pwm_us[:n_motors] - 1000.0) / 1000.0, 0.0, 1.0)


@dataclass(frozen=True)
class Readiness:
    """What ``wait_ready`` checked, each True/False, and when (loop time, s)."""

    t: float
    checks: Mapping[str, bool] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """All checks passed."""
        return all(self.checks.values())

    @property
    def missing(self) -> list[str]:
        """Names of failed checks."""
        return [k for k, v in self.checks.items() if not v]


# --------------------------------------------------------------------------------------------
# the facade
# --------------------------------------------------------------------------------------------

# telemetry messages kept as they come: message type -> Telemetry field (SI record)
_RECORD_FIELD = {
    "ATTITUDE": "attitude",
    "LOCAL_POSITION_NED": "local_position",
    "GLOBAL_POSITION_INT": "global_position",
    "HOME_POSITION": "home",
    "GPS_GLOBAL_ORIGIN": "origin",
    "BATTERY_STATUS": "battery",
    "GPS_RAW_INT": "gps",
    "EKF_STATUS_REPORT": "ekf",
    "NAV_CONTROLLER_OUTPUT": "attitude_target",
}


class Autopilot:
    """Facade over a :class:`MavLink` to ArduCopter or PX4.

    ``flavor``: "arducopter", "px4" or None (from the HEARTBEAT's autopilot field).
    ``rates_hz``: message -> rate overrides of :data:`DEFAULT_RATES_HZ` (0 = do not request).
    ``setpoint_rate_hz``: set-point stream rate (default 20 Hz PX4, 4 Hz ArduCopter).
    ``notify(text, severity)``: called for things an operator should see (arming retries...);
    the service wires it to :class:`companion.telemetry.GroundStation.statustext`.
    Start with ``await ap.start(timeout)``; stop with ``await ap.close()`` (the link stays open).
    """

    def __init__(self, link: MavLink, *, flavor: str | Flavor | None = None,
                 rates_hz: Mapping[str, float] | None = None,
                 setpoint_rate_hz: float | None = None,
                 notify: Callable[[str, int], Any] | None = None):
        self.link = link
        self.flavor: Flavor | None = None if flavor is None else Flavor(flavor)
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        if rates_hz:
            unknown = sorted(set(rates_hz) - set(_MSG_IDS))
            if unknown:
                raise VehicleError(f"rates_hz: unknown message type(s) {unknown}")
            self.rates_hz.update(rates_hz)
        self._setpoint_rate_hz = setpoint_rate_hz
        self._notify = notify
        self.telemetry = Telemetry()
        self.mode: str = "UNKNOWN"
        self.armed: bool = False
        self.custom_mode: int | None = None
        self.heartbeat_t: float | None = None
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=200)
        self.interval_results: dict[str, str] = {}
        self.interval_rounds = 0  # how many times the intervals were (re)requested
        self._chunks: dict[int, list[str]] = {}
        self._state_subs: list[Subscription] = []
        self._state_callbacks: list[Callable[[StateChange], Any]] = []
        self._requested: set[str] = set()
        self._target: tuple[np.ndarray, float, np.ndarray | None] | None = None
        self._stream_always = False
        self._keep_available = False
        self.setpoints_sent = 0
        self._tasks: list[asyncio.Task[Any]] = []
        self._sub: Subscription | None = None
        self._first_hb = asyncio.Event()
        self._started = False
        self._closed = False

    # ---- lifecycle ---------------------------------------------------------------------
    async def start(self, timeout: float = 10.0) -> None:
        """Wait (at most ``timeout`` s) for the autopilot's heartbeat, learn the flavour,
        start the telemetry and set-point tasks and request the message intervals."""
        if self._started:
            return
        loop = asyncio.get_running_loop()
        self._sub = self.link.subscribe(_TELEMETRY_TYPES, self._from_autopilot, maxsize=1024)
        self._tasks.append(loop.create_task(self._telemetry_loop(), name="vehicle-telemetry"))
        hb = self.link.autopilot.last_heartbeat if self.link.autopilot else None
        if hb is not None:
            self._on_heartbeat(hb)
        try:
            await asyncio.wait_for(self._first_hb.wait(), timeout)
        except TimeoutError:
            await self.close()
            raise VehicleTimeout(f"no autopilot HEARTBEAT within {timeout:.3g} s") from None
        self._tasks.append(loop.create_task(self._setpoint_loop(), name="vehicle-setpoints"))
        self.link.on_link_change(self._on_link_change)
        self._started = True
        await self.request_message_intervals()
        await self._request_once("HOME_POSITION")
        await self._request_once("GPS_GLOBAL_ORIGIN")

    async def close(self) -> None:
        """Stop the facade's tasks (the link itself stays open)."""
        self._closed = True
        self._target = None
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        self._tasks.clear()
        if self._sub is not None:
            self._sub.close()
        for s in self._state_subs:
            s.close()

    def _from_autopilot(self, m: Any) -> bool:
        ts = self.link.target_system
        return (m.get_srcComponent() == self.link.target_component
                and (ts is None or m.get_srcSystem() == ts))

    # ---- message intervals -------------------------------------------------------------
    async def request_message_intervals(self, timeout: float = 1.0) -> dict[str, str]:
        """SET_MESSAGE_INTERVAL for each message of ``rates_hz`` (rate 0 = skipped).

        Returns (and keeps in ``interval_results``) message -> "ok" or the error; a refused
        interval is reported, never fatal (the autopilot may still stream it by its own
        stream-rate parameters).
        """
        self.interval_rounds += 1
        for name, hz in self.rates_hz.items():
            if hz <= 0 or (name in _ARDUPILOT_ONLY and self.flavor is not Flavor.ARDUCOPTER) \
                    or (name in _PX4_ONLY and self.flavor is not Flavor.PX4):
                continue
            interval_us = round(1e6 / hz)
            try:
                await self.link.command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                             [_MSG_IDS[name], interval_us, 0, 0, 0, 0, 0],
                                             timeout=timeout)
                self.interval_results[name] = "ok"
            except CommandError as exc:
                self.interval_results[name] = str(exc)
                log.warning("SET_MESSAGE_INTERVAL %s refused: %s", name, exc)
        return dict(self.interval_results)

    async def _request_once(self, name: str, timeout: float = 1.0) -> bool:
        try:
            await self.link.command_long(mavlink2.MAV_CMD_REQUEST_MESSAGE, [_MSG_IDS[name]],
                                         timeout=timeout, retries=1)
            return True
        except CommandError as exc:
            log.info("REQUEST_MESSAGE %s: %s", name, exc)
            return False

    def _on_link_change(self, ev: LinkEvent) -> Any:
        if ev.state is LinkState.REGAINED and not self._closed:
            # an autopilot that rebooted forgot our intervals: ask again
            return self._rerequest()
        return None

    async def _rerequest(self) -> None:
        await self.request_message_intervals()
        await self._request_once("HOME_POSITION")

    # ---- telemetry ---------------------------------------------------------------------
    async def _telemetry_loop(self) -> None:
        assert self._sub is not None
        async for m in self._sub:
            try:
                self._update(m)
            except Exception:  # a malformed field must not stop telemetry
                self.link.stats.handler_errors += 1
                log.exception("telemetry update from %s", m.get_type())

    def _update(self, m: Any) -> None:
        t = asyncio.get_running_loop().time()
        mtype = m.get_type()
        tm = self.telemetry
        if mtype == "HEARTBEAT":
            self._on_heartbeat(m)
        elif mtype == "STATUSTEXT":
            self._on_statustext(m, t)
        elif mtype in _RECORD_FIELD:
            setattr(tm, _RECORD_FIELD[mtype], mavlink_to_si(m, t))
        elif mtype == "SYS_STATUS":
            tm.sensors_health = int(m.onboard_control_sensors_health)
            if tm.battery is None or tm.battery.source != "BATTERY_STATUS":
                tm.battery = mavlink_to_si(m, t)
        elif mtype == "EXTENDED_SYS_STATE":
            tm.landed_state = int(m.landed_state)
        elif mtype == "SERVO_OUTPUT_RAW":
            tm.servo_pwm_us, tm.servo_t = mavlink_to_si(m, t), t
        elif mtype == "ATTITUDE_TARGET":
            if not int(m.type_mask) & _ATT_TARGET_ATTITUDE_IGNORE:
                tm.attitude_target = mavlink_to_si(m, t)

    def _on_heartbeat(self, m: Any) -> None:
        if m.get_srcComponent() != self.link.target_component:
            return
        t = asyncio.get_running_loop().time()
        if self.flavor is None:
            if m.autopilot == mavlink2.MAV_AUTOPILOT_PX4:
                self.flavor = Flavor.PX4
            elif m.autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
                self.flavor = Flavor.ARDUCOPTER
            else:
                log.warning("autopilot type %d unknown; assuming ArduCopter", m.autopilot)
                self.flavor = Flavor.ARDUCOPTER
        mode = decode_mode(self.flavor, int(m.base_mode), int(m.custom_mode))
        armed = bool(m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        before_mode, before_armed = self.mode, self.armed
        self.mode, self.armed, self.custom_mode = mode, armed, int(m.custom_mode)
        self.heartbeat_t = t
        first = not self._first_hb.is_set()
        self._first_hb.set()
        if first or (mode == before_mode and armed == before_armed):
            return
        ev = StateChange(t, before_mode, mode, before_armed, armed, self.in_control,
                         requested=(mode in self._requested or mode == before_mode))
        log.info("vehicle %s%s -> %s%s", before_mode, " armed" if before_armed else "",
                 mode, " armed" if armed else "")
        for s in list(self._state_subs):
            s._push(ev)
        for cb in list(self._state_callbacks):
            try:
                r = cb(ev)
                if inspect.isawaitable(r):
                    self.link._spawn(r)
            except Exception:
                self.link.stats.handler_errors += 1
                log.exception("state callback raised")

    def _on_statustext(self, m: Any, t: float) -> None:
        text = m.text if isinstance(m.text, str) else bytes(m.text).decode("ascii", "replace")
        text = text.split("\x00", 1)[0]
        mid = int(getattr(m, "id", 0) or 0)
        if mid == 0:
            self.statustexts.append(StatusText(t, int(m.severity), text))
            return
        # chunked (MAVLink 2 id/chunk_seq): a chunk shorter than 50 chars ends the text
        parts = self._chunks.setdefault(mid, [])
        parts.append(text)
        if len(text) < 50 or len(parts) > 20:
            self.statustexts.append(StatusText(t, int(m.severity), "".join(parts)))
            del self._chunks[mid]

    def subscribe_state(self, maxsize: int = 32) -> Subscription:
        """A queue of :class:`StateChange` (mode / armed), delivered within one heartbeat."""
        sub = Subscription(self.link, None, None, maxsize)
        self._state_subs.append(sub)
        return sub

    def on_state_change(self, callback: Callable[[StateChange], Any]) -> None:
        """Call ``callback(change)`` (sync or async) on every mode / armed change."""
        self._state_callbacks.append(callback)

    @property
    def control_mode(self) -> str:
        """The mode the companion flies in: GUIDED (ArduCopter) or OFFBOARD (PX4)."""
        return _CONTROL_MODE[self._flavor()]

    @property
    def in_control(self) -> bool:
        """The vehicle is in the companion's control mode."""
        return self.flavor is not None and self.mode == _CONTROL_MODE[self.flavor]

    def _flavor(self) -> Flavor:
        if self.flavor is None:
            raise VehicleError("autopilot flavour unknown: call await start() first")
        return self.flavor

    @property
    def target(self) -> tuple[np.ndarray, float, np.ndarray | None] | None:
        """The position target being streamed: (pos_ned m, yaw rad, vel_ned m/s or None),
        or None (no target: takeoff, land, RTL, or not flying)."""
        if self._target is None:
            return None
        pos, yaw, vel = self._target
        return pos.copy(), yaw, None if vel is None else vel.copy()

    def position_ned(self) -> np.ndarray:
        """Latest local NED position (m); raises if none received yet."""
        lp = self.telemetry.local_position
        if lp is None:
            raise VehicleError("no LOCAL_POSITION_NED received yet")
        return lp.pos_ned.copy()

    def attitude_target(self, max_age_s: float | None = None
                        ) -> tuple[float, float, float] | None:
        """The autopilot's latest attitude target (roll rad, pitch rad, reception loop time s),
        ZYX Euler of body FRD in NED, or None if none arrived within ``max_age_s`` (default:
        three periods of the requested rate, at least 0.2 s): a stale target is no reference
        for a pitch error."""
        at = self.telemetry.attitude_target
        if at is None:
            return None
        if max_age_s is None:
            name = "ATTITUDE_TARGET" if self.flavor is Flavor.PX4 else "NAV_CONTROLLER_OUTPUT"
            hz = self.rates_hz.get(name, 0.0)
            max_age_s = max(0.2, 3.0 / hz) if hz > 0 else 1.0
        if asyncio.get_running_loop().time() - at.t > max_age_s:
            return None
        return at.roll, at.pitch, at.t

    def yaw(self) -> float:
        """Latest yaw (rad, from north, clockwise)."""
        att = self.telemetry.attitude
        if att is None:
            raise VehicleError("no ATTITUDE received yet")
        return att.yaw

    # ---- readiness ---------------------------------------------------------------------
    def readiness(self) -> Readiness:
        """Current readiness checks: link, attitude, position, GPS 3D fix, EKF absolute
        position (ArduCopter; PX4: global position valid), home known."""
        tm = self.telemetry
        checks = {
            "link": self.link.is_connected,
            "attitude": tm.attitude is not None,
            "local_position": tm.local_position is not None,
            "global_position": tm.global_position is not None,
            "gps_3d_fix": tm.gps is not None and tm.gps.fix_type >= 3,
            "home": tm.home is not None,
        }
        if self.flavor is Flavor.ARDUCOPTER:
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
            if not r.checks["home"] and loop.time() >= next_home and self.link.is_connected:
                next_home = loop.time() + 2.0
                await self._request_once("HOME_POSITION", timeout=min(1.0, poll_s * 4))
            await asyncio.sleep(min(poll_s, max(0.0, deadline - loop.time())))

    # ---- modes -------------------------------------------------------------------------
    async def set_mode(self, name: str, timeout: float = 3.0) -> None:
        """Switch to mode ``name`` and wait (at most ``timeout`` s) until the HEARTBEAT shows
        it. Raises :class:`ModeChangeError` (refused, or accepted and not shown)."""
        flavor = self._flavor()
        target = canonical_mode(flavor, name)
        if self.mode == target:
            return
        base, p2, p3 = encode_mode(flavor, target, armed=self.armed)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        sub = self.subscribe_state(maxsize=16)
        self._requested.add(target)
        try:
            try:
                await self.link.command_long(mavlink2.MAV_CMD_DO_SET_MODE, [base, p2, p3],
                                             timeout=min(1.0, timeout))
            except CommandUnsupported:
                # old firmware: the SET_MODE message has no ack; the heartbeat tells
                self.link.send(self.link.mav.set_mode_encode(self.link.target_system or 0,
                                                             base, _custom_mode(flavor, target)))
            except CommandError as exc:
                raise ModeChangeError(f"{target} refused by {flavor.value}: {exc}") from exc
            while self.mode != target:
                remaining = deadline - loop.time()
                if remaining <= 0:
                    raise ModeChangeError(
                        f"{target} accepted but the HEARTBEAT still shows {self.mode} after "
                        f"{timeout:.3g} s (RC mode switch or failsafe overriding?)")
                with contextlib.suppress(TimeoutError):
                    await sub.get(remaining)
        finally:
            sub.close()
            self._requested.discard(target)

    async def take_control(self, timeout: float = 5.0) -> None:
        """Enter the companion's control mode, holding the current position.

        PX4: stream a hold set-point for 1 s before switching to OFFBOARD (it refuses the mode
        without a live stream). ArduCopter: switch to GUIDED.
        """
        flavor = self._flavor()
        if self._target is None or not self.in_control:
            # from the pilot's (or AUTO's) hands: hold where the vehicle is now, never fly back
            # to a set-point left over from before a takeover
            self._hold_target()
        if flavor is Flavor.PX4 and not self.in_control:
            self._stream_always = True
            try:
                await asyncio.sleep(1.0)
                await self.set_mode("OFFBOARD", timeout=max(1.0, timeout - 1.0))
            finally:
                self._stream_always = False
        else:
            await self.set_mode(self.control_mode, timeout=timeout)

    def keep_control_available(self, on: bool) -> None:
        """While ``on`` and the pilot (not the companion) flies, keep the companion's control
        mode available to the pilot's mode switch: PX4 refuses OFFBOARD unless a set-point
        stream above 2 Hz is already running, so the set-point task streams a hold set-point
        that follows the vehicle's current position and yaw (switching back holds where the
        pilot left the vehicle). PX4 ignores set-points in every other mode, so this does not
        fight the pilot. ArduCopter's GUIDED needs no stream: nothing is sent there."""
        self._keep_available = bool(on)

    # ---- arming ------------------------------------------------------------------------
    async def arm(self, timeout: float = 30.0, confirm_s: float = 3.0,
                  backoff_s: Sequence[float] = (0.5, 1.0, 2.0, 4.0)) -> None:
        """Arm; retry with backoff while the autopilot refuses (pre-arm checks, EKF not ready)
        until ``timeout`` s; confirmed from the HEARTBEAT (within ``confirm_s`` s of the ack).

        Raises :class:`ArmingError` with the autopilot's STATUSTEXT reasons.
        """
        if self.armed:
            return
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        reasons: list[str] = []
        attempt = 0
        while True:
            attempt += 1
            since = loop.time()
            error = ""
            try:
                await self.link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1, 0])
                if await self._wait_for(lambda: self.armed, min(confirm_s,
                                                                 max(0.1, deadline - loop.time()))):
                    return
                error = "accepted but HEARTBEAT not armed"
            except (CommandDenied, CommandTemporarilyRejected, CommandFailed,
                    CommandTimeout) as exc:
                error = str(exc)
            except CommandUnsupported as exc:
                raise ArmingError(f"arming not supported: {exc}", reasons) from exc
            await asyncio.sleep(0.05)  # let the STATUSTEXT sent with a refusal be processed
            new = [s.text for s in self.statustexts if s.t >= since
                   and s.severity <= mavlink2.MAV_SEVERITY_WARNING]
            for r in new:
                if r not in reasons:
                    reasons.append(r)
            wait = backoff_s[min(attempt - 1, len(backoff_s) - 1)]
            msg = f"arm attempt {attempt} failed ({error})" + (f": {new[-1]}" if new else "")
            self._say(msg, mavlink2.MAV_SEVERITY_WARNING)
            if loop.time() + wait >= deadline:
                raise ArmingError(f"could not arm within {timeout:.3g} s after {attempt} "
                                  f"attempt(s): {error}", reasons)
            await asyncio.sleep(wait)

    async def disarm(self, timeout: float = 3.0, force: bool = False) -> None:
        """Disarm (``force`` = 21196, the MAVLink magic to disarm in flight: emergencies
        only) and confirm from the HEARTBEAT."""
        await self.link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                                     [0, 21196 if force else 0])
        if not await self._wait_for(lambda: not self.armed, timeout):
            raise VehicleTimeout(f"disarm accepted but still armed after {timeout:.3g} s")

    # ---- flight ------------------------------------------------------------------------
    async def takeoff(self, alt_m: float, timeout: float = 60.0, tolerance_m: float = 0.3
                      ) -> None:
        """Take off to ``alt_m`` metres above home and wait until within ``tolerance_m``.

        ArduCopter: GUIDED (confirmed), arm, NAV_TAKEOFF param7 = height above home; then the
        companion holds the climb-out point. PX4: arm, NAV_TAKEOFF param7 = AMSL altitude of
        home + ``alt_m`` (lat/lon/yaw NaN = here); PX4 climbs in AUTO.TAKEOFF and holds in
        AUTO.LOITER (call :meth:`take_control` to fly OFFBOARD afterwards).
        Retries NAV_TAKEOFF with backoff while refused (EKF still converging).
        """
        if not alt_m > 0:
            raise TakeoffError(f"takeoff altitude must be > 0 m, got {alt_m!r}")
        flavor = self._flavor()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        if flavor is Flavor.ARDUCOPTER:
            await self.set_mode("GUIDED", timeout=min(5.0, timeout))
        attempt = 0
        while True:
            attempt += 1
            await self.arm(timeout=max(1.0, deadline - loop.time()))
            try:
                if flavor is Flavor.ARDUCOPTER:
                    # zeros for the unused params, as ArduPilot's own clients send them
                    await self.link.command_long(mavlink2.MAV_CMD_NAV_TAKEOFF,
                                                 [0, 0, 0, 0, 0, 0, alt_m])
                else:
                    home = self.telemetry.home
                    if home is None:
                        raise TakeoffError("PX4 takeoff needs the home position (none yet)")
                    await self.link.command_long(mavlink2.MAV_CMD_NAV_TAKEOFF,
                                                 [None] * 6 + [home.alt_amsl_m + alt_m])
                break
            except (CommandDenied, CommandTemporarilyRejected, CommandFailed,
                    CommandTimeout) as exc:
                wait = min(4.0, 0.5 * 2 ** (attempt - 1))
                self._say(f"takeoff refused ({exc}); retrying in {wait:.1f} s",
                          mavlink2.MAV_SEVERITY_WARNING)
                if loop.time() + wait >= deadline:
                    raise TakeoffError(f"takeoff refused after {attempt} attempt(s): {exc}"
                                       ) from exc
                await asyncio.sleep(wait)
        home_z = self._home_z()

        def reached() -> bool:
            lp = self.telemetry.local_position
            return lp is not None and (home_z - lp.pos_ned[2]) >= alt_m - tolerance_m
        self._requested.update(("AUTO.TAKEOFF", "AUTO.LOITER"))
        try:
            ok = await self._wait_for(reached, max(0.0, deadline - loop.time()),
                                      abort=self._left_takeoff)
        finally:
            self._requested.difference_update(("AUTO.TAKEOFF", "AUTO.LOITER"))
        if not ok:
            if self._left_takeoff():
                raise TakeoffError(f"takeoff interrupted: vehicle now in {self.mode}"
                                   f"{'' if self.armed else ', disarmed'}")
            raise TakeoffError(f"did not reach {alt_m:.2f} m within {timeout:.3g} s "
                               f"(height {home_z - self.position_ned()[2]:.2f} m)")
        if flavor is Flavor.ARDUCOPTER:
            # hold the climb-out point from now on (not during the climb: a position target
            # would replace ArduCopter's takeoff controller)
            p = self.position_ned()
            self._set_target(np.array([p[0], p[1], home_z - alt_m]), self.yaw(), None)

    def _left_takeoff(self) -> bool:
        if not self.armed:
            return True
        if self.flavor is Flavor.ARDUCOPTER:
            return self.mode != "GUIDED"
        return self.mode not in ("AUTO.TAKEOFF", "AUTO.LOITER", "OFFBOARD")

    def _home_z(self) -> float:
        home = self.telemetry.home
        return float(home.pos_ned[2]) if home is not None else 0.0

    def set_position_target(self, pos_ned: Sequence[float], yaw: float,
                            vel_ned: Sequence[float] | None = None) -> None:
        """Track ``pos_ned`` (m, local NED) with heading ``yaw`` (rad) and optional velocity
        feed-forward ``vel_ned`` (m/s); streamed by the set-point task. Requires control."""
        if not self.in_control:
            raise NotInControlError(self.mode, "set a position target")
        self._set_target(np.asarray(pos_ned, float), float(yaw),
                         None if vel_ned is None else np.asarray(vel_ned, float))

    async def goto_local_ned(self, pos_ned: Sequence[float], yaw: float, *,
                             tolerance_m: float = 0.2, speed_tolerance: float = 0.3,
                             timeout: float = 60.0) -> None:
        """Fly to ``pos_ned`` (m, local NED) with heading ``yaw`` (rad); return when within
        ``tolerance_m`` and slower than ``speed_tolerance`` (m/s).

        Raises :class:`NotInControlError` when not (or no longer) in GUIDED / OFFBOARD (the
        pilot took over) and :class:`VehicleTimeout` after ``timeout`` s.
        """
        target = np.asarray(pos_ned, float)
        if target.shape != (3,) or not np.all(np.isfinite(target)) or not math.isfinite(yaw):
            raise VehicleError(f"goto target must be 3 finite NED metres and a finite yaw, got "
                               f"{pos_ned!r}, {yaw!r}")
        self.set_position_target(target, yaw)

        def arrived() -> bool:
            lp = self.telemetry.local_position
            return (lp is not None and float(np.linalg.norm(lp.pos_ned - target)) <= tolerance_m
                    and float(np.linalg.norm(lp.vel_ned)) <= speed_tolerance)
        ok = await self._wait_for(arrived, timeout, abort=lambda: not self.in_control)
        if not self.in_control:
            raise NotInControlError(self.mode, "continue goto")
        if not ok:
            d = float(np.linalg.norm(self.position_ned() - target))
            raise VehicleTimeout(f"goto {target.round(2).tolist()} not reached within "
                                 f"{timeout:.3g} s ({d:.2f} m away)")

    def hold(self) -> None:
        """Hold the current position and yaw (stays in the control mode)."""
        if not self.in_control:
            raise NotInControlError(self.mode, "hold")
        self._hold_target()

    def _hold_target(self) -> None:
        self._set_target(self.position_ned(), self.yaw(), None)

    async def land(self, timeout: float = 5.0) -> None:
        """NAV_LAND here (yaw NaN = keep); confirmed by LAND / AUTO.LAND in the HEARTBEAT."""
        flavor = self._flavor()
        self._target = None
        # param4 (yaw) NaN = keep heading; lat/lon NaN (PX4) / 0 (ArduCopter) = land here
        here = math.nan if flavor is Flavor.PX4 else 0.0
        await self._command_to_mode(mavlink2.MAV_CMD_NAV_LAND,
                                    [0, 0, 0, math.nan, here, here, math.nan if
                                     flavor is Flavor.PX4 else 0.0],
                                    (_LAND_MODE[flavor],), timeout, "land")

    async def rtl(self, timeout: float = 5.0) -> None:
        """NAV_RETURN_TO_LAUNCH; confirmed by RTL / AUTO.RTL in the HEARTBEAT."""
        flavor = self._flavor()
        self._target = None
        await self._command_to_mode(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, [],
                                    _RTL_MODES[flavor], timeout, "RTL")

    async def wait_landed(self, timeout: float) -> None:
        """Wait until the vehicle is on the ground and disarmed (ArduCopter/PX4 disarm after
        landing), at most ``timeout`` s."""
        def landed() -> bool:
            return not self.armed and self.telemetry.landed_state in (
                None, mavlink2.MAV_LANDED_STATE_ON_GROUND, mavlink2.MAV_LANDED_STATE_UNDEFINED)
        if not await self._wait_for(landed, timeout):
            raise VehicleTimeout(f"not landed and disarmed within {timeout:.3g} s")

    async def _command_to_mode(self, command: int, params: Sequence[float | None],
                               modes: Sequence[str], timeout: float, what: str) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        self._requested.update(modes)
        try:
            try:
                await self.link.command_long(command, params, timeout=min(1.0, timeout))
            except CommandError as exc:
                # fall back to the mode itself (e.g. a firmware that refuses the NAV command)
                log.warning("%s command refused (%s); setting mode %s", what, exc, modes[0])
                await self.set_mode(modes[0], timeout=max(0.5, deadline - loop.time()))
                return
            if not await self._wait_for(lambda: self.mode in modes,
                                        max(0.0, deadline - loop.time())):
                raise ModeChangeError(f"{what} accepted but the HEARTBEAT shows {self.mode}")
        finally:
            self._requested.difference_update(modes)

    # ---- set-point stream --------------------------------------------------------------
    def _set_target(self, pos: np.ndarray, yaw: float, vel: np.ndarray | None) -> None:
        self._target = (pos.copy(), yaw, None if vel is None else vel.copy())
        self._send_setpoint()  # now, not at the next tick: the pilot sees no lag

    def _send_setpoint(self) -> None:
        if self._target is None or self.link.target_system is None:
            return
        pos, yaw, vel = self._target
        mask = POSITION_YAW_MASK if vel is None else POSITION_VELOCITY_YAW_MASK
        v = (0.0, 0.0, 0.0) if vel is None else tuple(float(x) for x in vel)
        msg = self.link.mav.set_position_target_local_ned_encode(
            self.link.boot_ms(), self.link.target_system, self.link.target_component,
            mavlink2.MAV_FRAME_LOCAL_NED, mask, float(pos[0]), float(pos[1]), float(pos[2]),
            *v, 0.0, 0.0, 0.0, float(yaw), 0.0)
        with contextlib.suppress(LinkError):
            self.link.send(msg)
            self.setpoints_sent += 1

    async def _setpoint_loop(self) -> None:
        rate = self._setpoint_rate_hz or (20.0 if self.flavor is Flavor.PX4 else 4.0)
        period = 1.0 / rate
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while True:
            # stream only while we fly (or prime OFFBOARD): never fight the pilot's mode
            if self._target is not None and (self.in_control or self._stream_always):
                self._send_setpoint()
            elif (self._keep_available and self.flavor is Flavor.PX4 and self.armed
                  and self.telemetry.local_position is not None
                  and self.telemetry.attitude is not None):
                self._hold_target()  # follows the pilot: sent now, so OFFBOARD stays possible
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))

    # ---- helpers -----------------------------------------------------------------------
    async def _wait_for(self, pred: Callable[[], bool], timeout: float,
                        abort: Callable[[], bool] | None = None, poll_s: float = 0.02) -> bool:
        """Poll ``pred`` on the loop clock until true (True) or timeout / ``abort`` (False)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            if pred():
                return True
            if abort is not None and abort():
                return False
            remaining = deadline - loop.time()
            if remaining <= 0:
                return False
            await asyncio.sleep(min(poll_s, remaining))

    def _say(self, text: str, severity: int) -> None:
        log.warning(text) if severity <= mavlink2.MAV_SEVERITY_WARNING else log.info(text)
        if self._notify is not None:
            try:
                self._notify(text, severity)
            except Exception:
                self.link.stats.handler_errors += 1


# --------------------------------------------------------------------------------------------
# pure functions: mode encodings and unit conversion at the link boundary
# --------------------------------------------------------------------------------------------
def canonical_mode(flavor: Flavor | str, name: str) -> str:
    """The flavour's own name for mode ``name`` (case-insensitive, generic aliases such as
    HOLD, RTL, LAND accepted on both). Raises :class:`VehicleError` for an unknown mode."""
    flavor = Flavor(flavor)
    key = name.strip().upper()
    key = _ALIASES[flavor].get(key, key)
    table = ARDUCOPTER_MODES if flavor is Flavor.ARDUCOPTER else PX4_MODES
    if key not in table:
        raise VehicleError(f"unknown {flavor.value} mode {name!r}; known: "
                           f"{', '.join(sorted(table))}")
    return key


def encode_mode(flavor: Flavor | str, name: str, armed: bool = False
                ) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params (base_mode, custom main / mode, custom sub) for ``name``.

    base_mode = CUSTOM_MODE_ENABLED (| SAFETY_ARMED when armed, as MAVSDK sends: 129).
    ArduCopter: param2 = mode number. PX4: param2 = main mode, param3 = sub mode.
    """
    flavor = Flavor(flavor)
    key = canonical_mode(flavor, name)
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    if flavor is Flavor.ARDUCOPTER:
        return float(base), float(ARDUCOPTER_MODES[key]), 0.0
    main, sub = PX4_MODES[key]
    return float(base), float(main), float(sub)


def _custom_mode(flavor: Flavor, key: str) -> int:
    if flavor is Flavor.ARDUCOPTER:
        return ARDUCOPTER_MODES[key]
    main, sub = PX4_MODES[key]
    return (main << 16) | (sub << 24)


_ARDU_NAMES = {v: k for k, v in ARDUCOPTER_MODES.items()}
_PX4_NAMES = {v: k for k, v in PX4_MODES.items()}


def decode_mode(flavor: Flavor | str, base_mode: int, custom_mode: int) -> str:
    """Mode name from a HEARTBEAT: ArduCopter custom_mode = mode number; PX4 custom_mode =
    (main << 16) | (sub << 24). Unknown values give ``MODE_<custom_mode>``."""
    flavor = Flavor(flavor)
    if not base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"MODE_{custom_mode}"
    if flavor is Flavor.ARDUCOPTER:
        return _ARDU_NAMES.get(custom_mode, f"MODE_{custom_mode}")
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    if main != 4:
        sub = 0  # only AUTO has sub modes
    return _PX4_NAMES.get((main, sub), f"MODE_{custom_mode}")


def mavlink_to_si(m: Any, t: float) -> Any:
    """Convert one telemetry message to its SI record (the only place MAVLink units enter).

    ATTITUDE (rad, rad/s) -> :class:`Attitude`; LOCAL_POSITION_NED (m, m/s) ->
    :class:`LocalPosition`; GLOBAL_POSITION_INT (degE7, mm, cm/s, cdeg) ->
    :class:`GlobalPosition`; HOME_POSITION (degE7, mm, local m) -> :class:`Home`;
    GPS_GLOBAL_ORIGIN -> :class:`Origin`; BATTERY_STATUS / SYS_STATUS (mV, cA, %) ->
    :class:`Battery`; GPS_RAW_INT (eph cm) -> :class:`GpsInfo`; EKF_STATUS_REPORT ->
    :class:`EkfStatus`; NAV_CONTROLLER_OUTPUT (nav_roll, nav_pitch, nav_bearing deg) and
    ATTITUDE_TARGET (quaternion) -> :class:`AttitudeTarget`. ``t``: loop time (s) of
    reception.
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
        return GpsInfo(t, int(m.fix_type), int(m.satellites_visible),
                       None if m.eph == 65535 else m.eph * 1e-2)
    if mt == "EKF_STATUS_REPORT":
        flags = int(m.flags)
        return EkfStatus(t, flags, bool(flags & mavlink2.EKF_POS_HORIZ_ABS),
                         bool(flags & mavlink2.EKF_CONST_POS_MODE))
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


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Unit quaternion (w, x, y, z; MAVLink's order, body FRD to NED) -> ZYX Euler (roll,
    pitch, yaw; rad). Not normalised on input: divided by its norm here."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0 or not math.isfinite(n):
        raise ValueError(f"not a rotation quaternion: {(w, x, y, z)!r}")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(max(2 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


_MSG_IDS: dict[str, int] = {cls.msgname: mid for mid, cls in mavlink2.mavlink_map.items()}

