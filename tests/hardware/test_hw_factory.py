"""open_hardware: the pi backend assembled on mock pins and fake I2C chips, refusing bad configs
before any pin is touched, one clear error when libraries are missing, and cleaning up after a
failed open."""

from __future__ import annotations

import glob
import subprocess
import sys

import pytest

pytest.importorskip("gpiozero")
from hardware.config import hardware_preset_path, load_hardware_config
from hardware.factory import open_hardware
from hardware.interfaces import Brush, HardwareError, Imu, JointServo, Slider
from hardware.pi.imu import AutopilotAttitudeImu, Bno055Imu
from helpers.hw_fakes import Bno055Model, FakeI2C, Pca9685Model, mock_factory, no_sleep_bno055
from mission.errors import HardwareConfigError


@pytest.fixture(autouse=True)
def _fast_bno(monkeypatch):
    no_sleep_bno055(monkeypatch)


def test_pi_backend_assembles_every_device_and_closes_safe():
    f = mock_factory()
    pca, bno = Pca9685Model(), Bno055Model()
    hw = open_hardware(None, "f550", "pi", pin_factory=f, i2c=FakeI2C(pca, bno))
    assert all(isinstance(s, JointServo) for s in hw.servos)
    assert isinstance(hw.slider, Slider) and isinstance(hw.brush, Brush)
    assert isinstance(hw.imu, Imu) and isinstance(hw.imu, Bno055Imu)
    assert [s.name for s in hw.servos] == ["servo-q1", "servo-q2"]
    cfg = load_hardware_config()
    hw.servos[0].set_angle(1.3)
    hw.slider.drive(0.5)
    hw.brush.set_duty(0.7)
    assert float(f.pin(cfg.slider.pwm_pin).state) == pytest.approx(0.5)
    held = pca.channel(0)
    hw.close()
    hw.close()
    assert f.pin(cfg.slider.pwm_pin).state == 0 and f.pin(cfg.brush.pin).state == 0
    assert pca.channel(0) == held and pca.pulse_us(0) is not None  # servo holds


def test_autopilot_imu_source_needs_no_bno055():
    f = mock_factory()
    cfg = load_hardware_config()
    cfg = cfg.model_copy(update={"imu": cfg.imu.model_copy(update={"source": "autopilot"})})
    hw = open_hardware(cfg, None, "pi", pin_factory=f, i2c=FakeI2C(Pca9685Model()))
    assert isinstance(hw.imu, AutopilotAttitudeImu)
    hw.close()


def test_bad_config_refused_before_any_pin_is_touched(tmp_path):
    bad = tmp_path / "hw.toml"
    bad.write_text(hardware_preset_path("pi-default").read_text().replace("pin = 24 ", "pin = 5 "))
    f = mock_factory()
    with pytest.raises(HardwareConfigError, match=r"brush\.pin = 5"):
        open_hardware(bad, None, "pi", pin_factory=f, i2c=FakeI2C(Pca9685Model(), Bno055Model()))
    assert not f.pins  # no pin was even created


def test_failed_open_closes_what_was_opened():
    f = mock_factory()
    cfg = load_hardware_config()
    with pytest.raises(HardwareError, match="no BNO055"):
        open_hardware(cfg, None, "pi", pin_factory=f, i2c=FakeI2C(Pca9685Model()))
    # the slider and brush pins were released and left off: a second open on them works
    assert f.pin(cfg.slider.pwm_pin).state == 0 and f.pin(cfg.brush.pin).state == 0
    hw = open_hardware(cfg, None, "pi", pin_factory=f, i2c=FakeI2C(Pca9685Model(), Bno055Model()))
    hw.close()


@pytest.mark.skipif(bool(glob.glob("/dev/gpiochip*")), reason="this machine has GPIO")
def test_no_gpio_here_is_a_clear_error():
    with pytest.raises(HardwareError, match="not a Raspberry Pi"):
        open_hardware(None, None, "pi")


def test_sim_backend_is_not_built_by_hardware():
    # hardware imports only mission (DESIGN.md): the CLI builds the sim machine from sim_bridge
    with pytest.raises(HardwareError, match=r"sim_bridge\.sim_hw"):
        open_hardware(None, None, "sim")


def test_unknown_backend():
    with pytest.raises(HardwareError, match="unknown hardware backend"):
        open_hardware(None, None, "arduino")  # type: ignore[arg-type]


BLOCK = ("gpiozero", "adafruit_pca9685", "adafruit_bno055", "pigpio")


def test_package_imports_without_the_libraries_and_says_what_to_install():
    code = (
        "import sys\n"
        f"for m in {BLOCK!r}: sys.modules[m] = None\n"
        "import hardware.factory, hardware.pi, hardware.pi.servos, hardware.pi.slider\n"
        "import hardware.pi.imu, hardware.pi.brush, hardware.pi.i2c, companion.cli.hw\n"
        "from hardware.interfaces import HardwareError\n"
        "try:\n"
        "    hardware.factory.open_hardware(None, None, 'pi')\n"
        "except HardwareError as e:\n"
        "    print(e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    msg = r.stdout.strip()
    assert len(msg.splitlines()) == 1
    assert "gpiozero" in msg and "adafruit-circuitpython-pca9685" in msg
    assert "adafruit-circuitpython-bno055" in msg and "pip install 'panelsweep[pi]'" in msg


def test_linux_i2c_without_the_device_file_says_how_to_enable_it():
    from hardware.pi import pi_hardware_problems
    from hardware.pi.i2c import LinuxI2C

    with pytest.raises(HardwareError, match=r"no /dev/i2c-29: enable I2C"):
        LinuxI2C(29)
    assert any("/dev/i2c-29" in p for p in pi_hardware_problems(29, need_gpio=False))
    assert pi_hardware_problems(None, need_gpio=False) == []


def test_issue17_sensors_are_built_from_the_config(monkeypatch):
    import adafruit_vl53l1x

    from hardware.factory import pi_libraries_needed
    from hardware.interfaces import HolderTravel, Rangefinder
    from helpers.hw_fakes import Ads1115Model, Vl53l1xModel

    monkeypatch.setattr(adafruit_vl53l1x.time, "sleep", lambda s: None)
    cfg = load_hardware_config()
    cfg = cfg.model_copy(update={
        "rangefinder": cfg.rangefinder.model_copy(update={"source": "vl53l1x"}),
        "holder": cfg.holder.model_copy(update={"source": "ads1115"})})
    assert {"adafruit_vl53l1x", "adafruit_ads1x15"} <= set(pi_libraries_needed(cfg))
    vl, adc = Vl53l1xModel(), Ads1115Model()
    hw = open_hardware(cfg, "f550", "pi", pin_factory=mock_factory(),
                       i2c=FakeI2C(Pca9685Model(), Bno055Model(), vl, adc))
    assert isinstance(hw.rangefinder, Rangefinder) and isinstance(hw.holder, HolderTravel)
    vl.new_sample(321)
    assert hw.rangefinder.read().range_m == pytest.approx(0.321)
    adc.volts[:2] = [0.5 * 3.3, 3.3]              # mid travel of the f550's 100 mm holder
    assert hw.holder.travel_m == 0.1
    assert hw.holder.read().compression_m == pytest.approx(0.05, abs=1e-4)
    hw.close()
    assert not vl.ranging                          # closing the set stops the rangefinder


def test_issue17_autopilot_rangefinder_needs_no_chip():
    from hardware.pi.rangefinder import AutopilotRangefinder

    cfg = load_hardware_config()
    cfg = cfg.model_copy(update={
        "rangefinder": cfg.rangefinder.model_copy(update={"source": "autopilot"})})
    hw = open_hardware(cfg, "f550", "pi", pin_factory=mock_factory(),
                       i2c=FakeI2C(Pca9685Model(), Bno055Model()))
    assert isinstance(hw.rangefinder, AutopilotRangefinder) and hw.holder is None
    hw.close()


def test_issue17_holder_needs_an_airframe_with_a_holder():
    cfg = load_hardware_config()
    cfg = cfg.model_copy(update={"holder": cfg.holder.model_copy(update={"source": "ads1115"})})
    from helpers.hw_fakes import Ads1115Model

    with pytest.raises(HardwareError, match="no spring-loaded brush holder"):
        open_hardware(cfg, "paper-bench", "pi", pin_factory=mock_factory(),
                      i2c=FakeI2C(Pca9685Model(), Bno055Model(), Ads1115Model()))
