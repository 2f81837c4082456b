"""Test doubles for the Pi drivers (tested in tests/hardware/test_hw_fakes.py).

- :class:`FakeI2C`: the busio.I2C interface over register models of the chips; the REAL
  adafruit_pca9685 and adafruit_bno055 drivers talk to it.
- :class:`Pca9685Model`, :class:`Bno055Model`: the chips' registers as the datasheets say.
- :class:`SliderRig`: the slider's mechanics on gpiozero mock pins."""

from __future__ import annotations

import asyncio
import math
import struct
import types
from typing import ClassVar

import pytest

gpiozero = pytest.importorskip("gpiozero")
from gpiozero.pins.mock import MockFactory, MockPWMPin  # noqa: E402

from hardware.config import load_hardware_config  # noqa: E402
from mission.airframe import load_airframe  # noqa: E402

# --------------------------------------------------------------------------------------- I2C


class RegisterDevice:
    """An I2C chip with 8-bit registers and a register pointer (first byte of a write)."""

    def __init__(self, address: int):
        self.address = address
        self.ptr = 0
        self.writes: list[bytes] = []

    def auto_increment(self) -> bool:
        return True

    def write(self, data: bytes) -> None:
        if not data:  # the bus-device probe: an empty write is an ACK
            return
        self.writes.append(bytes(data))
        self.ptr = data[0]
        for b in data[1:]:
            self.write_reg(self.ptr, b)
            if self.auto_increment():
                self.ptr = (self.ptr + 1) & 0xFF

    def read(self, n: int) -> bytes:
        out = bytearray()
        for _ in range(n):
            out.append(self.read_reg(self.ptr) & 0xFF)
            if self.auto_increment():
                self.ptr = (self.ptr + 1) & 0xFF
        return bytes(out)

    def write_reg(self, reg: int, value: int) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def read_reg(self, reg: int) -> int:  # pragma: no cover - abstract
        raise NotImplementedError


class FakeI2C:
    """busio.I2C over register models; raises OSError (EREMOTEIO) for an absent address."""

    def __init__(self, *devices: RegisterDevice):
        self.devices = {d.address: d for d in devices}
        self._locked = False
        self.fail = False

    def try_lock(self) -> bool:
        if self._locked:
            return False
        self._locked = True
        return True

    def unlock(self) -> None:
        assert self._locked, "unlock without lock"
        self._locked = False

    def scan(self) -> list[int]:
        return sorted(self.devices)

    def _dev(self, address: int) -> RegisterDevice:
        assert self._locked, "bus used without try_lock()"
        if self.fail or address not in self.devices:
            raise OSError(121, "Remote I/O error")
        return self.devices[address]

    def writeto(self, address, buffer, *, start=0, end=None, stop=True) -> None:
        self._dev(address).write(bytes(buffer[start:end]))

    def readfrom_into(self, address, buffer, *, start=0, end=None, stop=True) -> None:
        end = len(buffer) if end is None else end
        buffer[start:end] = self._dev(address).read(end - start)

    def writeto_then_readfrom(self, address, buffer_out, buffer_in, *, out_start=0,
                              out_end=None, in_start=0, in_end=None, stop=False) -> None:
        dev = self._dev(address)
        dev.write(bytes(buffer_out[out_start:out_end]))
        in_end = len(buffer_in) if in_end is None else in_end
        buffer_in[in_start:in_end] = dev.read(in_end - in_start)


class Pca9685Model(RegisterDevice):
    """PCA9685 datasheet behaviour that the servo driver relies on."""

    MODE1, PRESCALE, LED0 = 0x00, 0xFE, 0x06

    def __init__(self, address: int = 0x40, osc_hz: float = 25e6):
        super().__init__(address)
        self.osc_hz = osc_hz
        self.regs = bytearray(256)
        self.regs[self.MODE1] = 0x11  # SLEEP | ALLCALL at power-on
        self.regs[self.PRESCALE] = 0x1E  # 200 Hz
        for ch in range(16):
            self.regs[self.LED0 + 4 * ch + 3] = 0x10  # full OFF

    def auto_increment(self) -> bool:
        return bool(self.regs[self.MODE1] & 0x20)

    def write_reg(self, reg: int, value: int) -> None:
        if reg == self.PRESCALE and not self.regs[self.MODE1] & 0x10:
            return  # PRE_SCALE writes are blocked unless SLEEP is set
        self.regs[reg] = value

    def read_reg(self, reg: int) -> int:
        return self.regs[reg]

    def frequency_hz(self) -> float:
        return self.osc_hz / 4096 / (self.regs[self.PRESCALE] + 1)

    def channel(self, ch: int) -> tuple[int, int]:
        """(ON, OFF) counts of channel ``ch`` (13 bits: bit 12 is full on/off)."""
        base = self.LED0 + 4 * ch
        on, off = struct.unpack("<HH", bytes(self.regs[base:base + 4]))
        return on, off

    def pulse_us(self, ch: int) -> float | None:
        """Pulse width the chip outputs on ``ch``, µs (None when full off or asleep)."""
        on, off = self.channel(ch)
        if off & 0x1000 or self.regs[self.MODE1] & 0x10:
            return None
        return ((off - on) % 4096) / 4096 / self.frequency_hz() * 1e6


class Bno055Model(RegisterDevice):
    """BNO055 register map (page 0 data, page 1 config) in the reset units (deg, dps)."""

    CHIP_ID, PAGE, GYR, EUL, QUA, CALIB, UNIT, OPR, PWR, TRIG = (
        0x00, 0x07, 0x14, 0x1A, 0x20, 0x35, 0x3B, 0x3D, 0x3E, 0x3F)
    FUSION = frozenset({0x08, 0x09, 0x0A, 0x0B, 0x0C})
    WITH_GYRO = frozenset({0x03, 0x05, 0x06, 0x07, 0x08, 0x0B, 0x0C})

    def __init__(self, address: int = 0x28):
        super().__init__(address)
        self.resets = 0
        self.quat = (1.0, 0.0, 0.0, 0.0)
        self.gyro_rad_s = (0.0, 0.0, 0.0)
        self.calib = (3, 3, 3, 3)
        self._power_on()

    def _power_on(self) -> None:
        self.pages = [bytearray(128), bytearray(128)]
        self.pages[0][self.CHIP_ID] = 0xA0
        self.pages[0][self.UNIT] = 0x80
        self.pages[1][0x08] = 0x0D  # ACC_Config reset value

    @property
    def mode(self) -> int:
        return self.pages[0][self.OPR] & 0x0F

    def write_reg(self, reg: int, value: int) -> None:
        page = self.pages[0][self.PAGE] & 1
        if reg == self.PAGE:
            self.pages[0][self.PAGE] = value & 1
            self.pages[1][self.PAGE] = value & 1
            return
        if page == 0 and reg == self.TRIG and value & 0x20:
            self.resets += 1
            self._power_on()
            return
        self.pages[page][reg & 0x7F] = value

    def read_reg(self, reg: int) -> int:
        page = self.pages[0][self.PAGE] & 1
        if page == 0:
            data = self._data(reg)
            if data is not None:
                return data
        return self.pages[page][reg & 0x7F]

    def _data(self, reg: int) -> int | None:
        if self.QUA <= reg < self.QUA + 8:
            vals = ([round(v * (1 << 14)) for v in self.quat] if self.mode in self.FUSION
                    else [0, 0, 0, 0])
            return struct.pack("<hhhh", *vals)[reg - self.QUA]
        if self.GYR <= reg < self.GYR + 6:
            vals = ([round(math.degrees(v) * 16) for v in self.gyro_rad_s]
                    if self.mode in self.WITH_GYRO else [0, 0, 0])
            return struct.pack("<hhh", *vals)[reg - self.GYR]
        if reg == self.CALIB:
            s, g, a, m = self.calib
            return (s << 6) | (g << 4) | (a << 2) | m
        return None


def no_sleep_bno055(monkeypatch) -> None:
    """Skip the BNO055 driver's 0.7 s reset wait (the register model resets at once)."""
    import time as _time

    import adafruit_bno055

    monkeypatch.setattr(adafruit_bno055, "time",
                        types.SimpleNamespace(sleep=lambda s: None, monotonic=_time.monotonic))


# --------------------------------------------------------------------------------------- pins


def mock_factory() -> MockFactory:
    """A fresh gpiozero mock pin factory whose pins can do PWM."""
    return MockFactory(pin_class=MockPWMPin)


def test_airframe(counts_per_rev: int = 200):
    """f550 with a coarse encoder so rig tests emit few edges (scaling is tested separately)."""
    af = load_airframe("f550")
    return af.model_copy(update={"slider": af.slider.model_copy(
        update={"encoder_counts_per_rev": counts_per_rev})})


def test_config(**slider_changes):
    cfg = load_hardware_config()
    if slider_changes:
        cfg = cfg.model_copy(update={"slider": cfg.slider.model_copy(update=slider_changes)})
    return cfg


test_airframe.__test__ = False  # helpers, not tests
test_config.__test__ = False

_SEQ = [(0, 0), (1, 0), (1, 1), (0, 1)]  # A leads B when d_c grows


class Vl53l1xModel(RegisterDevice):
    """VL53L1X as its driver sees it: 16-bit register addresses (big-endian, the first two
    bytes of a write), the model id at 0x010F, the data-ready bit 0 of GPIO__TIO_HV_STATUS
    (0x0031; GPIO_HV_MUX__CTRL 0x0030 bit 4 clear: ready reads 1), the range status (0x0089,
    0x09 = valid) and the range in mm (0x0096, big-endian)."""

    def __init__(self, address: int = 0x29):
        super().__init__(address)
        self.regs = bytearray(0x10000)
        self.regs[0x010F:0x0112] = bytes([0xEA, 0xCC, 0x10])
        self.regs[0x0030] = 0x00              # polarity bit 4 clear: data ready when bit0 = 1
        self.ranging = False
        self.range_mm: int | None = 500
        self.clears = 0
        self._ready = False

    def write(self, data: bytes) -> None:
        if not data:
            return
        self.writes.append(bytes(data))
        self.ptr = (data[0] << 8) | data[1]
        for i, b in enumerate(data[2:]):
            self.write_reg(self.ptr + i, b)

    def read(self, n: int) -> bytes:
        out = bytes(self.read_reg(self.ptr + i) for i in range(n))
        return out

    def new_sample(self, range_mm: int | None) -> None:
        """The chip finishes a measurement: None is an invalid range status."""
        self.range_mm = range_mm
        self._ready = True

    def write_reg(self, reg: int, value: int) -> None:
        self.regs[reg] = value
        if reg == 0x0087:
            self.ranging = value == 0x40
            self._ready = self.ranging          # the first measurement completes at once
        elif reg == 0x0086 and value == 0x01:
            self.clears += 1
            self._ready = False

    def read_reg(self, reg: int) -> int:
        if reg == 0x0031:
            return 0x01 if self._ready else 0x00
        if reg == 0x0089:
            return 0x09 if self.range_mm is not None else 0x04   # 4: out of bounds
        if reg in (0x0096, 0x0097):
            mm = self.range_mm or 0
            return (mm >> 8) & 0xFF if reg == 0x0096 else mm & 0xFF
        return self.regs[reg]


class Ads1115Model(RegisterDevice):
    """ADS1115: a pointer byte, then 16-bit registers (big-endian); a config write with OS set
    starts a single-shot conversion of the MUX's channel, done at once (OS reads 1); the
    conversion register holds volts / LSB of the PGA's range (gain 1: ±4.096 V)."""

    PGA_V: ClassVar[dict[int, float]] = {0: 6.144, 1: 4.096, 2: 2.048, 3: 1.024, 4: 0.512, 5: 0.256}

    def __init__(self, address: int = 0x48):
        super().__init__(address)
        self.volts = [0.0, 3.3, 0.0, 0.0]       # A0..A3
        self.config = 0x8583
        self.conversion = 0
        self.conversions = 0
        self._buf = bytearray()

    def write(self, data: bytes) -> None:
        if not data:
            return
        self.writes.append(bytes(data))
        self.ptr = data[0]
        if len(data) == 3:
            value = (data[1] << 8) | data[2]
            if self.ptr == 0x01:
                self.config = value & 0x7FFF
                if value & 0x8000:
                    self._convert()

    def _convert(self) -> None:
        mux = (self.config >> 12) & 0x7
        if mux < 4:
            raise AssertionError("differential inputs are not used by the holder")
        fs = self.PGA_V[(self.config >> 9) & 0x7]
        code = round(self.volts[mux - 4] / fs * 32768)
        self.conversion = max(-32768, min(32767, code)) & 0xFFFF
        self.conversions += 1

    def read(self, n: int) -> bytes:
        v = self.conversion if self.ptr == 0x00 else (self.config | 0x8000)
        return bytes([(v >> 8) & 0xFF, v & 0xFF])[:n]


class SliderRig:
    """The slider's mechanics behind the mock pins.

    Speed = duty × ``v_full`` (m/s), the counterweight stops at hard stops 1 mm beyond the
    switches; the start switch is pressed for d_c ≤ d_c_min, the end switch for d_c ≥ d_c_max.
    ``jam`` freezes the counterweight (a jammed belt); ``encoder_dead`` stops the edges;
    ``end_stuck`` holds the end switch closed.
    """

    def __init__(self, factory: MockFactory, cfg, af, pos_m: float, v_full: float = 0.3):
        s = cfg.slider
        self.cfg, self.af = cfg, af
        self.f = factory
        self.pos = pos_m
        self.v_full = v_full
        self.jam = False
        self.encoder_dead = False
        self.end_stuck = False
        self.reverse_wiring = False
        self.m_per_count = af.slider.metres_per_count
        self.lo, self.hi = af.slider.d_c_min_m, af.slider.d_c_max_m
        self.count = round(pos_m / self.m_per_count)
        self.a, self.b = factory.pin(s.encoder_a_pin), factory.pin(s.encoder_b_pin)
        self.start, self.end = factory.pin(s.start_switch_pin), factory.pin(s.end_switch_pin)
        self.bounces = 0

    def duty(self) -> float:
        s = self.cfg.slider
        if s.driver == "pwm_dir":
            mag = float(self.f.pin(s.pwm_pin).state)
            d = -mag if self.f.pin(s.dir_pin).state else mag
        else:
            d = float(self.f.pin(s.in1_pin).state) - float(self.f.pin(s.in2_pin).state)
        return -d if self.reverse_wiring else d

    def _set(self, pin, level: int) -> None:
        if int(pin.state) != level:
            pin.drive_high() if level else pin.drive_low()

    def _press(self, pin, pressed: bool) -> None:
        self._set(pin, 0 if pressed else 1)  # switches close to GND (active low, pull-up)

    def emit(self, n: int) -> None:
        """Emit |n| quadrature steps (n > 0: A leads B)."""
        idx = _SEQ.index((int(self.a.state), int(self.b.state)))
        for _ in range(abs(n)):
            idx = (idx + (1 if n > 0 else -1)) % 4
            a, b = _SEQ[idx]
            self._set(self.a, a)
            self._set(self.b, b)

    def step(self, dt: float) -> None:
        if not self.jam:
            self.pos = min(max(self.pos + self.duty() * self.v_full * dt, self.lo - 0.001),
                           self.hi + 0.001)
        target = round(self.pos / self.m_per_count)
        if not self.encoder_dead and target != self.count:
            self.emit(target - self.count)
        self.count = target if not self.encoder_dead else self.count
        self._press(self.start, self.pos <= self.lo)
        self._press(self.end, self.end_stuck or self.pos >= self.hi)

    async def run(self, dt: float = 0.0005) -> None:
        while True:
            await asyncio.sleep(dt)
            self.step(dt)


# --------------------------------------------------------------------------------------- tests
