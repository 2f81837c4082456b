"""The brush driver on gpiozero mock pins: PWM duty, relay mode, polarity, safe close."""

from __future__ import annotations

import pytest

pytest.importorskip("gpiozero")
from hardware.config import BrushConfig
from hardware.interfaces import Brush, HardwareError
from hardware.pi.brush import PiBrush
from helpers.hw_fakes import mock_factory


def test_pwm_duty_and_clipping():
    f = mock_factory()
    b = PiBrush(BrushConfig(pin=24, pwm_frequency_hz=2000), pin_factory=f)
    assert isinstance(b, Brush)
    pin = f.pin(24)
    assert pin.state == 0 and b.duty() == 0.0  # starts off
    assert pin.frequency == 2000
    b.set_duty(0.4)
    assert pin.state == pytest.approx(0.4) and b.duty() == pytest.approx(0.4)
    b.set_duty(1.7)
    assert pin.state == 1.0
    b.set_duty(-0.3)
    assert pin.state == 0.0
    with pytest.raises(HardwareError):
        b.set_duty(float("inf"))
    b.close()


def test_relay_mode_and_active_low():
    f = mock_factory()
    b = PiBrush(BrushConfig(mode="relay", pin=25, active_high=False), pin_factory=f)
    pin = f.pin(25)
    assert pin.state == 1  # active low: off = high
    b.set_duty(0.2)
    assert pin.state == 0 and b.duty() == 1.0
    b.set_duty(0.0)
    assert pin.state == 1 and b.duty() == 0.0
    b.close()


def test_close_turns_off_releases_and_is_idempotent():
    f = mock_factory()
    b = PiBrush(BrushConfig(pin=24), pin_factory=f)
    b.set_duty(0.8)
    b.close()
    b.close()
    pin = f.pin(24)
    assert pin.state == 0 and b.duty() == 0.0 and pin.function == "input"
    with pytest.raises(HardwareError, match="after close"):
        b.set_duty(0.5)


def test_relay_is_switched_off_before_the_pin_is_released():
    from gpiozero.pins.mock import MockFactory

    f = MockFactory()  # plain pins: a released one keeps its level (a PWM mock pin drops to 0)
    b = PiBrush(BrushConfig(mode="relay", pin=25), pin_factory=f)
    b.set_duty(1.0)
    pin = f.pin(25)
    assert pin.state == 1
    b.close()
    assert pin.state == 0 and pin.function == "input"
