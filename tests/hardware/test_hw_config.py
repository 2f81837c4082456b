"""The hardware config file: the shipped preset, and every kind of wrong pin map refused with
file, field, value and reason before any pin is touched."""

from __future__ import annotations

import copy
import tomllib

import pytest

from hardware.config import (
    BCM_TO_HEADER,
    hardware_preset_path,
    load_hardware_config,
    parse_hardware_config,
)
from mission.errors import HardwareConfigError, PanelsweepError

PRESET = tomllib.loads(hardware_preset_path("pi-default").read_text())


def variant(**changes) -> dict:
    """The preset with dotted-path changes (``slider.pwm_pin=5``); value None deletes the key."""
    d = copy.deepcopy(PRESET)
    for path, value in changes.items():
        *parents, key = path.split("__")
        node = d
        for p in parents:
            node = node.setdefault(p, {})
        if value is None:
            node.pop(key, None)
        else:
            node[key] = value
    return d


def problems(data: dict) -> list:
    with pytest.raises(HardwareConfigError) as ei:
        parse_hardware_config(data, "hw.toml")
    return ei.value.problems


def one(data: dict, field: str) -> str:
    """The reason given for ``field`` (and check file/field/value are in the message)."""
    ps = [p for p in problems(data) if p.field == field]
    assert ps, f"no problem reported for {field}: {problems(data)}"
    text = str(ps[0])
    assert text.startswith("hw.toml: ") and field in text
    return ps[0].reason


def test_default_preset_loads_and_maps_every_device():
    cfg = load_hardware_config()
    assert cfg.name == "pi-default" and cfg.source.endswith("pi-default.toml")
    pins = cfg.gpio_pins()
    assert len(set(pins.values())) == len(pins)  # no pin twice
    assert all(p in BCM_TO_HEADER for p in pins.values())
    assert cfg.servos.backend == "pca9685"
    assert (cfg.servos.q1.channel, cfg.servos.q2.channel) == (0, 1)
    assert cfg.slider.debounce_s == pytest.approx(0.005)
    assert cfg.slider.homing_backoff_m == pytest.approx(0.005)
    assert cfg.imu.address == 0x28 and cfg.servos.pca9685_address == 0x40


def test_same_pin_twice_names_both_fields():
    reason = one(variant(slider__encoder_b_pin=5), "slider.encoder_b_pin")
    assert "BCM 5" in reason and "slider.encoder_a_pin" in reason and "header pin 29" in reason


def test_pin_not_on_header():
    assert "40-pin header" in one(variant(brush__pin=33), "brush.pin")


def test_i2c_pins_reserved_while_bus_1_is_used():
    assert "I2C1 SDA" in one(variant(brush__pin=2), "brush.pin")


def test_uart_pins_reserved_for_telem2_unless_freed():
    assert "TELEM2" in one(variant(slider__start_switch_pin=14), "slider.start_switch_pin")
    cfg = parse_hardware_config(variant(slider__start_switch_pin=14, telem2_uart=False), "hw.toml")
    assert cfg.slider.start_switch_pin == 14


def test_eeprom_pins_reserved():
    assert "EEPROM" in one(variant(slider__end_switch_pin=0), "slider.end_switch_pin")


def test_pigpio_servos_need_two_hardware_pwm_channels():
    base = dict(servos__backend="pigpio")
    assert "BCM 12, 13, 18, 19" in one(variant(**base, servos__q1__pin=4), "servos.q1.pin")
    assert "channel 0" in one(variant(**base, servos__q2__pin=18), "servos.q2.pin")
    reason = one(variant(**base, slider__pwm_pin=19), "slider.pwm_pin")
    assert "hardware PWM channel 1" in reason
    cfg = parse_hardware_config(variant(**base), "hw.toml")
    assert cfg.gpio_pins()["servos.q1.pin"] == 12


def test_pigpio_backend_needs_pins():
    assert "missing" in one(variant(servos__backend="pigpio", servos__q2__pin=None),
                            "servos.q2.pin")


def test_two_pwm_driver_needs_both_inputs():
    reason = one(variant(slider__driver="two_pwm", slider__in1_pin=22), "slider.in2_pin")
    assert "two_pwm" in reason


def test_i2c_addresses():
    assert "0x40-0x77" in one(variant(servos__pca9685_address=0x20), "servos.pca9685_address")
    assert "ALL CALL" in one(variant(servos__pca9685_address=0x70), "servos.pca9685_address")
    assert "0x28" in one(variant(imu__address=0x40), "imu.address")
    ps = problems(variant(imu__address=0x100))
    assert any(p.field == "imu.address" and p.value == 0x100 for p in ps)


def test_pca_channels_distinct():
    assert "servos.q1.channel" in one(variant(servos__q2__channel=0), "servos.q2.channel")


def test_imu_mounting_must_be_a_rotation():
    assert "right-handed" in one(variant(imu__mounting=["+y", "+x", "+z"]), "imu.mounting")
    assert "exactly once" in one(variant(imu__mounting=["+y", "+y", "-z"]), "imu.mounting")
    parse_hardware_config(variant(imu__mounting=["+x", "+y", "+z"]), "hw.toml")


def test_types_ranges_and_unknown_keys():
    ps = problems(variant(slider__pwm_pn=16, servos__q1__direction=2, slider__debounce_ms=-1))
    by_field = {p.field: p for p in ps}
    assert by_field["slider.pwm_pn"].reason == "unknown key"
    assert by_field["servos.q1.direction"].value == 2
    assert by_field["slider.debounce_ms"].value == -1


def test_every_problem_reported_at_once():
    ps = problems(variant(brush__pin=33, slider__encoder_b_pin=5, imu__address=0x30))
    assert {p.field for p in ps} >= {"brush.pin", "slider.encoder_b_pin", "imu.address"}


def test_file_errors(tmp_path):
    with pytest.raises(HardwareConfigError, match="no such file"):
        load_hardware_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(HardwareConfigError, match="not valid TOML"):
        load_hardware_config(bad)
    clash = tmp_path / "clash.toml"
    clash.write_text(hardware_preset_path("pi-default").read_text()
                     .replace("end_switch_pin = 27", "end_switch_pin = 17"))
    with pytest.raises(PanelsweepError) as ei:
        load_hardware_config(clash)
    msg = str(ei.value)
    assert str(clash) in msg and "slider.end_switch_pin = 17" in msg
    assert "already used by slider.start_switch_pin" in msg


# ---- issue 17: the rangefinder and the brush holder's travel sensor --------------------------

def test_issue17_sensors_default_to_none_and_load_when_named():
    cfg = load_hardware_config()
    assert cfg.rangefinder.source == "none" and cfg.holder.source == "none"
    cfg = parse_hardware_config(variant(rangefinder__source="vl53l1x", holder__source="ads1115"),
                                "hw.toml")
    assert cfg.rangefinder.address == 0x29 and cfg.rangefinder.roi_spads == (4, 4)
    assert cfg.holder.ratio_free == 0.1 and cfg.uses_i2c()


@pytest.mark.parametrize("changes,field,reason", [
    ({"rangefinder__source": "vl53l1x", "imu__address": 0x29}, "rangefinder.address",
     "already used by imu.address"),
    ({"rangefinder__source": "vl53l1x", "rangefinder__distance_mode": 2,
      "rangefinder__timing_budget_ms": 15}, "rangefinder.timing_budget_ms", "short distance"),
    ({"holder__source": "ads1115", "holder__address": 0x50}, "holder.address", "0x48-0x4B"),
    ({"holder__source": "ads1115", "holder__ratio_full": 0.12}, "holder.ratio_full",
     "calibrate the travel"),
    ({"holder__source": "ads1115", "holder__address": 0x40, "servos__pca9685_address": 0x40},
     "holder.address", "0x48-0x4B"),
    ({"rangefinder__roi_spads": [2, 4]}, "rangefinder.roi_spads", "greater than or equal to 4"),
    ({"holder__ratio_free": 1.5}, "holder.ratio_free", "less than or equal to 1"),
    ({"rangefinder__source": "tfmini"}, "rangefinder.source", "'vl53l1x'"),
])
def test_issue17_sensor_config_problems_name_field_and_reason(changes, field, reason):
    got = [p for p in problems(variant(**changes)) if p.field.startswith(field)]
    assert got and reason in got[0].reason, [str(p) for p in problems(variant(**changes))]
