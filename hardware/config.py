"""The hardware config file: which pin, bus and address each device of the Pi backend uses.

One TOML file (``hardware/presets/pi-default.toml`` ships) holds the pin map of the machine's
electronics (paper section II-E, Fig. 6): the two joint servos (PCA9685 channels, or BCM pins for
pigpio hardware PWM) with their pulse-width calibration, the slider's H-bridge, quadrature encoder
and limit switches, the IMU (BNO055 on I2C, or the autopilot's ATTITUDE), and the brush driver.

Everything is checked before any pin is touched: pydantic checks types and ranges, then
:func:`pin_map_problems` checks the map as a whole (a BCM pin used twice, a pin that is not on the
40-pin header or is taken by I2C / the TELEM2 UART / the HAT EEPROM, two servos on one hardware PWM
channel, an I2C address out of range or shared). Every problem is reported at once as a
:class:`mission.errors.HardwareConfigError` naming file, field, value and reason.

Units in the file are in the key names (``_us``, ``_deg``, ``_ms``, ``_mm``, ``_hz``); the
properties below give SI (rad, s, m) once.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from hardware.interfaces import (
    SERVO_SPEED_RAD_S,
    SLIDER_HOMING_BACKOFF_M,
    SLIDER_HOMING_DUTY,
    SLIDER_STALL_MIN_DUTY,
    SLIDER_STALL_TIMEOUT_S,
)
from mission.errors import FieldProblem, HardwareConfigError
from mission.tomlfile import read_preset_or_file, validation_problems

__all__ = [
    "BCM_TO_HEADER",
    "DEFAULT_HARDWARE",
    "HARDWARE_PRESETS",
    "PWM_CHANNEL_OF_PIN",
    "BrushConfig",
    "HardwareConfig",
    "HolderConfig",
    "I2cConfig",
    "ImuConfig",
    "RangefinderConfig",
    "ServoCalibration",
    "ServosConfig",
    "SliderConfig",
    "hardware_preset_path",
    "load_hardware_config",
    "parse_hardware_config",
    "pin_map_problems",
]

DEFAULT_HARDWARE = "pi-default"
HARDWARE_PRESETS = ("pi-default",)

#: BCM GPIO number -> physical pin of the 40-pin header (every Pi since the B+).
BCM_TO_HEADER: dict[int, int] = {
    0: 27, 1: 28, 2: 3, 3: 5, 4: 7, 5: 29, 6: 31, 7: 26, 8: 24, 9: 21, 10: 19, 11: 23, 12: 32,
    13: 33, 14: 8, 15: 10, 16: 36, 17: 11, 18: 12, 19: 35, 20: 38, 21: 40, 22: 15, 23: 16,
    24: 18, 25: 22, 26: 37, 27: 13,
}
#: BCM pins that can carry the SoC's hardware PWM (pigpio ``hardware_PWM``) and their channel.
PWM_CHANNEL_OF_PIN: dict[int, int] = {12: 0, 18: 0, 13: 1, 19: 1}
_I2C1_PINS = {2: "I2C1 SDA", 3: "I2C1 SCL"}
_UART_PINS = {14: "UART TXD (TELEM2)", 15: "UART RXD (TELEM2)"}
_EEPROM_PINS = {0: "HAT ID EEPROM (ID_SD)", 1: "HAT ID EEPROM (ID_SC)"}

Bcm = Annotated[int, Field(ge=0, le=53, description="BCM GPIO number")]
Addr7 = Annotated[int, Field(ge=0, le=0x7F, description="7-bit I2C address")]
Pull = Literal["up", "down", "none"]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class I2cConfig(_Section):
    """The I2C bus the PCA9685 and the BNO055 share (``/dev/i2c-<bus>``; bus 1 = GPIO 2/3)."""

    bus: Annotated[int, Field(ge=0, le=31)] = 1


class ServoCalibration(_Section):
    """One joint servo: where it is wired and how its angle maps to a pulse width.

    The map (see :func:`hardware.pi.servos.link_to_pulse_us`): servo angle s = π − q_link
    (MODEL-NOTES), mirrored to q_r − s if ``direction = -1``, plus ``offset_deg``; then linear from
    ``pulse_min_us`` at s = 0 to ``pulse_max_us`` at s = q_r (the airframe's values unless set).
    """

    channel: Annotated[int, Field(ge=0, le=15)] | None = Field(
        default=None, description="PCA9685 output channel (backend pca9685)")
    pin: Bcm | None = Field(default=None, description="BCM pin (backend pigpio)")
    direction: Literal[1, -1] = Field(default=1, description="-1: servo mounted mirrored")
    offset_deg: Annotated[float, Field(ge=-30, le=30)] = Field(
        default=0.0, description="horn offset added to the servo angle")
    pulse_min_us: Annotated[float, Field(ge=400, le=1500)] | None = None
    pulse_max_us: Annotated[float, Field(ge=1500, le=2700)] | None = None

    @property
    def offset_rad(self) -> float:
        """Horn offset, rad."""
        return math.radians(self.offset_deg)


class ServosConfig(_Section):
    """The two joint servos (30 kg·cm, section II-E)."""

    backend: Literal["pca9685", "pigpio"] = "pca9685"
    frequency_hz: Annotated[float, Field(ge=40, le=330)] = 50.0
    pca9685_address: Addr7 = 0x40
    pca9685_reference_clock_hz: Annotated[int, Field(ge=20_000_000, le=30_000_000)] = 25_000_000
    default_speed_deg_s: Annotated[float, Field(gt=0, le=1000)] = round(
        math.degrees(SERVO_SPEED_RAD_S), 9)
    q1: ServoCalibration
    q2: ServoCalibration


class SliderConfig(_Section):
    """Slider DC motor on an H-bridge, its quadrature encoder and the two limit switches."""

    driver: Literal["pwm_dir", "two_pwm"] = "pwm_dir"
    pwm_pin: Bcm | None = Field(default=None, description="H-bridge enable/PWM (pwm_dir)")
    dir_pin: Bcm | None = Field(default=None, description="H-bridge phase/direction (pwm_dir)")
    in1_pin: Bcm | None = Field(default=None, description="H-bridge IN1, forward PWM (two_pwm)")
    in2_pin: Bcm | None = Field(default=None, description="H-bridge IN2, backward PWM (two_pwm)")
    pwm_frequency_hz: Annotated[float, Field(ge=50, le=40_000)] = 1000.0
    invert_motor: bool = False
    encoder_a_pin: Bcm
    encoder_b_pin: Bcm
    encoder_pull: Pull = "up"
    invert_encoder: bool = False
    start_switch_pin: Bcm
    end_switch_pin: Bcm
    switch_pull: Pull = "up"
    switch_active_low: bool = True
    debounce_ms: Annotated[float, Field(ge=0, le=200)] = 5.0
    homing_duty: Annotated[float, Field(gt=0, le=1)] = SLIDER_HOMING_DUTY
    homing_backoff_mm: Annotated[float, Field(ge=0, le=50)] = SLIDER_HOMING_BACKOFF_M * 1000
    stall_timeout_ms: Annotated[float, Field(gt=0, le=5000)] = SLIDER_STALL_TIMEOUT_S * 1000
    stall_min_duty: Annotated[float, Field(gt=0, le=1)] = SLIDER_STALL_MIN_DUTY

    @property
    def debounce_s(self) -> float:
        """Limit-switch debounce time, s."""
        return self.debounce_ms / 1000

    @property
    def homing_backoff_m(self) -> float:
        """How far homing backs off the start switch, m."""
        return self.homing_backoff_mm / 1000

    @property
    def stall_timeout_s(self) -> float:
        """How long a driven motor may go without an encoder count, s."""
        return self.stall_timeout_ms / 1000


_AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


class ImuConfig(_Section):
    """Attitude source. ``mounting`` names the sensor axis along body forward, right, down (FRD);
    the default is the Adafruit board flat, its y arrow forward, chip side up."""

    source: Literal["bno055", "autopilot"] = "bno055"
    address: Addr7 = 0x28
    mounting: tuple[Literal[_AXES], Literal[_AXES], Literal[_AXES]] = ("+y", "+x", "-z")  # type: ignore[valid-type]
    min_system_calibration: Annotated[int, Field(ge=0, le=3)] = 3


class BrushConfig(_Section):
    """Spin-brush motor driver: a PWM input (MOSFET/ESC) or a relay."""

    mode: Literal["pwm", "relay"] = "pwm"
    pin: Bcm
    pwm_frequency_hz: Annotated[float, Field(ge=50, le=40_000)] = 1000.0
    active_high: bool = True


class RangefinderConfig(_Section):
    """The arm's rangefinder (issue 17): a VL53L1X on the I2C bus, the autopilot's own
    (DISTANCE_SENSOR ``sensor_id`` looking ``orientation``, MAV_SENSOR_ORIENTATION: 25 = down),
    or none. ``distance_mode`` 1 short (to 1.3 m), 2 long (to 3.6 m); ``timing_budget_ms``
    (15 only in short mode); ``roi_spads`` the region of interest (a narrower beam)."""

    source: Literal["none", "vl53l1x", "autopilot"] = "none"
    address: Addr7 = 0x29
    distance_mode: Literal[1, 2] = 1
    timing_budget_ms: Literal[15, 20, 33, 50, 100, 200, 500] = 50
    roi_spads: tuple[Annotated[int, Field(ge=4, le=16)],
                     Annotated[int, Field(ge=4, le=16)]] = (4, 4)
    sensor_id: Annotated[int, Field(ge=0, le=255)] = 0
    orientation: Annotated[int, Field(ge=0, le=100)] = 25


class HolderConfig(_Section):
    """The brush holder's travel sensor (issue 17): a linear potentiometer on an ADS1115
    (wiper A0, supply A1), or none; its calibration: the wiper/supply ratio at the holder's
    free length and at full travel. The holder's mechanics (travel, spring, preload) are the
    airframe's (``brush.mount_*``)."""

    source: Literal["none", "ads1115"] = "none"
    address: Addr7 = 0x48
    ratio_free: Annotated[float, Field(ge=0, le=1)] = 0.1
    ratio_full: Annotated[float, Field(ge=0, le=1)] = 0.9


class HardwareConfig(_Section):
    """The whole pin, bus and address map of one machine."""

    name: str
    description: str = ""
    telem2_uart: bool = Field(default=True, description="GPIO 14/15 carry the autopilot link")
    i2c: I2cConfig = I2cConfig()
    servos: ServosConfig
    slider: SliderConfig
    imu: ImuConfig = ImuConfig()
    brush: BrushConfig
    rangefinder: RangefinderConfig = RangefinderConfig()
    holder: HolderConfig = HolderConfig()
    source: str = Field(default="", exclude=True)

    def uses_i2c(self) -> bool:
        """True if a device on the I2C bus is configured (PCA9685 servos, the BNO055, the
        VL53L1X or the holder's ADS1115)."""
        return (self.servos.backend == "pca9685" or self.imu.source == "bno055"
                or self.rangefinder.source == "vl53l1x" or self.holder.source == "ads1115")

    def gpio_pins(self) -> dict[str, int]:
        """Every BCM pin this config drives or reads, by field name (``slider.pwm_pin`` ...)."""
        pins: dict[str, int | None] = {}
        if self.servos.backend == "pigpio":
            pins["servos.q1.pin"] = self.servos.q1.pin
            pins["servos.q2.pin"] = self.servos.q2.pin
        s = self.slider
        if s.driver == "pwm_dir":
            pins["slider.pwm_pin"] = s.pwm_pin
            pins["slider.dir_pin"] = s.dir_pin
        else:
            pins["slider.in1_pin"] = s.in1_pin
            pins["slider.in2_pin"] = s.in2_pin
        pins["slider.encoder_a_pin"] = s.encoder_a_pin
        pins["slider.encoder_b_pin"] = s.encoder_b_pin
        pins["slider.start_switch_pin"] = s.start_switch_pin
        pins["slider.end_switch_pin"] = s.end_switch_pin
        pins["brush.pin"] = self.brush.pin
        return {k: v for k, v in pins.items() if v is not None}


def pin_map_problems(cfg: HardwareConfig, file: str) -> list[FieldProblem]:
    """Everything wrong with the pin, bus and address map as a whole (empty list = usable).

    Checks: pins the backend needs are given; each BCM pin is on the 40-pin header, not reserved
    (HAT EEPROM, I2C1 while the I2C bus 1 is used, the UART while TELEM2 is on it) and used once;
    pigpio servos sit on two different hardware-PWM channels and nothing else shares them; I2C
    addresses are 7-bit, not reserved, legal for the chip, and distinct on the shared bus; the two
    servos use different PCA9685 channels.
    """
    out: list[FieldProblem] = []

    def bad(field: str, value: object, reason: str) -> None:
        out.append(FieldProblem(file=file, field=field, value=value, reason=reason))

    sv, sl = cfg.servos, cfg.slider
    # --- required pins for the chosen variants
    for q in ("q1", "q2"):
        cal: ServoCalibration = getattr(sv, q)
        if sv.backend == "pca9685" and cal.channel is None:
            bad(f"servos.{q}.channel", None, "missing: backend pca9685 needs a PCA9685 channel")
        if sv.backend == "pigpio" and cal.pin is None:
            bad(f"servos.{q}.pin", None, "missing: backend pigpio needs a BCM pin")
        if (cal.pulse_min_us is not None and cal.pulse_max_us is not None
                and not cal.pulse_min_us < cal.pulse_max_us):
            bad(f"servos.{q}.pulse_max_us", cal.pulse_max_us, "must be above pulse_min_us")
    need = ("pwm_pin", "dir_pin") if sl.driver == "pwm_dir" else ("in1_pin", "in2_pin")
    for f in need:
        if getattr(sl, f) is None:
            bad(f"slider.{f}", None, f"missing: driver {sl.driver} needs it")

    # --- each pin on the header, not reserved, used once
    seen: dict[int, str] = {}
    for field, pin in cfg.gpio_pins().items():
        if pin not in BCM_TO_HEADER:
            bad(field, pin, "not a GPIO on the 40-pin header (BCM 0-27)")
            continue
        if pin in _EEPROM_PINS:
            bad(field, pin, f"BCM {pin} is reserved for the {_EEPROM_PINS[pin]}")
        elif pin in _I2C1_PINS and cfg.uses_i2c() and cfg.i2c.bus == 1:
            bad(field, pin, f"BCM {pin} is {_I2C1_PINS[pin]}, used by the I2C bus 1")
        elif pin in _UART_PINS and cfg.telem2_uart:
            bad(field, pin, f"BCM {pin} is the {_UART_PINS[pin]} to the autopilot")
        if pin in seen:
            bad(field, pin, f"BCM {pin} (header pin {BCM_TO_HEADER[pin]}) is already used by "
                            f"{seen[pin]}")
        else:
            seen[pin] = field

    # --- pigpio hardware PWM: two channels only, one per servo, nobody else on them
    if sv.backend == "pigpio":
        channels: dict[int, str] = {}
        for q in ("q1", "q2"):
            pin = getattr(sv, q).pin
            if pin is None:
                continue
            if pin not in PWM_CHANNEL_OF_PIN:
                bad(f"servos.{q}.pin", pin, "pigpio hardware PWM is only on BCM 12, 13, 18, 19")
                continue
            ch = PWM_CHANNEL_OF_PIN[pin]
            if ch in channels:
                bad(f"servos.{q}.pin", pin, f"shares hardware PWM channel {ch} with "
                                            f"{channels[ch]} (use one of 12/18 and one of 13/19)")
            channels[ch] = f"servos.{q}.pin"
        for field, pin in cfg.gpio_pins().items():
            if field.startswith("servos."):
                continue
            ch = PWM_CHANNEL_OF_PIN.get(pin)
            if ch is not None and ch in channels:
                bad(field, pin, f"BCM {pin} is on hardware PWM channel {ch} of {channels[ch]}")

    # --- IMU mounting must be a rotation (each axis once, right-handed)
    if cfg.imu.source == "bno055":
        m = cfg.imu.mounting
        letters = [a[1] for a in m]
        if sorted(letters) != ["x", "y", "z"]:
            bad("imu.mounting", list(m), "each sensor axis x, y, z must appear exactly once")
        else:
            sign = {a[1]: (1 if a[0] == "+" else -1) for a in m}
            perm = ["xyz".index(a) for a in letters]
            parity = 1 if perm in ([0, 1, 2], [1, 2, 0], [2, 0, 1]) else -1
            if parity * sign["x"] * sign["y"] * sign["z"] != 1:
                bad("imu.mounting", list(m), "not a right-handed frame (forward × right must be "
                                             "down): flip the sign of one axis")

    # --- I2C addresses
    addrs: dict[int, str] = {}
    if sv.backend == "pca9685":
        a = sv.pca9685_address
        if not 0x40 <= a <= 0x77:
            bad("servos.pca9685_address", hex(a), "a PCA9685 answers at 0x40-0x77 (A0-A5 pins; "
                                                  "0x78-0x7F are reserved I2C addresses)")
        elif a == 0x70:
            bad("servos.pca9685_address", hex(a), "0x70 is the PCA9685 ALL CALL address")
        else:
            addrs[a] = "servos.pca9685_address"
        ch1, ch2 = sv.q1.channel, sv.q2.channel
        if ch1 is not None and ch1 == ch2:
            bad("servos.q2.channel", ch2, "same PCA9685 channel as servos.q1.channel")
    if cfg.imu.source == "bno055":
        a = cfg.imu.address
        if a not in (0x28, 0x29):
            bad("imu.address", hex(a), "a BNO055 answers at 0x28 (ADR low) or 0x29 (ADR high)")
        elif a in addrs:
            bad("imu.address", hex(a), f"already used by {addrs[a]} on I2C bus {cfg.i2c.bus}")
        else:
            addrs[a] = "imu.address"
    rf = cfg.rangefinder
    if rf.source == "vl53l1x":
        a = rf.address
        if not 0x08 <= a <= 0x77:
            bad("rangefinder.address", hex(a), "not a usable 7-bit address (0x08-0x77)")
        elif a in addrs:
            bad("rangefinder.address", hex(a),
                f"already used by {addrs[a]} on I2C bus {cfg.i2c.bus} (the VL53L1X's address "
                "is 0x29 at power-on: move the other chip)")
        else:
            addrs[a] = "rangefinder.address"
        if rf.timing_budget_ms == 15 and rf.distance_mode != 1:
            bad("rangefinder.timing_budget_ms", 15, "15 ms is a short distance mode budget "
                                                    "(distance_mode = 1)")
    h = cfg.holder
    if h.source == "ads1115":
        if h.address not in (0x48, 0x49, 0x4A, 0x4B):
            bad("holder.address", hex(h.address), "an ADS1115 answers at 0x48-0x4B (ADDR to GND, "
                                                  "VDD, SDA, SCL)")
        elif h.address in addrs:
            bad("holder.address", hex(h.address),
                f"already used by {addrs[h.address]} on I2C bus {cfg.i2c.bus}")
        if abs(h.ratio_full - h.ratio_free) < 0.05:
            bad("holder.ratio_full", h.ratio_full, f"within 0.05 of ratio_free = "
                                                   f"{h.ratio_free:g}: calibrate the travel")
    return out


def hardware_preset_path(name: str) -> Path:
    """Path of a shipped hardware preset by name (``pi-default``)."""
    return Path(str(resources.files("hardware") / "presets" / f"{name}.toml"))


def parse_hardware_config(data: dict[str, Any], file: str = "(hardware config)") -> HardwareConfig:
    """Validate a parsed TOML table; raises :class:`HardwareConfigError` with every problem."""
    try:
        cfg = HardwareConfig.model_validate({**data, "source": file})
    except ValidationError as exc:
        raise HardwareConfigError(validation_problems(file, exc)) from None
    problems = pin_map_problems(cfg, file)
    if problems:
        raise HardwareConfigError(problems)
    return cfg


def load_hardware_config(name_or_path: str | Path | None = None) -> HardwareConfig:
    """Load a hardware config by preset name or TOML path; ``None`` gives ``pi-default``.

    Nothing is opened or driven here: a config that loads is safe to hand to
    :func:`hardware.factory.open_hardware`. Raises :class:`HardwareConfigError` naming the file,
    field, value and reason of every problem.
    """
    path, data = read_preset_or_file(
        DEFAULT_HARDWARE if name_or_path is None else name_or_path, HARDWARE_PRESETS,
        hardware_preset_path, HardwareConfigError, "hardware config")
    return parse_hardware_config(data, str(path))
