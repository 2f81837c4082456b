"""The rangefinders and the brush holder's travel sensor (issue 17): the REAL
adafruit_vl53l1x and adafruit_ads1x15 drivers on register models of the chips (a fake I2C
bus), the autopilot's DISTANCE_SENSOR fed with real pymavlink messages."""

from __future__ import annotations

import pytest

pytest.importorskip("adafruit_vl53l1x")
pytest.importorskip("adafruit_ads1x15")
from pymavlink.dialects.v20 import common as mavlink2

from hardware.interfaces import (
    DeviceFault,
    HardwareError,
    HolderTravel,
    Rangefinder,
    holder_force,
)
from hardware.pi.holder import Ads1115HolderTravel
from hardware.pi.rangefinder import AutopilotRangefinder, Vl53l1xRangefinder
from helpers.hw_fakes import Ads1115Model, FakeI2C, Vl53l1xModel


class Clock:
    t = 7.0

    def __call__(self):
        return self.t


@pytest.fixture
def vl(monkeypatch):
    import adafruit_vl53l1x
    monkeypatch.setattr(adafruit_vl53l1x.time, "sleep", lambda s: None)
    chip = Vl53l1xModel()
    return Vl53l1xRangefinder(FakeI2C(chip), clock=Clock()), chip


def test_vl53l1x_opens_short_mode_narrow_roi_and_ranges(vl):
    rf, chip = vl
    assert isinstance(rf, Rangefinder)
    assert chip.ranging
    assert chip.regs[0x004B] == 0x14             # short distance mode
    assert chip.regs[0x0080] == 0x33             # ROI 4 x 4 SPADs: ((4-1) << 4) | (4-1)
    assert rf.max_range_m == pytest.approx(1.3)
    chip.new_sample(437)
    s = rf.read()
    assert s.range_m == pytest.approx(0.437) and s.t == 7.0
    assert rf.read() is None                     # nothing new until the chip measures again
    chip.new_sample(None)                        # a bad range status: no target
    assert rf.read().range_m is None
    chip.new_sample(20)                          # 2 cm: below the part's minimum
    assert rf.read().range_m is None


def test_vl53l1x_wrong_chip_and_bus_errors(monkeypatch, vl):
    import adafruit_vl53l1x
    monkeypatch.setattr(adafruit_vl53l1x.time, "sleep", lambda s: None)
    chip = Vl53l1xModel()
    chip.regs[0x010F] = 0x00
    with pytest.raises(HardwareError, match="unusable"):
        Vl53l1xRangefinder(FakeI2C(chip))
    with pytest.raises(HardwareError, match="unusable"):
        Vl53l1xRangefinder(FakeI2C())           # nothing at 0x29
    with pytest.raises(HardwareError, match="roi"):
        Vl53l1xRangefinder(FakeI2C(Vl53l1xModel()), roi=(2, 2))
    rf, chip = vl
    rf._i2c.fail = True
    with pytest.raises(DeviceFault) as ei:
        rf.read()
    assert ei.value.kind.value == "I2C read failed"
    rf._i2c.fail = False
    rf.close()
    rf.close()
    assert not chip.ranging
    with pytest.raises(HardwareError, match="after close"):
        rf.read()


def _distance_sensor(cm, *, sid=0, orientation=25, quality=100, lo=10, hi=1200):
    return mavlink2.MAVLink_distance_sensor_message(
        time_boot_ms=1, min_distance=lo, max_distance=hi, current_distance=cm, type=0, id=sid,
        orientation=orientation, covariance=255, horizontal_fov=0.0, vertical_fov=0.0,
        quaternion=[0, 0, 0, 0], signal_quality=quality)


def test_autopilot_rangefinder_takes_its_sensor_in_metres():
    rf = AutopilotRangefinder(clock=Clock())
    assert isinstance(rf, Rangefinder)
    assert rf.read() is None
    m = _distance_sensor(123)
    m2 = mavlink2.MAVLink(None).decode(bytearray(m.pack(mavlink2.MAVLink(None))))  # the wire
    assert rf.update(m2).range_m == pytest.approx(1.23)
    assert rf.read().range_m == pytest.approx(1.23) and rf.read() is None
    assert (rf.min_range_m, rf.max_range_m) == (0.1, 12.0)
    assert rf.update(_distance_sensor(5)).range_m is None          # below min_distance
    assert rf.update(_distance_sensor(300, quality=1)).range_m is None   # invalid signal
    assert rf.update(_distance_sensor(300, sid=1)) is None         # another sensor
    assert rf.update(_distance_sensor(300, orientation=0)) is None  # looking forward
    assert rf.update(object()) is None                             # not a DISTANCE_SENSOR


def test_holder_force_is_preload_then_hooke():
    assert holder_force(0.0, 200.0, 0.5) == 0.0
    assert holder_force(0.01, 200.0, 0.5) == pytest.approx(2.5)


@pytest.fixture
def holder():
    adc = Ads1115Model()
    h = Ads1115HolderTravel(FakeI2C(adc), travel_m=0.02, stiffness_n_m=200.0, preload_n=0.5,
                            ratio_free=0.1, ratio_full=0.9, clock=Clock())
    return h, adc


def test_holder_compression_and_force_ratiometric(holder):
    h, adc = holder
    assert isinstance(h, HolderTravel)
    adc.volts[:2] = [0.5 * 3.3, 3.3]            # half way: 0.5 = 0.1 + 0.5 x 0.8
    s = h.read()
    assert s.compression_m == pytest.approx(0.01, abs=2e-6)
    assert s.force_n == pytest.approx(2.5, abs=1e-3) and s.valid and s.t == 7.0
    adc.volts[:2] = [0.5 * 3.0, 3.0]            # the supply sags: the same position
    assert h.read().compression_m == pytest.approx(0.01, abs=2e-6)
    adc.volts[:2] = [0.1 * 3.3, 3.3]            # free length: off the panel
    assert h.read().force_n == 0.0
    assert adc.conversions == 6                 # one single-shot conversion per channel


def test_holder_broken_wire_is_an_invalid_sample_and_bus_errors_a_fault(holder):
    h, adc = holder
    adc.volts[:2] = [0.0, 3.3]                  # the wiper reads 0: below the span
    s = h.read()
    assert not s.valid and s.compression_m == 0.0
    adc.volts[:2] = [0.0, 0.0]                  # no supply
    assert not h.read().valid
    h._i2c.fail = True
    with pytest.raises(DeviceFault):
        h.read()
    h.close()
    h.close()
    with pytest.raises(HardwareError, match="after close"):
        h.read()


def test_holder_bad_calibration_and_absent_chip_are_refused():
    with pytest.raises(HardwareError, match="apart"):
        Ads1115HolderTravel(FakeI2C(Ads1115Model()), ratio_free=0.5, ratio_full=0.52)
    with pytest.raises(HardwareError, match="unusable"):
        Ads1115HolderTravel(FakeI2C())


async def test_the_link_feeds_distance_sensor_to_the_autopilot_rangefinder():
    """companion.vehicle's telemetry hands each DISTANCE_SENSOR (packed and parsed by
    pymavlink) to its listeners: ``fly --connect`` adds the autopilot rangefinder's update."""
    from types import SimpleNamespace

    from companion.vehicle.telemetry import TELEMETRY_TYPES, TelemetryPlugin

    assert "DISTANCE_SENSOR" in TELEMETRY_TYPES
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    rf = AutopilotRangefinder(clock=Clock())
    ap = SimpleNamespace(telemetry=SimpleNamespace(), distance_listeners=[rf.update])
    plugin = TelemetryPlugin(ap)
    for cm, sid in ((87, 0), (300, 1)):        # the second is another sensor's: not taken
        plugin._update(mav.decode(bytearray(_distance_sensor(cm, sid=sid).pack(mav))))
    got = rf.read()
    assert got is not None and got.range_m == pytest.approx(0.87)
    assert rf.read() is None
