"""What the companion needs from the machine's devices, and nothing more.

Each device is a small :class:`typing.Protocol`. Two backends implement them: ``hardware.pi``
(gpiozero / pigpio / Adafruit libraries on the Raspberry Pi, imported lazily) and the simulated
machine in ``sim_bridge`` (driven by its plant). Units are SI (DESIGN.md): angles in rad, positions
in m, rates in rad/s and m/s, time in s.

Angles of the joint servos are the **link angles** q_1, q_2 of the paper's equations in frame F_M
(x forward, z down, measured from +x towards +z; MODEL-NOTES.md), not the servo horn angle of
section VI (q_servo = π − q_link); the driver's calibration maps one to the other.

Timestamps are seconds on the clock the backend was given (``time.monotonic`` on hardware, the
simulation clock in sim), which is the clock of the service's event loop.

Every device has ``close()``: it leaves the device safe (servos hold their last angle, slider motor
off, brush off) and may be called more than once, also from ``finally`` blocks on cancellation.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

from mission.errors import PanelsweepError

__all__ = [
    "MAX_STEP_DT_S",
    "SERVO_SPEED_RAD_S",
    "SLIDER_HOMING_BACKOFF_M",
    "SLIDER_HOMING_DUTY",
    "SLIDER_HOMING_POLL_S",
    "SLIDER_STALL_MIN_DUTY",
    "SLIDER_STALL_TIMEOUT_S",
    "Brush",
    "DeviceFault",
    "DeviceFaultKind",
    "HardwareError",
    "HardwareSet",
    "HolderSample",
    "HolderTravel",
    "HomingError",
    "Imu",
    "ImuSample",
    "JointServo",
    "RangeSample",
    "Rangefinder",
    "RateLimitedCommand",
    "Slider",
    "SliderLogic",
    "SliderStatus",
    "checked_command",
    "closing_all",
    "holder_force",
    "rate_limit_step",
    "stall_fault",
    "stall_timer_restarts",
]

# Behaviour defaults every backend shares (the Pi config's defaults in hardware.config; the sim
# backend uses them too, so a simulated machine homes and stalls as the real one would). SI.
SERVO_SPEED_RAD_S = math.pi / 3
"""Default joint servo rate limit, rad/s (60 °/s)."""
SLIDER_HOMING_DUTY = 0.6
"""Duty magnitude the slider homes with (towards the start switch), in (0, 1]."""
SLIDER_HOMING_BACKOFF_M = 0.005
"""How far homing backs off the start switch, m."""
SLIDER_HOMING_POLL_S = 0.002
"""Poll period of the slider's homing loop, s."""
SLIDER_STALL_TIMEOUT_S = 0.4
"""A slider driven at ≥ SLIDER_STALL_MIN_DUTY with no encoder count this long has stalled, s."""
SLIDER_STALL_MIN_DUTY = 0.25
"""Smallest duty magnitude the stall detector treats as "driven"."""


class HardwareError(PanelsweepError):
    """A device cannot be used (missing library, bad pin map, no such bus)."""


class DeviceFaultKind(StrEnum):
    """What went wrong with a device in use (:attr:`DeviceFault.kind`); the companion's
    supervisor maps every kind onto a reaction (``companion.supervisor``)."""

    STALL = "stall"                    # driven, no encoder count: a jam or a lost encoder
    JAM = "jam"
    ENCODER_DROPOUT = "encoder_dropout"
    LIMIT_SWITCH = "limit_switch"
    SERVO_WRITE = "servo output write failed"
    I2C_READ = "I2C read failed"
    HOMING_CLOSED = "closed while homing"
    HOMING_STALLED = "stalled while homing"
    HOMING_REVERSED = "encoder counts against the drive"
    HOMING_TIMEOUT = "homing timeout"


class DeviceFault(HardwareError):
    """A device misbehaved while in use (encoder dropout, stall, unexpected limit switch)."""

    def __init__(self, device: str, kind: DeviceFaultKind, detail: str = ""):
        self.device = device
        self.kind = kind
        self.detail = detail
        super().__init__(f"{device}: {kind}" + (f" ({detail})" if detail else ""))


class HomingError(DeviceFault):
    """Homing did not find the start switch in time."""


@dataclass(frozen=True, slots=True)
class ImuSample:
    """Attitude and body rates. Angles rad (roll φ, pitch θ nose-up positive, yaw ψ from north,
    clockwise), rates rad/s in the body frame (FRD), ``t`` seconds on the backend's clock."""

    t: float
    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    calibrated: bool = True


@dataclass(frozen=True, slots=True)
class SliderStatus:
    """One reading of the slider: counterweight position d_c (m, from the slider start, eq 1),
    raw encoder count, limit switches, the duty last commanded."""

    t: float
    position_m: float
    counts: int
    at_start: bool
    at_end: bool
    duty: float
    homed: bool


@runtime_checkable
class JointServo(Protocol):
    """One active joint (q_1 or q_2)."""

    name: str

    def set_angle(self, q_rad: float) -> float:
        """Command link angle q (rad); clamped to the joint range. Returns the angle commanded."""
        ...

    def set_speed_limit(self, rad_s: float) -> None:
        """Limit how fast the commanded angle moves towards a new set-point (rad/s, > 0)."""
        ...

    def commanded_angle(self) -> float:
        """The link angle (rad) currently commanded (servos report no position)."""
        ...

    def close(self) -> None:
        """Stop taking set-points; the servo holds its last angle. Idempotent."""
        ...


@runtime_checkable
class Slider(Protocol):
    """The counterweight slider: DC motor on an H-bridge, quadrature encoder, two limit switches."""

    name: str

    def drive(self, duty: float) -> None:
        """Signed duty in [-1, 1]; positive moves the counterweight away from the start (d_c up).
        A limit switch in the direction of motion forces the duty to 0."""
        ...

    def status(self) -> SliderStatus:
        """One reading: position d_c (m), counts, switches, the duty applied, homed."""
        ...

    async def home(self, timeout_s: float = 60.0) -> None:
        """Drive to the start switch, zero the encoder at d_c = L_c/2 (eq 4), back off.
        Raises :class:`HomingError` on timeout; leaves the motor off whatever happens."""
        ...

    def clear_fault(self) -> None:
        """Forget a latched :class:`DeviceFault` (the operator / companion re-enables the
        motor); a fault still present is found again at once."""
        ...

    def close(self) -> None:
        """Motor off, then release the device. Idempotent."""
        ...


@runtime_checkable
class Imu(Protocol):
    """Attitude source (the BNO055, or the autopilot's ATTITUDE message)."""

    name: str

    def read(self) -> ImuSample | None:
        """The latest sample, or ``None`` if none has arrived yet."""
        ...

    def close(self) -> None:
        """Release the sensor. Idempotent."""
        ...


@dataclass(frozen=True, slots=True)
class RangeSample:
    """One rangefinder reading (issue 17): ``range_m`` along the sensor's axis, m, or None
    (no target, out of range, a bad range status); ``t`` seconds on the backend's clock."""

    t: float
    range_m: float | None


@runtime_checkable
class Rangefinder(Protocol):
    """A distance sensor: the arm's ToF part (on the arm plane, looking along the brush's
    approach direction) or the autopilot's own (DISTANCE_SENSOR)."""

    name: str
    min_range_m: float
    max_range_m: float

    def read(self) -> RangeSample | None:
        """The newest reading, or ``None`` if none has arrived since the last call."""
        ...

    def close(self) -> None:
        """Stop ranging and release the device. Idempotent."""
        ...


@dataclass(frozen=True, slots=True)
class HolderSample:
    """One reading of the spring-loaded brush holder (issue 17): ``compression_m`` from its
    free length (0) to its full travel, m; ``force_n`` the contact force it stands for
    (:func:`holder_force`), N; ``valid`` False when the sensor's signal is implausible (a
    broken wire: outside the calibrated span by more than its tolerance)."""

    t: float
    compression_m: float
    force_n: float
    valid: bool = True


@runtime_checkable
class HolderTravel(Protocol):
    """The travel sensor on the brush holder: its compression is the contact force."""

    name: str
    travel_m: float

    def read(self) -> HolderSample:
        """One reading now."""
        ...

    def close(self) -> None:
        """Release the device. Idempotent."""
        ...


def holder_force(compression_m: float, stiffness_n_m: float, preload_n: float = 0.0) -> float:
    """Contact force (N) of a spring holder compressed by ``compression_m`` (m) from its free
    length: the preload, then Hooke's law (0 with no compression: the brush is off the panel)."""
    if compression_m <= 0:
        return 0.0
    return preload_n + stiffness_n_m * compression_m


@runtime_checkable
class Brush(Protocol):
    """The spinning brush motor."""

    name: str

    def set_duty(self, duty: float) -> None:
        """Duty in [0, 1] (a relay backend treats > 0 as on)."""
        ...

    def duty(self) -> float:
        """The duty applied, in [0, 1]."""
        ...

    def close(self) -> None:
        """Brush off, then release the device. Idempotent."""
        ...


@dataclass
class HardwareSet:
    """The devices of one machine, as the companion uses them. ``rangefinder`` and ``holder``
    (issue 17): the arm's rangefinder and the brush holder's travel sensor, None where the
    machine has none."""

    servos: tuple[JointServo, JointServo]
    slider: Slider
    imu: Imu | None
    brush: Brush
    rangefinder: Rangefinder | None = None
    holder: HolderTravel | None = None

    def devices(self) -> list[object]:
        """Every device of the set: both servos, the slider, the brush and the IMU,
        rangefinder and holder sensor if any."""
        devs: list[object] = [*self.servos, self.slider, self.brush]
        for dev in (self.imu, self.rangefinder, self.holder):
            if dev is not None:
                devs.append(dev)
        return devs

    def close(self) -> None:
        """Make everything safe: brush off and slider motor off first, then the rest."""
        errors: list[BaseException] = []
        for dev in (self.brush, self.slider, *self.servos, self.imu, self.rangefinder,
                    self.holder):
            if dev is None:
                continue
            try:
                dev.close()
            except Exception as exc:  # keep closing the others; report afterwards
                errors.append(exc)
        if errors:
            raise HardwareError("; ".join(str(e) for e in errors))


@contextmanager
def closing_all(hw: HardwareSet) -> Iterator[HardwareSet]:
    """``with closing_all(hw):`` closes every device on exit, exception or cancellation."""
    try:
        yield hw
    finally:
        hw.close()


# ---- rules every backend applies the same way (pure functions) --------------------------------
MAX_STEP_DT_S = 0.1
"""Longest Δt one servo set-point may use for its rate-limited step, s (streams run at ≥ 10 Hz),
so that a late call cannot jump."""


def checked_command(device: str, op: str, closed: bool, value: float, what: str, lo: float,
                    hi: float, noun: str = "") -> float:
    """What every backend does first with a device command ``op`` (``set_angle``, ``drive``,
    ``set_duty``): refuse it after ``close()`` and refuse a non-finite ``value`` (a
    :class:`HardwareError` naming ``device``, ``what`` was given and, if set, the ``noun`` it
    should be), then clip it to [lo, hi] (the unit of ``value``: rad for angles, duty fraction
    for motors)."""
    if closed:
        raise HardwareError(f"{device}: {op} after close()")
    v = float(value)
    if not math.isfinite(v):
        raise HardwareError(f"{device}: {what} {value!r} is not "
                            + (f"a finite {noun}" if noun else "finite"))
    return min(max(v, lo), hi)


def rate_limit_step(q_cmd: float, q_target: float, speed_rad_s: float, dt_s: float) -> float:
    """Next commanded joint angle (rad): ``q_cmd`` moved towards ``q_target`` by at most
    ``speed_rad_s`` · Δt, with Δt (s) clipped to [0, MAX_STEP_DT_S]."""
    step = speed_rad_s * min(max(dt_s, 0.0), MAX_STEP_DT_S)
    return q_cmd + min(max(q_target - q_cmd, -step), step)


def stall_timer_restarts(prev_duty: float, duty: float,
                         min_duty: float = SLIDER_STALL_MIN_DUTY) -> bool:
    """Whether a slider duty change from ``prev_duty`` to ``duty`` asks for new motion (from
    below ``min_duty`` to at least it, or a reversal): the stall timer starts again then."""
    if abs(duty) < min_duty:
        return False
    return abs(prev_duty) < min_duty or math.copysign(1, duty) != math.copysign(1, prev_duty)


def stall_fault(name: str, duty: float, since_count_s: float,
                timeout_s: float = SLIDER_STALL_TIMEOUT_S,
                min_duty: float = SLIDER_STALL_MIN_DUTY) -> DeviceFault | None:
    """The slider's stall rule: driven at ``|duty| ≥ min_duty`` with no encoder count for
    ``since_count_s`` > ``timeout_s`` (s, counted from the last count or the last new motion,
    whichever is later) is a :class:`DeviceFault` of kind ``"stall"``; otherwise None."""
    if abs(duty) < min_duty or not since_count_s > timeout_s:
        return None
    return DeviceFault(name, DeviceFaultKind.STALL,
                       f"no encoder count for {since_count_s * 1000:.0f} ms at "
                       f"duty {duty:+.2f} (jammed belt, dead motor or encoder)")


class RateLimitedCommand:
    """The set-point bookkeeping every :class:`JointServo` backend shares (pi and sim): the
    rate limit (rad/s), the angle last commanded and when. Subclasses set ``name``, call
    :meth:`_init_command` and pass each clamped target through :meth:`_next_command`."""

    name: str

    def _init_command(self, speed_rad_s: float) -> None:
        self._speed = float(speed_rad_s)
        self._cmd: float | None = None
        self._t_cmd = 0.0

    def _next_command(self, target: float, now: float) -> float:
        """The angle to command at ``now`` (s) towards ``target`` (rad): the target itself for
        the first set-point, else one :func:`rate_limit_step`. Does not record it."""
        if self._cmd is None:
            return float(target)
        return float(rate_limit_step(self._cmd, target, self._speed, now - self._t_cmd))

    def _record_command(self, q: float, now: float) -> None:
        self._cmd, self._t_cmd = q, now

    def set_speed_limit(self, rad_s: float) -> None:
        """Limit how fast the commanded angle moves towards a new set-point (rad/s, > 0)."""
        r = float(rad_s)
        if not (math.isfinite(r) and r > 0):
            raise HardwareError(f"{self.name}: speed limit {rad_s!r} rad/s must be > 0")
        self._speed = r

    def commanded_angle(self) -> float:
        """The link angle (rad) currently commanded; before the first set-point, NaN."""
        return math.nan if self._cmd is None else self._cmd


class SliderLogic:
    """The slider behaviour every :class:`Slider` backend shares (pi and sim): ``drive`` cut at the
    limit switches, the stall detector and its latched fault, the homing sequence (eq 4) and the
    ``status`` reading (d_c = L_c/2 + counts · metres per count, eq 1).

    Subclasses set ``name``, call :meth:`_init_slider` and supply the hooks: :meth:`_write_motor`
    (the raw motor write), :meth:`_encoder_counts` and :meth:`_last_count_t` (the encoder),
    :meth:`_switch_pressed` (the reported switch state) and :meth:`_limit_hit` (the cut-off's view
    of a switch); optionally :meth:`_exclusive` (what keeps the backend's own switch cut-off out
    while the state changes: the Pi's pin-callback lock) and :meth:`_catch_up` (bring the sensors
    up to the clock before a command or reading: the sim's plant sync). ``_wrong_way_m`` (m):
    travel against the drive after which homing calls the motor or encoder wired the wrong way
    round; None where that cannot happen.
    """

    name: str
    _wrong_way_m: float | None = None

    def _init_slider(self, clock: Callable[[], float], metres_per_count: float, d_c_min_m: float,
                     homing_duty: float, homing_backoff_m: float, stall_timeout_s: float,
                     stall_min_duty: float) -> None:
        """Clock (s), encoder scale (m per count), d_c at the start stop (m, L_c/2), homing duty
        (in (0, 1]) and back-off (m), stall timeout (s) and smallest duty it watches."""
        self._clock = clock
        self._m_per_count = metres_per_count
        self._d_min = d_c_min_m
        self.homing_duty = homing_duty
        self.homing_backoff_m = homing_backoff_m
        self.stall_timeout_s = stall_timeout_s
        self.stall_min_duty = stall_min_duty
        self._duty = 0.0
        self._t_drive = -math.inf
        self._zero = 0
        self._homed = False
        self._fault: DeviceFault | None = None
        self._closed = False

    # ---- hooks -----------------------------------------------------------------------------------
    def _write_motor(self, duty: float) -> None:
        """Put the signed duty (positive: d_c grows) on the motor."""
        raise NotImplementedError

    def _encoder_counts(self) -> int:
        """The raw encoder count (not relative to the homing zero)."""
        raise NotImplementedError

    def _last_count_t(self) -> float:
        """Clock time (s) of the last encoder count, −inf before the first."""
        raise NotImplementedError

    def _switch_pressed(self, direction: int) -> bool:
        """The reported state of the end (+1) or start (−1) switch (True = pressed)."""
        raise NotImplementedError

    def _limit_hit(self, direction: int) -> bool:
        """Whether the end (+1) or start (−1) switch stops a drive towards it now."""
        raise NotImplementedError

    def _exclusive(self) -> AbstractContextManager[object]:
        """Held while the slider's state changes; by default nothing."""
        return nullcontext()

    def _catch_up(self) -> None:
        """Bring the sensors up to the clock before a command or reading; by default nothing."""

    # ---- the Slider interface --------------------------------------------------------------------
    def drive(self, duty: float) -> None:
        """Signed duty in [-1, 1]; positive moves the counterweight away from the start (d_c up).
        A limit switch in the direction of motion forces 0. Raises the latched stall fault."""
        d = checked_command(self.name, "drive", self._closed, duty, "duty", -1.0, 1.0)
        self._catch_up()
        with self._exclusive():
            self._check_stall()
            if self._fault is not None:
                self._apply(0.0)
                if d != 0.0:
                    f = self._fault
                    raise DeviceFault(f.device, f.kind, f.detail)
                return
            self._apply(self._allowed(d))

    def status(self) -> SliderStatus:
        """Position d_c (m; L_c/2 at the start stop once homed, eq 1 and 4), counts since the
        homing zero, the switches, the duty applied. Runs the stall detector. After close: the
        last reading with duty 0."""
        self._catch_up()
        with self._exclusive():
            if not self._closed:
                self._check_stall()
            counts = self._encoder_counts() - self._zero
            return SliderStatus(t=self._clock(),
                                position_m=self._d_min + counts * self._m_per_count,
                                counts=counts, at_start=self._switch_pressed(-1),
                                at_end=self._switch_pressed(+1),
                                duty=0.0 if self._closed else self._duty, homed=self._homed)

    async def home(self, timeout_s: float = 60.0) -> None:
        """Drive to the start switch, zero the encoder at d_c = L_c/2 (eq 4), back off by
        ``homing_backoff_m`` (m).

        Raises :class:`HomingError` on timeout (s) or a stall; the motor is off afterwards
        whatever happens (also on cancellation).
        """
        if self._closed:
            raise HardwareError(f"{self.name}: home after close()")
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        duty = self.homing_duty
        with self._exclusive():
            self._fault = None
            self._homed = False
        try:
            await self._run_until(lambda: self._switch_pressed(-1), -duty, deadline, timeout_s,
                                  "start switch not reached")
            with self._exclusive():
                self._apply(0.0)
                self._zero = self._encoder_counts()
                self._homed = True
            target = self._d_min + self.homing_backoff_m
            await self._run_until(
                lambda: (not self._switch_pressed(-1)) and self.status().position_m >= target,
                +duty, deadline, timeout_s, "could not back off the start switch")
        finally:
            with self._exclusive():
                self._apply(0.0)

    # ---- extras ----------------------------------------------------------------------------------
    @property
    def fault(self) -> DeviceFault | None:
        """The latched stall fault, if any."""
        return self._fault

    def clear_fault(self) -> None:
        """Forget a latched stall (after the operator freed the slider)."""
        with self._exclusive():
            self._fault = None
            self._t_drive = self._clock()

    # ---- shared internals ------------------------------------------------------------------------
    async def _run_until(self, done: Callable[[], bool], duty: float, deadline: float,
                         timeout_s: float, what: str) -> None:
        loop = asyncio.get_running_loop()
        wrong_way = (None if self._wrong_way_m is None
                     else max(10, round(self._wrong_way_m / self._m_per_count)))
        # read only where checked: a sim encoder read is not free of side effects (dropouts)
        c0 = self._encoder_counts() if wrong_way is not None else 0
        while True:
            self._catch_up()
            if done():
                return
            with self._exclusive():
                if self._closed:
                    # closed under a running homing: the motor stays off (close() cut it)
                    raise HomingError(self.name, DeviceFaultKind.HOMING_CLOSED, what)
                self._check_stall()
                if self._fault is not None:
                    raise HomingError(self.name, DeviceFaultKind.HOMING_STALLED,
                                      self._fault.detail)
                if wrong_way is not None:
                    moved = self._encoder_counts() - c0
                    if moved * math.copysign(1, duty) < -wrong_way:
                        raise HomingError(self.name, DeviceFaultKind.HOMING_REVERSED,
                                          f"{moved:+d} counts at duty {duty:+.2f}: "
                                          "set slider.invert_encoder or slider.invert_motor")
                # re-apply each poll: a switch bounce may have cut the motor
                self._apply(self._allowed(duty))
            if loop.time() > deadline:
                raise HomingError(self.name, DeviceFaultKind.HOMING_TIMEOUT,
                                  f"{what} in {timeout_s:g} s")
            await asyncio.sleep(SLIDER_HOMING_POLL_S)

    def _allowed(self, d: float) -> float:
        if d > 0 and self._limit_hit(+1):
            return 0.0
        if d < 0 and self._limit_hit(-1):
            return 0.0
        return d

    def _apply(self, d: float) -> None:
        with self._exclusive():
            if stall_timer_restarts(self._duty, d, self.stall_min_duty):
                self._t_drive = self._clock()  # stall timing starts when motion is asked for
            self._duty = d
            if not self._closed:  # close() cut the motor and released it
                self._write_motor(d)

    def _stop_if_moving(self, direction: int) -> None:
        """The switch cut-off: motor off if it drives towards the end (+1) or start (−1)."""
        with self._exclusive():
            if not self._closed and self._duty * direction > 0:
                self._apply(0.0)

    def _check_stall(self) -> None:
        if self._fault is not None:
            return
        since = self._clock() - max(self._last_count_t(), self._t_drive)
        self._fault = stall_fault(self.name, self._duty, since, self.stall_timeout_s,
                                  self.stall_min_duty)
        if self._fault is not None:
            self._apply(0.0)
