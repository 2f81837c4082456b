"""The autopilot as the service sees it (:class:`~companion.contracts.VehicleView`), over the
MAVLink facade :class:`companion.vehicle.Autopilot` and its link."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable

import numpy as np

from companion.accuracy import PositionAccuracy, position_accuracy
from companion.contracts import Attitude, AttitudeTarget, BatterySample, HoverSetpoint
from companion.link import LinkError, Subscription, mavlink2
from companion.telemetry import GroundStation
from companion.vehicle import Autopilot, NotInControlError, VehicleError
from mission.geodesy import mission_ned_to_autopilot_ned

__all__ = ["AutopilotVehicle"]


class AutopilotVehicle:
    """:class:`~companion.contracts.VehicleView` over :class:`companion.vehicle.Autopilot`.

    Adds what the service needs beyond the facade: the mission-to-autopilot frame mapping
    (through the autopilot's GPS_GLOBAL_ORIGIN, else HOME_POSITION), the motor outputs from
    SERVO_OUTPUT_RAW for the motor-imbalance metric, and STATUSTEXT / NAMED_VALUE_FLOAT out
    (through the ground-station sender when there is one, else straight on the link).
    """

    def __init__(self, ap: Autopilot, mission_origin: tuple[float, float, float], *,
                 rotors: int = 6, ground: GroundStation | None = None):
        self.ap = ap
        self.link = ap.link
        self.mission_origin = (float(mission_origin[0]), float(mission_origin[1]),
                               float(mission_origin[2]))
        self.rotors = int(rotors)
        self.ground = ground
        self._motors: np.ndarray | None = None
        self._origin: tuple[float, float, float] | None = None
        self._task: asyncio.Task[None] | None = None
        self._sub: Subscription | None = None
        # awaited at the end of wait_ready, before any take-off (companion.altitude's check)
        self.before_arming: Callable[[], Awaitable[object]] | None = None
        # set by the service: a set-point the altitude floor refused (companion.altitude)
        self.on_floor_violation: Callable[[str], None] | None = None

    async def start(self) -> None:
        """Subscribe to SERVO_OUTPUT_RAW and ask for it at 10 Hz (best effort)."""
        sub = self.link.subscribe("SERVO_OUTPUT_RAW", maxsize=64)
        self._sub = sub
        self._task = asyncio.create_task(self._motor_reader(sub), name="motor-outputs")
        try:
            await self.link.command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                         [mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 1e5],
                                         timeout=1.0)
        except LinkError:
            pass  # no motor outputs: the imbalance column stays NaN

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except (asyncio.CancelledError, Exception):
                pass
        if self._sub is not None:
            self._sub.close()

    async def _motor_reader(self, sub: Subscription) -> None:
        while True:
            fields = (await sub.get()).to_dict()
            self._motors = np.asarray([fields.get(f"servo{i + 1}_raw", 0)
                                       for i in range(self.rotors)], dtype=float)

    # ---- state ---------------------------------------------------------------------------
    @property
    def link_ok(self) -> bool:
        return bool(self.link.is_connected)

    @property
    def in_control(self) -> bool:
        return bool(self.ap.in_control) and self.link_ok

    def landed(self) -> bool:
        return not self.ap.armed

    def position(self) -> np.ndarray | None:
        lp = self.ap.telemetry.local_position
        return None if lp is None else np.asarray(lp.pos_ned, dtype=float)

    def velocity(self) -> np.ndarray | None:
        lp = self.ap.telemetry.local_position
        return None if lp is None else np.asarray(lp.vel_ned, dtype=float)

    def setpoint(self) -> HoverSetpoint | None:
        t = self.ap.target
        return None if t is None else HoverSetpoint(np.asarray(t[0], dtype=float), float(t[1]))

    def position_accuracy(self) -> float | None:
        """Horizontal 1-sigma accuracy, m (None = unknown): companion.accuracy's rules."""
        return self.position_accuracy_detail().value_m

    def position_accuracy_detail(self) -> PositionAccuracy:
        """The value, the field it came from and the fix (companion.accuracy)."""
        tm = self.ap.telemetry
        return position_accuracy(tm.gps, tm.estimator)

    def attitude(self) -> Attitude | None:
        """Latest ATTITUDE (rad; yaw from north, clockwise), None before any."""
        a = self.ap.telemetry.attitude
        return None if a is None else Attitude(float(a.t), float(a.roll), float(a.pitch),
                                                float(a.yaw), float(a.pitchspeed))

    def attitude_target(self) -> AttitudeTarget | None:
        """The autopilot's attitude-controller target (roll, pitch; rad, ZYX Euler of body FRD
        in NED) from NAV_CONTROLLER_OUTPUT (ArduCopter) / ATTITUDE_TARGET (PX4), None when none
        is fresh (the facade's staleness bound: three periods of the requested rate)."""
        tgt = self.ap.attitude_target()
        return None if tgt is None else AttitudeTarget(float(tgt[2]), float(tgt[0]),
                                                       float(tgt[1]))

    def battery(self) -> BatterySample | None:
        b = self.ap.telemetry.battery
        if b is None or b.current_a is None:
            return None
        return BatterySample(float(b.voltage_v), float(b.current_a))

    def battery_remaining(self) -> float | None:
        b = self.ap.telemetry.battery
        return None if b is None or b.remaining is None else float(b.remaining)

    def motor_imbalance(self) -> float:
        """(max - min) / mean of the rotor PWM above idle (1000 us), NaN if unknown."""
        m = self._motors
        if m is None or m.size == 0:
            return math.nan
        x = m - 1000.0
        mean = float(np.mean(x))
        return float((np.max(x) - np.min(x)) / mean) if mean > 1.0 else math.nan

    def to_local(self, mission_ned: np.ndarray) -> np.ndarray:
        """Mission-local NED (m) into the autopilot's local NED (mission.geodesy)."""
        o = self._autopilot_origin()
        return np.asarray(mission_ned_to_autopilot_ned(np.asarray(mission_ned, float),
                                                       self.mission_origin, o), dtype=float)

    def _autopilot_origin(self) -> tuple[float, float, float]:
        if self._origin is None:
            tm = self.ap.telemetry
            src = tm.origin if tm.origin is not None else tm.home
            if src is None:
                raise VehicleError("the autopilot reported no GPS_GLOBAL_ORIGIN or "
                                   "HOME_POSITION: cannot map the mission into its frame")
            self._origin = (float(src.lat_deg), float(src.lon_deg), float(src.alt_amsl_m))
        return self._origin

    # ---- actions -------------------------------------------------------------------------
    async def wait_ready(self, timeout: float) -> None:
        await self.ap.wait_ready(timeout)
        loop = asyncio.get_running_loop()
        t_end = loop.time() + timeout
        while self.ap.telemetry.origin is None and self.ap.telemetry.home is None:
            if loop.time() > t_end:
                break
            await asyncio.sleep(0.2)
        if self.before_arming is not None:
            await self.before_arming()

    async def takeoff(self, alt_m: float, timeout: float) -> None:
        await self.ap.takeoff(alt_m, timeout=timeout)
        if not self.ap.in_control:
            await self.ap.take_control()

    def keep_control_available(self, on: bool) -> None:
        """While paused: keep the pilot's switch back to OFFBOARD possible (PX4 hold stream)."""
        self.ap.keep_control_available(on)

    async def goto(self, sp: HoverSetpoint) -> None:
        try:
            self.ap.set_position_target(np.asarray(sp.ned, float), float(sp.yaw))
        except NotInControlError:
            pass  # the pilot has it; the supervisor pauses the mission

    async def rtl(self) -> None:
        await self.ap.rtl()

    async def land(self) -> None:
        await self.ap.land()

    def statustext(self, text: str, severity: int) -> None:
        if self.ground is not None:
            self.ground.statustext(text, severity)
            return
        try:
            self.link.send(self.link.mav.statustext_encode(severity, text[:50].encode()))
        except LinkError:
            pass

    def named_value(self, name: str, value: float) -> None:
        if self.ground is not None:
            self.ground.named_value(name, value)
            return
        try:
            self.link.send(self.link.mav.named_value_float_encode(
                self.link.boot_ms(), name[:10].encode(), float(value)))
        except LinkError:
            pass
