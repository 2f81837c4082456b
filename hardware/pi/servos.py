"""The two joint servos: a PCA9685 board on I2C, or pigpio hardware PWM.

A set-point is a **link** angle q (rad, frame F_M, MODEL-NOTES). It is clamped to the joint range
of the workspace set A1 (section III-B: q_i ∈ [q_0i,min, q_0i,min + q_r]), rate limited, turned
into the servo horn angle s = π − q (MODEL-NOTES: servo 90° hangs the link straight down), mirrored
if the servo is mounted the other way, offset by the horn trim, and mapped linearly onto the
servo's pulse range (pulse_min_us at s = 0, pulse_max_us at s = q_r).

Rate limiting works on the set-point stream: each :meth:`set_angle` moves the commanded angle
towards the target by at most ``speed · Δt`` (Δt since the previous call, capped at
``MAX_STEP_DT_S`` so that a late call cannot jump). The companion streams set-points at its loop
rate; between calls the pulse holds. The very first set-point goes straight out (the servo's own
controller moves there; servos report no position) — unless the PCA9685 is still pulsing from a
previous run of the companion: its registers give the last angle, and the ramp starts there.

``close()`` leaves the pulse running: the servos hold their last angle (the PCA9685 keeps
generating on its own, pigpiod keeps its hardware PWM after the client disconnects).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from hardware.config import ServoCalibration, ServosConfig
from hardware.interfaces import (  # the step rule is shared with the sim backend
    MAX_STEP_DT_S,
    DeviceFault,
    DeviceFaultKind,
    HardwareError,
    RateLimitedCommand,
    checked_command,
    rate_limit_step,
)
from hardware.pi import require
from mission.airframe import Airframe

__all__ = [
    "MAX_STEP_DT_S",
    "Pca9685Board",
    "PcaServo",
    "PigpioLink",
    "PigpioServo",
    "RateLimitedServo",
    "joint_limits",
    "link_to_pulse_us",
    "pca9685_actual_frequency",
    "pulse_us_to_link",
    "pulse_us_to_pca_counts",
    "rate_limit_step",
]

class RateLimitedServo(RateLimitedCommand):
    """Clamping, rate limiting and calibration common to both servo backends.

    ``index`` 0 is joint 1 (q_1), 1 is joint 2 (q_2). Subclasses write the pulse in
    :meth:`_write_pulse_us`.
    """

    def __init__(self, name: str, index: int, af: Airframe, cal: ServoCalibration,
                 speed_rad_s: float, clock: Callable[[], float] = time.monotonic):
        self.name = name
        self._index = index
        self._q_lo, self._q_hi = joint_limits(af, index)
        self._q_r = af.q_r
        self._pmin = cal.pulse_min_us if cal.pulse_min_us is not None else af.servo.pulse_min_us
        self._pmax = cal.pulse_max_us if cal.pulse_max_us is not None else af.servo.pulse_max_us
        self._direction = cal.direction
        self._offset = cal.offset_rad
        self._init_command(speed_rad_s)
        self._clock = clock
        self._pulse_us: float | None = None
        self._closed = False

    # --- the JointServo interface -------------------------------------------------------
    def set_angle(self, q_rad: float) -> float:
        """Command link angle q (rad); clamped to A1, rate limited. Returns the angle commanded."""
        target = checked_command(self.name, "set_angle", self._closed, q_rad, "set-point",
                                 self._q_lo, self._q_hi, "angle")
        now = self._clock()
        new = self._next_command(target, now)
        us = float(link_to_pulse_us(new, self._q_r, self._pmin, self._pmax, self._direction,
                                    self._offset))
        try:
            self._write_pulse_us(us)
        except OSError as exc:
            raise DeviceFault(self.name, DeviceFaultKind.SERVO_WRITE, str(exc)) from exc
        self._record_command(new, now)
        self._pulse_us = us
        return new

    def close(self) -> None:
        """Stop accepting set-points; the pulse keeps running so the servo holds."""
        if not self._closed:
            self._closed = True
            self._release()

    # --- extras ---------------------------------------------------------------------------
    @property
    def limits(self) -> tuple[float, float]:
        """Joint range (q_lo, q_hi), rad (A1)."""
        return self._q_lo, self._q_hi

    @property
    def pulse_us(self) -> float | None:
        """The pulse width last written, µs (None before the first set-point)."""
        return self._pulse_us

    def _write_pulse_us(self, us: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _release(self) -> None:
        """Let go of the bus/daemon without stopping the pulse."""


class Pca9685Board:
    """The PCA9685 16-channel PWM board shared by the servos (adafruit-circuitpython-pca9685).

    ``i2c`` is any busio.I2C-like bus (:class:`hardware.pi.i2c.LinuxI2C` on the Pi). Setting the
    frame frequency also sets the chip's auto-increment bit, which the 4-byte channel writes need.
    """

    def __init__(self, i2c, cfg: ServosConfig):
        pca_mod = require("adafruit_pca9685")
        self._i2c = i2c
        try:
            self.pca = pca_mod.PCA9685(i2c, address=cfg.pca9685_address,
                                       reference_clock_speed=cfg.pca9685_reference_clock_hz)
            self.pca.frequency = cfg.frequency_hz
            self.frequency_hz = float(self.pca.frequency)
        except ValueError as exc:  # the bus device probe: nothing answers at the address
            raise HardwareError(f"servos: no PCA9685 at {cfg.pca9685_address:#04x} on the I2C "
                                f"bus ({exc}); check wiring and servos.pca9685_address") from None
        except OSError as exc:
            raise HardwareError(f"servos: PCA9685 at {cfg.pca9685_address:#04x} does not "
                                f"answer: {exc}") from None
        self.reference_clock_hz = cfg.pca9685_reference_clock_hz
        self._users = 0

    def channel_read_us(self, channel: int) -> float | None:
        """The pulse (µs) ``channel`` outputs now, or None when it is off. The chip keeps its
        registers across a restart of the companion, so this is the last angle commanded."""
        try:
            on, off = self.pca.pwm_regs[channel]
        except OSError:
            return None
        if off & 0x1000 or on & 0x1000 or off == 0:
            return None
        return ((off - on) % 4096) / 4096.0 / self.frequency_hz * 1e6

    def channel_write(self, channel: int, us: float) -> None:
        """Output a pulse of ``us`` µs on ``channel`` (12-bit OFF count, ON at 0)."""
        counts = int(pulse_us_to_pca_counts(us, self.frequency_hz))
        # PWMChannel.duty_cycle takes 16 bits and keeps the top 12
        self.pca.channels[channel].duty_cycle = counts << 4

    def acquire(self) -> Pca9685Board:
        """One more servo on this board."""
        self._users += 1
        return self

    def release(self) -> None:
        """A servo is done; the last one lets go of the I2C bus (the chip keeps pulsing)."""
        self._users -= 1
        if self._users <= 0 and hasattr(self._i2c, "release"):
            self._i2c.release()


class PcaServo(RateLimitedServo):
    """A joint servo on one PCA9685 channel."""

    def __init__(self, board: Pca9685Board, name: str, index: int, af: Airframe,
                 cal: ServoCalibration, speed_rad_s: float,
                 clock: Callable[[], float] = time.monotonic):
        if cal.channel is None:
            raise HardwareError(f"{name}: no PCA9685 channel configured")
        super().__init__(name, index, af, cal, speed_rad_s, clock)
        self._board = board.acquire()
        self._channel = cal.channel
        us = board.channel_read_us(cal.channel)
        if us is not None:
            # still pulsing from a previous run: rate-limit from there instead of jumping
            q = float(pulse_us_to_link(us, self._q_r, self._pmin, self._pmax, self._direction,
                                       self._offset))
            self._cmd = min(max(q, self._q_lo), self._q_hi)
            self._t_cmd = clock()
            self._pulse_us = us

    def _write_pulse_us(self, us: float) -> None:
        self._board.channel_write(self._channel, us)

    def _release(self) -> None:
        self._board.release()


class PigpioLink:
    """One connection to the pigpio daemon, shared by both servos (closed with the last)."""

    def __init__(self, host: str = "localhost", port: int = 8888, pi=None):
        if pi is None:
            pigpio = require("pigpio")
            pi = pigpio.pi(host, port)
        if not getattr(pi, "connected", False):
            raise HardwareError(f"servos: cannot reach pigpiod at {host}:{port}; start it with "
                                "'sudo systemctl enable --now pigpiod' (deploy/WIRING.md)")
        self.pi = pi
        self._users = 0

    def acquire(self) -> PigpioLink:
        """One more servo on this daemon connection."""
        self._users += 1
        return self

    def release(self) -> None:
        """A servo is done; the last one closes the socket."""
        self._users -= 1
        if self._users <= 0:
            self.pi.stop()  # pigpiod keeps the hardware PWM running: the servos hold


class PigpioServo(RateLimitedServo):
    """A joint servo on a BCM hardware-PWM pin (12/13/18/19) through pigpiod."""

    def __init__(self, link: PigpioLink, name: str, index: int, af: Airframe,
                 cal: ServoCalibration, frequency_hz: float, speed_rad_s: float,
                 clock: Callable[[], float] = time.monotonic):
        if cal.pin is None:
            raise HardwareError(f"{name}: no BCM pin configured for pigpio")
        super().__init__(name, index, af, cal, speed_rad_s, clock)
        self._link = link.acquire()
        self._pin = cal.pin
        self._freq = round(frequency_hz)

    def _write_pulse_us(self, us: float) -> None:
        # pigpio's duty is in millionths of the period: us · 1e-6 · f · 1e6 = us · f
        try:
            rc = self._link.pi.hardware_PWM(self._pin, self._freq, round(us * self._freq))
        except Exception as exc:  # pigpio.error: the daemon refused (bad pin, not permitted)
            raise OSError(str(exc)) from exc
        if isinstance(rc, int) and rc < 0:
            raise OSError(f"pigpio hardware_PWM({self._pin}) returned {rc}")

    def _release(self) -> None:
        self._link.release()


# ---- pure functions ---------------------------------------------------------------------------
def joint_limits(af: Airframe, index: int) -> tuple[float, float]:
    """Link-angle range of joint ``index`` (0: q_1, 1: q_2), rad: A1 = [q_0i,min, q_0i,min + q_r]
    (section III-B)."""
    lo = float(af.q_min[index])
    return lo, lo + af.q_r


def link_to_pulse_us(q_link: np.ndarray | float, q_r: float, pulse_min_us: float,
                     pulse_max_us: float, direction: int = 1,
                     offset_rad: float = 0.0) -> np.ndarray:
    """Pulse width (µs) for link angle q (rad, F_M): s = π − q (MODEL-NOTES), s → q_r − s if
    ``direction`` is −1, s += offset, then linear over [0, q_r] → [pulse_min_us, pulse_max_us];
    the result is clipped to that pulse range so a trim can never drive past the servo's stops."""
    s = np.pi - np.asarray(q_link, dtype=float)
    if direction < 0:
        s = q_r - s
    s = s + offset_rad
    us = pulse_min_us + s / q_r * (pulse_max_us - pulse_min_us)
    return np.clip(us, pulse_min_us, pulse_max_us)


def pulse_us_to_link(us: np.ndarray | float, q_r: float, pulse_min_us: float,
                     pulse_max_us: float, direction: int = 1,
                     offset_rad: float = 0.0) -> np.ndarray:
    """Inverse of :func:`link_to_pulse_us` (inside the pulse range): link angle q (rad, F_M)
    that a pulse of ``us`` µs commands."""
    s = (np.asarray(us, dtype=float) - pulse_min_us) / (pulse_max_us - pulse_min_us) * q_r
    s = s - offset_rad
    if direction < 0:
        s = q_r - s
    return np.pi - s


def pca9685_actual_frequency(freq_hz: float, reference_clock_hz: float = 25e6) -> float:
    """The frame frequency the PCA9685 really runs at (Hz): its prescaler is an integer,
    prescale = round(f_ref / (4096 f)) − 1, f_actual = f_ref / (4096 (prescale + 1))."""
    prescale = int(reference_clock_hz / 4096.0 / freq_hz + 0.5) - 1
    return reference_clock_hz / 4096.0 / (prescale + 1)


def pulse_us_to_pca_counts(us: np.ndarray | float, actual_freq_hz: float) -> np.ndarray:
    """12-bit OFF count (ticks of 1/(4096 f)) for a pulse of ``us`` µs at frame frequency f."""
    counts = np.rint(np.asarray(us, dtype=float) * 1e-6 * 4096.0 * actual_freq_hz)
    return np.clip(counts, 1, 4095).astype(int)
