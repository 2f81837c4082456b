"""The simulated hardware backend: the ``hardware.interfaces`` devices wired to the arm plant.

The companion drives the simulated machine through the same interfaces, with the same semantics,
as the Raspberry Pi backend (``hardware.pi``):

- :class:`SimJointServo`: ``set_angle`` clamps to the joint range (A1) and moves the commanded
  angle towards the set-point by at most speed limit × time since the last call; the plant's servo
  then follows at its own speed. ``commanded_angle`` is NaN before the first set-point.
- :class:`SimSlider`: signed duty on the plant's motor; a limit switch in the direction of motion
  cuts the motor at once (checked at every physics step, like the Pi's pin callback); encoder
  counts since the homing zero, d_c = L_c/2 + counts · 2π r_p / counts_per_rev; async ``home``;
  the Pi driver's stall detector (driven, no encoder count for ``stall_timeout_s``: motor cut,
  :class:`DeviceFault` latched and raised by ``drive``). Its defaults are the Pi driver's
  (``hardware.interfaces.SLIDER_*``, which ``hardware.config.SliderConfig`` uses too).
- :class:`SimImu`: the simulated IMU (attitude and rates with noise) of the world's sensors.
- :class:`SimBrush`: the brush motor duty.
- :class:`SimRangefinder` (issue 17): the arm's rangefinder, mounted on the brush holder and
  looking along a fixed axis of F_B (the brush's approach direction), its ray cast into the
  world's panels and ground through :class:`sim_bridge.rangefinder.RangefinderModel` (beam
  width, noise, range limits, dropouts, panel edges) at the part's rate.
- :class:`SimHolderTravel` (issue 17): the brush holder's compression, the contact force of
  the plant through the holder's stiffness and preload, with the sensor's noise.

:func:`sim_hardware` wires these to a :class:`~sim_bridge.world.World` (the world steps the
plant); :func:`standalone_sim_hardware` builds an arm plant of its own for flying another
autopilot (ArduPilot or PX4 SITL) with a simulated arm: no vehicle, the base pitched by
:meth:`StandaloneArm.set_attitude`, the plant advanced lazily to the clock on every device call.
Faults injected into the plant (slider jam, encoder dropout, limit switch stuck, servo stall)
reach the companion through these devices, as the real faults would.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from hardware.interfaces import (
    SERVO_SPEED_RAD_S,
    SLIDER_HOMING_BACKOFF_M,
    SLIDER_HOMING_DUTY,
    SLIDER_HOMING_POLL_S,
    SLIDER_STALL_MIN_DUTY,
    SLIDER_STALL_TIMEOUT_S,
    HardwareError,
    HardwareSet,
    HolderSample,
    ImuSample,
    RangeSample,
    RateLimitedCommand,
    SliderLogic,
    checked_command,
    holder_force,
)
from mission.airframe import Airframe, load_airframe
from sim_bridge.arm_plant import ArmPlant, ServoPlant, SliderPlant
from sim_bridge.faults import FaultInjector
from sim_bridge.rangefinder import VL53L1X_SHORT, RangefinderModel

__all__ = [
    "HOMING_POLL_S",
    "SimBrush",
    "SimHolderTravel",
    "SimImu",
    "SimJointServo",
    "SimRangefinder",
    "SimSlider",
    "StandaloneArm",
    "sim_hardware",
    "standalone_sim_hardware",
]

HOMING_POLL_S = SLIDER_HOMING_POLL_S
"""Poll period of the homing loop, s (the Pi driver's: both home with SliderLogic)."""


def _loop_or_monotonic() -> float:
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return time.monotonic()


class SimJointServo(RateLimitedCommand):
    """A joint servo of the simulated machine (``hardware.interfaces.JointServo``)."""

    def __init__(self, name: str, plant: ServoPlant, clock: Callable[[], float],
                 sync: Callable[[], None], speed_rad_s: float) -> None:
        self.name = name
        self.plant = plant
        self._clock = clock
        self._sync = sync
        self._init_command(speed_rad_s)
        self._closed = False

    def set_angle(self, q_rad: float) -> float:
        """Command link angle q (rad); clamped to A1, rate limited. Returns the angle commanded."""
        target = checked_command(self.name, "set_angle", self._closed, q_rad, "set-point",
                                 self.plant.q_lo, self.plant.q_hi, "angle")
        self._sync()
        now = self._clock()
        new = self._next_command(target, now)
        self._record_command(new, now)
        self.plant.command(new)
        return new

    def close(self) -> None:
        """Stop accepting set-points; the servo holds its last angle."""
        self._closed = True


class SimSlider(SliderLogic):
    """The counterweight slider of the simulated machine (``hardware.interfaces.Slider``):
    ``drive``, ``status``, ``home`` and the stall detector are
    :class:`~hardware.interfaces.SliderLogic`'s (the Pi driver's), run after a plant sync."""

    def __init__(self, plant: SliderPlant, af: Airframe, clock: Callable[[], float],
                 sync: Callable[[], None], *, name: str = "slider",
                 homing_duty: float | None = None, homing_backoff_m: float | None = None,
                 stall_timeout_s: float | None = None, stall_min_duty: float | None = None,
                 prehomed: bool = False) -> None:
        self.name = name
        self.plant = plant
        self._sync = sync
        self._init_slider(
            clock, af.slider.metres_per_count, af.slider.d_c_min_m,
            homing_duty or SLIDER_HOMING_DUTY,
            homing_backoff_m if homing_backoff_m is not None else SLIDER_HOMING_BACKOFF_M,
            stall_timeout_s if stall_timeout_s is not None else SLIDER_STALL_TIMEOUT_S,
            stall_min_duty or SLIDER_STALL_MIN_DUTY)
        self._last_counts = plant.counts()
        self._t_last_count = -math.inf
        plant.guard = self._guard
        if prehomed:
            # as if homed at boot: the encoder zero put where the start stop would read L_c/2
            self._zero = plant.counts() - round((plant.d - self._d_min) / self._m_per_count)
            self._homed = True

    def close(self) -> None:
        """Motor off. Safe to call more than once."""
        if not self._closed:
            self._apply(0.0)
            self._closed = True

    # ---- the SliderLogic hooks ------------------------------------------------------------------
    def _catch_up(self) -> None:
        self._sync()

    def _write_motor(self, d: float) -> None:
        self.plant.duty = d

    def _encoder_counts(self) -> int:
        return self.plant.counts()

    def _last_count_t(self) -> float:
        return self._t_last_count

    def _switch_pressed(self, direction: int) -> bool:
        return self.plant.at_end() if direction > 0 else self.plant.at_start()

    _limit_hit = _switch_pressed  # the plant's switches do not bounce

    # ---- internals ------------------------------------------------------------------------------
    def _guard(self) -> None:
        """Run by the plant after every physics step: the switch cut-off and the count clock."""
        c = self.plant.counts()
        if c != self._last_counts:
            self._last_counts = c
            self._t_last_count = self._clock()
        if (self._duty > 0 and self.plant.at_end()) or (self._duty < 0 and self.plant.at_start()):
            self._apply(0.0)


class SimImu:
    """The simulated IMU (``hardware.interfaces.Imu``): the world's sensors, with noise."""

    def __init__(self, sensors: Any, clock: Callable[[], float], name: str = "imu") -> None:
        self.name = name
        self._sensors = sensors
        self._clock = clock
        self._closed = False

    def read(self) -> ImuSample | None:
        """The latest sample (attitude rad, rates rad/s FRD), or None after close()."""
        if self._closed:
            return None
        r, p, y, wx, wy, wz = self._sensors.imu()
        return ImuSample(t=self._clock(), roll=r, pitch=p, yaw=y, roll_rate=wx, pitch_rate=wy,
                         yaw_rate=wz, calibrated=True)

    def close(self) -> None:
        """Stop reading."""
        self._closed = True


class SimBrush:
    """The brush motor (``hardware.interfaces.Brush``)."""

    def __init__(self, arm: ArmPlant, sync: Callable[[], None], name: str = "brush") -> None:
        self.name = name
        self._arm = arm
        self._sync = sync
        self._closed = False

    def set_duty(self, duty: float) -> None:
        """Duty in [0, 1]."""
        d = checked_command(self.name, "set_duty", self._closed, duty, "duty", 0.0, 1.0)
        self._sync()
        self._arm.brush_duty = d

    def duty(self) -> float:
        """The duty applied, 0..1."""
        return self._arm.brush_duty

    def close(self) -> None:
        """Brush off. Safe to call more than once."""
        self._arm.brush_duty = 0.0
        self._closed = True


def _arm_pose(arm: ArmPlant) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(body position NED (3), rotation body -> NED row-major (9)) of the arm's base."""
    if arm.vehicle is not None:
        return arm.vehicle.body_position, arm.vehicle.rotation
    pos, R = arm.base_pose
    return pos, R


class SimRangefinder:
    """The arm's rangefinder (``hardware.interfaces.Rangefinder``) on the simulated machine.

    Mounted ``offset_B`` (m, F_B axes) from the brush point, looking along ``axis_B`` (F_B);
    a new reading every ``period_s`` (the VL53L1X's 50 ms timing budget), the model's answer
    for the ray at that moment against the arm plant's panels and the ground at
    ``ground_down_m`` (the world's NED; None: no ground). ``seed``: the noise and dropouts.
    """

    def __init__(self, arm: ArmPlant, clock: Callable[[], float], sync: Callable[[], None], *,
                 model: RangefinderModel = VL53L1X_SHORT,
                 axis_B: Sequence[float] = (0.34202, 0.0, 0.93969),
                 offset_B: Sequence[float] = (0.0, 0.0, -0.03), period_s: float = 0.05,
                 ground_down_m: float | None = 0.0, seed: int = 0,
                 name: str = "rangefinder") -> None:
        import numpy as np

        self.name = name
        self._np = np
        self._arm = arm
        self._clock = clock
        self._sync = sync
        self.model = model
        self.min_range_m = model.min_range_m
        self.max_range_m = model.max_range_m
        a = np.asarray(axis_B, float)
        self._axis = a / np.linalg.norm(a)
        self._offset = np.asarray(offset_B, float)
        self._period = float(period_s)
        self._ground = ground_down_m
        self._rng = np.random.default_rng(seed)
        self._t_last = -math.inf
        self._closed = False

    def ray(self) -> tuple[Any, Any]:
        """The sensor's ray now: origin (3,) and unit axis (3,), world NED."""
        np = self._np
        _pos, R = _arm_pose(self._arm)
        M = np.asarray(R, float).reshape(3, 3)
        o = np.asarray(self._arm.brush_ned, float) + M @ self._offset
        return o, M @ self._axis

    def read(self) -> RangeSample | None:
        """A new reading if ``period_s`` has passed since the last, else None."""
        if self._closed:
            raise HardwareError(f"{self.name}: read after close()")
        self._sync()
        t = self._clock()
        if t - self._t_last < self._period - 1e-9:
            return None
        self._t_last = t
        o, d = self.ray()
        r = float(self.model.ranges(o[None], d[None], self._arm.panels, self._ground,
                                    self._rng)[0])
        return RangeSample(t, None if math.isnan(r) else r)

    def close(self) -> None:
        """Stop ranging. Idempotent."""
        self._closed = True


class SimHolderTravel:
    """The brush holder's travel sensor (``hardware.interfaces.HolderTravel``) simulated.

    The plant's holder is the airframe's (``brush.mount_travel_m``, ``mount_preload_n``,
    ``mount_stiffness_n_m``; ``mission.compensation.brush_normal_force``: bristles in series
    with the spring); its compression is read back from the plant's static contact force
    F: 0 below the preload, (F − F_0)/k_m over the travel, the travel on its stop, with the
    potentiometer's noise ``noise_m``. A rigid brush (no travel) reads 0.
    """

    def __init__(self, arm: ArmPlant, clock: Callable[[], float], sync: Callable[[], None], *,
                 noise_m: float = 2e-4, seed: int = 0, name: str = "holder") -> None:
        import numpy as np

        self.name = name
        self._arm = arm
        self._clock = clock
        self._sync = sync
        b = arm.af.brush
        self.travel_m = float(b.mount_travel_m)
        self._k, self._pre = float(b.mount_stiffness_n_m), float(b.mount_preload_n)
        self._noise = noise_m
        self._rng = np.random.default_rng(seed)
        self._closed = False

    def read(self) -> HolderSample:
        """One reading now."""
        if self._closed:
            raise HardwareError(f"{self.name}: read after close()")
        self._sync()
        if self.travel_m <= 0:
            return HolderSample(self._clock(), 0.0, float(self._arm.normal_force))
        f = math.sqrt(sum(v * v for v in self._arm.spring_force))
        if f <= self._pre:
            x = 0.0
        elif self._k > 0:
            x = (f - self._pre) / self._k
        else:
            x = self.travel_m
        x = min(max(x + float(self._rng.normal(0.0, self._noise)), 0.0), self.travel_m)
        return HolderSample(self._clock(), x, holder_force(x, self._k, self._pre))

    def close(self) -> None:
        """Stop reading. Idempotent."""
        self._closed = True


class StandaloneArm:
    """An arm plant on its own clock (no vehicle): advanced lazily to ``clock()``.

    ``arm``: the :class:`ArmPlant`; ``faults``: a :class:`FaultInjector` for its faults.
    """

    def __init__(self, af: Airframe, clock: Callable[[], float], physics_hz: float = 400.0,
                 panels: Sequence[Any] = (), **arm_kwargs: Any) -> None:
        if not physics_hz > 0:
            raise ValueError(f"physics_hz must be > 0, got {physics_hz!r}")
        self.clock = clock
        self.dt = 1.0 / physics_hz
        self.arm = ArmPlant(af, vehicle=None, panels=panels, **arm_kwargs)
        self._t0: float | None = None
        self._steps = 0
        self.faults = FaultInjector(clock=lambda: self.arm.t, arm=self.arm)

    def sync(self) -> None:
        """Step the plant up to the clock's time (at most 10 s of catch-up per call)."""
        now = self.clock()
        if self._t0 is None:
            self._t0 = now
            self.arm.t = now
        n = min(int((now - self._t0) / self.dt + 1e-9) - self._steps,
                int(10.0 / self.dt))
        for _ in range(max(n, 0)):
            self._steps += 1
            self.arm.step(self._t0 + self._steps * self.dt, self.dt)

    def set_attitude(self, roll: float, pitch: float, yaw: float = 0.0) -> None:
        """Attitude of the base (rad), e.g. from the connected autopilot's ATTITUDE message."""
        self.sync()
        self.arm.set_attitude(roll, pitch, yaw)


def _servo_speed(af: Airframe, speed: float | None) -> float:
    if speed is not None:
        return float(speed)
    return SERVO_SPEED_RAD_S


def sim_hardware(world: Any, *, servo_speed_rad_s: float | None = None,
                 prehomed: bool = False) -> HardwareSet:
    """The simulated machine's devices, driving ``world``'s arm plant (the world steps it).

    ``servo_speed_rad_s``: the servos' initial rate limit (default the Pi config's
    ``default_speed_deg_s``). ``prehomed``: start with the slider's encoder zeroed as if homed.
    Timestamps are world time (s).
    """
    arm: ArmPlant = world.arm
    clock = lambda: world.t  # noqa: E731 - the world's clock, read at call time
    sync = _no_sync
    speed = _servo_speed(world.airframe, servo_speed_rad_s)
    servos = (SimJointServo("q1", arm.servos[0], clock, sync, speed),
              SimJointServo("q2", arm.servos[1], clock, sync, speed))
    slider = SimSlider(arm.slider, world.airframe, clock, sync, prehomed=prehomed)
    return HardwareSet(servos=servos, slider=slider, imu=SimImu(world.sensors, clock),
                       brush=SimBrush(arm, sync),
                       rangefinder=SimRangefinder(arm, clock, sync, seed=world.seed * 1000 + 7),
                       holder=SimHolderTravel(arm, clock, sync, seed=world.seed * 1000 + 8))


def standalone_sim_hardware(airframe: Airframe | str | None = None, *,
                            clock: Callable[[], float] | None = None, physics_hz: float = 400.0,
                            panels: Sequence[Any] = (), servo_speed_rad_s: float | None = None,
                            prehomed: bool = False, **arm_kwargs: Any) -> HardwareSet:
    """Arm, slider and brush simulated on their own (no simulated autopilot): for flying
    another autopilot (ArduPilot / PX4 SITL) with a simulated arm.

    ``clock``: seconds (default: the running event loop's time, else ``time.monotonic``).
    ``imu`` is None: attitude comes from the connected autopilot; feed its pitch to the plant
    with ``hw.slider.standalone.set_attitude(roll, pitch)`` so the slider feels the tilt. The
    plant (``hw.slider.standalone.arm``) and its faults (``hw.slider.standalone.faults``) hang
    off every device as ``.standalone``.
    """
    af = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
    sa = StandaloneArm(af, clock or _loop_or_monotonic, physics_hz, panels, **arm_kwargs)
    speed = _servo_speed(af, servo_speed_rad_s)
    servos = (SimJointServo("q1", sa.arm.servos[0], sa.clock, sa.sync, speed),
              SimJointServo("q2", sa.arm.servos[1], sa.clock, sa.sync, speed))
    slider = SimSlider(sa.arm.slider, af, sa.clock, sa.sync, prehomed=prehomed)
    brush = SimBrush(sa.arm, sa.sync)
    rangefinder = SimRangefinder(sa.arm, sa.clock, sa.sync)
    holder = SimHolderTravel(sa.arm, sa.clock, sa.sync)
    for dev in (*servos, slider, brush, rangefinder, holder):
        dev.standalone = sa  # type: ignore[attr-defined]
    return HardwareSet(servos=servos, slider=slider, imu=None, brush=brush,
                       rangefinder=rangefinder, holder=holder)


def _no_sync() -> None:
    """The world steps the plant: nothing to catch up."""
