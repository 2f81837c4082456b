"""Test doubles for the Pi drivers, and tests that the doubles behave like the datasheets.

- :class:`FakeI2C`: the busio.I2C interface (try_lock/unlock/scan/writeto/readfrom_into/
  writeto_then_readfrom) over register models of the chips. The REAL adafruit_pca9685 and
  adafruit_bno055 drivers talk to it, so the driver code that runs on the Pi is under test.
- :class:`Pca9685Model`: MODE1 (SLEEP, AI), PRE_SCALE (writable only while asleep), LEDn_ON/OFF.
- :class:`Bno055Model`: chip id, page select, OPR_MODE, SYS_TRIGGER reset, CALIB_STAT, quaternion
  and gyro data (only in the modes that produce them), in the chip's default units.
- :class:`SliderRig`: the slider's mechanics on gpiozero mock pins: reads the H-bridge pins,
  moves the counterweight, emits quadrature edges on the encoder pins and presses the switches.
"""

from __future__ import annotations

import struct

import pytest

gpiozero = pytest.importorskip("gpiozero")

from helpers.hw_fakes import (  # noqa: E402
    Bno055Model,
    FakeI2C,
    Pca9685Model,
    SliderRig,
    mock_factory,
    test_airframe,
    test_config,
)


def test_pca9685_model_blocks_prescale_while_awake():
    pca = Pca9685Model()
    bus = FakeI2C(pca)
    assert bus.try_lock()
    bus.writeto(0x40, bytes([0x00, 0x00]))  # wake
    bus.writeto(0x40, bytes([0xFE, 0x79]))
    assert pca.regs[0xFE] == 0x1E
    bus.writeto(0x40, bytes([0x00, 0x10]))  # sleep
    bus.writeto(0x40, bytes([0xFE, 0x79]))
    assert pca.regs[0xFE] == 0x79
    bus.unlock()


def test_pca9685_model_auto_increment_only_with_ai_bit():
    pca = Pca9685Model()
    bus = FakeI2C(pca)
    bus.try_lock()
    bus.writeto(0x40, bytes([0x06, 1, 2, 3, 4]))
    assert pca.regs[0x06] == 4 and pca.regs[0x07] == 0  # no AI: every byte to LED0_ON_L
    bus.writeto(0x40, bytes([0x00, 0x20]))
    bus.writeto(0x40, bytes([0x06, 1, 2, 3, 4]))
    assert list(pca.regs[0x06:0x0A]) == [1, 2, 3, 4]
    bus.unlock()


def test_fake_bus_refuses_absent_address_and_unlocked_use():
    bus = FakeI2C(Pca9685Model())
    with pytest.raises(AssertionError):
        bus.writeto(0x40, b"\x00")
    bus.try_lock()
    assert not bus.try_lock()
    with pytest.raises(OSError):
        bus.writeto(0x41, b"\x00")
    bus.unlock()


def test_bno055_model_data_only_in_fusion_mode():
    bno = Bno055Model()
    bno.quat = (0.0, 1.0, 0.0, 0.0)
    bus = FakeI2C(bno)
    bus.try_lock()
    buf = bytearray(8)
    bus.writeto_then_readfrom(0x28, bytes([0x20]), buf)
    assert struct.unpack("<hhhh", buf) == (0, 0, 0, 0)  # CONFIG mode after power-on
    bus.writeto(0x28, bytes([0x3D, 0x0C]))
    bus.writeto_then_readfrom(0x28, bytes([0x20]), buf)
    assert struct.unpack("<hhhh", buf) == (0, 1 << 14, 0, 0)
    bus.unlock()


def test_slider_rig_emits_gray_code():
    f = mock_factory()
    cfg, af = test_config(), test_airframe()
    a = f.pin(cfg.slider.encoder_a_pin)
    b = f.pin(cfg.slider.encoder_b_pin)
    a.drive_high()
    b.drive_high()
    rig = SliderRig(f, cfg, af, 0.1)
    seen = []
    for _ in range(4):
        rig.emit(1)
        seen.append((int(a.state), int(b.state)))
    assert seen == [(0, 1), (0, 0), (1, 0), (1, 1)]
