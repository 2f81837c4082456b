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
from mission.motors import (
    ARDUCOPTER_DEFAULT,
    LINEAR,
    MotorCurveError,
    ThrustCurve,
    front_rear_differential,
    rotor_x,
)

__all__ = ["AutopilotVehicle"]


class AutopilotVehicle:
    """:class:`~companion.contracts.VehicleView` over :class:`companion.vehicle.Autopilot`.

    Adds what the service needs beyond the facade: the mission-to-autopilot frame mapping
    (through the autopilot's GPS_GLOBAL_ORIGIN, else HOME_POSITION), the motor outputs from
    SERVO_OUTPUT_RAW for the motor metrics — the front-rear thrust differential η
    (:meth:`motor_eta`, the feedback law's witness) through the airframe's motor layout and the
    autopilot's thrust curve (ArduCopter's MOT_THST_EXPO, MOT_SPIN_MIN/MAX, MOT_PWM_MIN/MAX read
    at start; ``mission.motors``) — and STATUSTEXT / NAMED_VALUE_FLOAT out (through the
    ground-station sender when there is one, else straight on the link).
    """

    def __init__(self, ap: Autopilot, mission_origin: tuple[float, float, float], *,
                 rotors: int = 6, ground: GroundStation | None = None,
                 arm_length_m: float = 0.275):
        self.ap = ap
        self.link = ap.link
        self.mission_origin = (float(mission_origin[0]), float(mission_origin[1]),
                               float(mission_origin[2]))
        self.rotors = int(rotors)
        self.ground = ground
        self._motors: np.ndarray | None = None
        self._thrust: np.ndarray | None = None
        self._motors_t = -math.inf
        # (thrust array, value) of motor_imbalance / motor_eta for the latest thrust array
        self._imbalance_of: tuple[np.ndarray, float] | None = None
        self._eta_of: tuple[np.ndarray, float] | None = None
        self.arm_length_m = float(arm_length_m)
        self._rotor_x = rotor_x(self.arm_length_m)[:self.rotors]
        #: the PWM -> thrust map in use and where it came from ("autopilot" / "defaults")
        self.thrust_curve: ThrustCurve = ARDUCOPTER_DEFAULT
        self.thrust_curve_source = "defaults"
        self._origin: tuple[float, float, float] | None = None
        self._task: asyncio.Task[None] | None = None
        self._sub: Subscription | None = None
        # awaited at the end of wait_ready, before any take-off (companion.altitude's check)
        self.before_arming: Callable[[], Awaitable[object]] | None = None
        # set by the service: a set-point the altitude floor refused (companion.altitude)
        self.on_floor_violation: Callable[[str], None] | None = None

    #: the thrust-curve parameters of ArduCopter, in ThrustCurve's field order
    CURVE_PARAMS = ("MOT_THST_EXPO", "MOT_SPIN_MIN", "MOT_SPIN_MAX", "MOT_PWM_MIN",
                    "MOT_PWM_MAX")
    #: a SERVO_OUTPUT_RAW older than this (s) is no witness (10 Hz asked for)
    MOTOR_STALE_S = 0.5

    async def start(self) -> None:
        """Subscribe to SERVO_OUTPUT_RAW and ask for it at 10 Hz (best effort); read the
        thrust curve's parameters (ArduCopter; PX4's default THR_MDL_FAC = 0 is linear)."""
        await self.read_thrust_curve()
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

    async def read_thrust_curve(self, timeout: float = 1.0) -> ThrustCurve:
        """The autopilot's thrust curve (ArduCopter's MOT_* parameters, each read with a
        ``timeout``); PX4: linear over 1000-2000 µs; any parameter unanswered or out of range:
        ArduCopter's defaults (``thrust_curve_source`` says which)."""
        from companion.vehicle.modes import Flavor

        if self.ap.flavor is Flavor.PX4:
            self.thrust_curve, self.thrust_curve_source = LINEAR, "px4-linear"
            return self.thrust_curve
        try:
            vals = [await self.ap.get_param(n, timeout=timeout, retries=1)
                    for n in self.CURVE_PARAMS]
            self.thrust_curve = ThrustCurve(*vals)
            self.thrust_curve_source = "autopilot"
        except (TimeoutError, VehicleError, LinkError, MotorCurveError):
            self.thrust_curve, self.thrust_curve_source = ARDUCOPTER_DEFAULT, "defaults"
        return self.thrust_curve

    async def _motor_reader(self, sub: Subscription) -> None:
        loop = asyncio.get_running_loop()
        while True:
            fields = (await sub.get()).to_dict()
            self._motors = np.asarray([fields.get(f"servo{i + 1}_raw", 0)
                                       for i in range(self.rotors)], dtype=float)
            self._thrust = self.thrust_curve.thrust(self._motors)
            self._motors_t = loop.time()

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
        """(max - min) / mean of the rotor thrusts (from their PWM through the thrust curve),
        NaN if unknown or the rotors are idle."""
        f = self._thrust
        if f is None or f.size == 0:
            return math.nan
        # the control loop asks at 50 Hz for a value that changes at 10 Hz: kept per array
        # (every SERVO_OUTPUT_RAW makes a new one)
        c = self._imbalance_of
        if c is not None and c[0] is f:
            return c[1]
        mean = float(np.mean(f))
        v = float((np.max(f) - np.min(f)) / mean) if mean > 1e-3 else math.nan
        self._imbalance_of = (f, v)
        return v

    def motor_eta(self) -> float:
        """η = Σ x_i f_i / (R Σ f_i), the signed front-rear thrust differential of the latest
        SERVO_OUTPUT_RAW (+ = front rotors harder: a nose-up torque, the CoG is forward);
        NaN without a fresh one or with the rotors idle."""
        f = self._thrust
        if f is None or f.size != self._rotor_x.size:
            return math.nan
        if asyncio.get_running_loop().time() - self._motors_t > self.MOTOR_STALE_S:
            return math.nan
        c = self._eta_of
        if c is not None and c[0] is f:
            return c[1]
        v = (math.nan if float(np.sum(f)) < 1e-3
             else float(front_rear_differential(f, self._rotor_x, self.arm_length_m)))
        self._eta_of = (f, v)
        return v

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
