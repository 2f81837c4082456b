"""The autopilot as the service sees it (:class:`~companion.contracts.VehicleView`), over the
MAVLink facade :class:`companion.vehicle.Autopilot` and its link."""

from __future__ import annotations

import asyncio
import logging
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
    HEXA_X_MOTORS,
    MotorCurveError,
    MotorLayout,
    MotorLayoutError,
    ThrustCurve,
    ardupilot_motor_layout,
    px4_motor_layout,
    rotor_x,
)

__all__ = ["AutopilotVehicle"]

log = logging.getLogger(__name__)


class AutopilotVehicle:
    """:class:`~companion.contracts.VehicleView` over :class:`companion.vehicle.Autopilot`.

    Adds what the service needs beyond the facade: the mission-to-autopilot frame mapping
    (through the autopilot's GPS_GLOBAL_ORIGIN, else HOME_POSITION), the motor outputs from
    SERVO_OUTPUT_RAW for the motor metrics — the front-rear thrust differential η
    (:meth:`motor_eta`, the feedback law's witness) through the autopilot's motor layout and
    thrust curve, both read from its parameters at start (``mission.motors``; ArduCopter:
    FRAME_CLASS / FRAME_TYPE, SERVOn_FUNCTION, MOT_THST_EXPO, MOT_SPIN_MIN/MAX, MOT_PWM_MIN/MAX;
    PX4: CA_ROTOR_COUNT, CA_ROTORi_PX, PWM_MAIN_FUNCn, THR_MDL_FAC, PWM_MAIN_MINn/MAXn) — and
    STATUSTEXT / NAMED_VALUE_FLOAT out (through the ground-station sender when there is one,
    else straight on the link).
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
        #: which SERVO_OUTPUT_RAW channel drives which rotor, where it sits (None: unknown,
        #: so no η); until read, ArduPilot's hexa-X on channels 1-6
        self.motor_layout: MotorLayout | None = MotorLayout(
            tuple(range(len(HEXA_X_MOTORS))), tuple(float(v) for v in rotor_x(arm_length_m)),
            self.arm_length_m, "defaults")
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
        """Read the motor layout and thrust curve (:meth:`read_motor_model`), subscribe to
        SERVO_OUTPUT_RAW and ask for it at 10 Hz (best effort)."""
        await self.read_motor_model()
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

    async def _params(self, names: list[str], timeout: float) -> dict[str, float | None]:
        """The values of ``names``, read at once (None: not answered)."""
        async def one(n: str) -> float | None:
            try:
                return await self.ap.get_param(n, timeout=timeout, retries=1)
            except (TimeoutError, VehicleError, LinkError):
                return None
        vals = await asyncio.gather(*(one(n) for n in names))
        return dict(zip(names, vals))

    async def read_motor_model(self, timeout: float = 1.0) -> None:
        """Read the autopilot's motor layout and thrust curve (class docstring; each parameter
        read with a ``timeout``, all at once). ``thrust_curve_source`` says "autopilot" or
        "defaults" (ArduCopter's, any curve parameter unanswered or out of range);
        ``motor_layout`` is None when the layout cannot be known (a frame other than hexa-X,
        a PX4 without control allocation's CA_ROTOR_*, a motor count other than the
        airframe's): then η is NaN, said once in the log."""
        from companion.vehicle.modes import Flavor

        try:
            if self.ap.flavor is Flavor.PX4:
                await self._read_px4_motors(timeout)
            else:
                await self._read_ardupilot_motors(timeout)
        except MotorLayoutError as exc:
            self.motor_layout = None
            log.warning("no motor witness (η): %s", exc)
            return
        lay = self.motor_layout
        if lay is not None and len(lay.channels) != self.rotors:
            log.warning("no motor witness (η): the autopilot drives %d rotors, the airframe "
                        "has %d", len(lay.channels), self.rotors)
            self.motor_layout = None

    async def _read_ardupilot_motors(self, timeout: float) -> None:
        funcs = [f"SERVO{n}_FUNCTION" for n in range(1, 9)]
        v = await self._params([*self.CURVE_PARAMS, "FRAME_CLASS", "FRAME_TYPE", *funcs],
                               timeout)
        curve = [v[n] for n in self.CURVE_PARAMS]
        try:
            if any(c is None for c in curve):
                raise MotorCurveError("not all answered")
            self.thrust_curve = ThrustCurve(*(float(c) for c in curve if c is not None))
            self.thrust_curve_source = "autopilot"
        except MotorCurveError:
            self.thrust_curve, self.thrust_curve_source = ARDUCOPTER_DEFAULT, "defaults"
        fc, ft = v["FRAME_CLASS"], v["FRAME_TYPE"]
        if fc is None or ft is None:
            return                      # not answered: keep the hexa-X default
        self.motor_layout = ardupilot_motor_layout(
            int(fc), int(ft), [None if v[n] is None else int(v[n] or 0) for n in funcs],
            self.arm_length_m)

    async def _read_px4_motors(self, timeout: float) -> None:
        funcs = [f"PWM_MAIN_FUNC{n}" for n in range(1, 9)]
        v = await self._params(["CA_ROTOR_COUNT", "THR_MDL_FAC", *funcs], timeout)
        count = v["CA_ROTOR_COUNT"]
        if count is None:
            raise MotorLayoutError("PX4 answered no CA_ROTOR_COUNT (control allocation, "
                                   "v1.13 and later, says where its rotors are)")
        n = int(count)
        pos = [f"CA_ROTOR{i}_P{a}" for i in range(n) for a in "XY"]
        p = await self._params(pos, timeout)
        if any(p[k] is None for k in pos):
            raise MotorLayoutError(f"PX4 did not answer {[k for k in pos if p[k] is None]}")
        lay = px4_motor_layout([float(p[f"CA_ROTOR{i}_PX"] or 0.0) for i in range(n)],
                               [float(p[f"CA_ROTOR{i}_PY"] or 0.0) for i in range(n)],
                               [None if v[k] is None else int(v[k] or 0) for k in funcs],
                               self.arm_length_m)
        self.motor_layout = lay
        ch = lay.channels[0] + 1
        pwm = await self._params([f"PWM_MAIN_MIN{ch}", f"PWM_MAIN_MAX{ch}"], timeout)
        fac = v["THR_MDL_FAC"]
        lo, hi = pwm[f"PWM_MAIN_MIN{ch}"], pwm[f"PWM_MAIN_MAX{ch}"]
        try:
            # no PWM_MAIN_MIN/MAX (SIH's pwm_out_sim): its fixed 1000 / 2000 µs
            self.thrust_curve = ThrustCurve(0.0 if fac is None else float(fac), 0.0, 1.0,
                                            1000.0 if lo is None else float(lo),
                                            2000.0 if hi is None else float(hi))
            self.thrust_curve_source = ("px4-linear" if not fac else "px4") + (
                "" if lo is not None and hi is not None else "-sim-pwm")
        except MotorCurveError as exc:
            raise MotorLayoutError(f"PX4 thrust model out of range: {exc}") from exc

    def motor_witness_info(self) -> dict[str, str | list[int] | list[float] | None]:
        """Where the η witness's layout and thrust curve came from (for the summary)."""
        lay = self.motor_layout
        return {"layout": None if lay is None else lay.source,
                "channels": None if lay is None else [c + 1 for c in lay.channels],
                "x": None if lay is None else [round(x / lay.radius, 4) for x in lay.x],
                "thrust_curve": self.thrust_curve_source}

    async def _motor_reader(self, sub: Subscription) -> None:
        loop = asyncio.get_running_loop()
        while True:
            fields = (await sub.get()).to_dict()
            lay = self.motor_layout
            chans = lay.channels if lay is not None else range(self.rotors)
            self._motors = np.asarray([fields.get(f"servo{c + 1}_raw", 0) for c in chans],
                                      dtype=float)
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
        f, lay = self._thrust, self.motor_layout
        if f is None or lay is None or f.size != len(lay.x):
            return math.nan
        if asyncio.get_running_loop().time() - self._motors_t > self.MOTOR_STALE_S:
            return math.nan
        c = self._eta_of
        if c is not None and c[0] is f:
            return c[1]
        v = math.nan if float(np.sum(f)) < 1e-3 else lay.eta(f)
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
