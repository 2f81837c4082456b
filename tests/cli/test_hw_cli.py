"""``panelsweep hw check``: the self-test logic on the pi drivers (mock pins, fake I2C chips and a
slider rig at the paper's 13.4 mm/s), its failure reports, the no-hardware exit 2, and the
``--hardware sim`` run against the standalone simulated machine."""

from __future__ import annotations

import asyncio
import glob
import math
import subprocess
import sys

import pytest

pytest.importorskip("gpiozero")
from companion.cli.hw import SAFE_LINK_DEG, run_self_test
from hardware.config import load_hardware_config
from hardware.factory import open_hardware
from helpers.hw_fakes import (
    Bno055Model,
    FakeI2C,
    Pca9685Model,
    SliderRig,
    mock_factory,
    no_sleep_bno055,
)
from mission.airframe import load_airframe
from sim_bridge.clock import run_lockstep

AF = load_airframe("f550")


def self_test_on_mock_pi(tweak=None, plot=None):
    cfg = load_hardware_config()
    pca, bno = Pca9685Model(), Bno055Model()
    bno.quat = (math.cos(0.02), math.sin(0.02), 0.0, 0.0)  # 2.3° nose up, on the bench

    async def main():
        loop = asyncio.get_running_loop()
        f = mock_factory()
        hw = open_hardware(cfg, AF, "pi", pin_factory=f, i2c=FakeI2C(pca, bno), clock=loop.time)
        rig = SliderRig(f, cfg, AF, 0.06, v_full=AF.slider.max_speed_m_s)
        if tweak:
            tweak(rig, bno)
        task = asyncio.create_task(rig.run(0.002))
        try:
            results = await run_self_test(hw, AF, plot=plot)
        finally:
            task.cancel()
        return results, f, cfg

    results, f, cfg = run_lockstep(main())
    return {(r.device, r.check): r for r in results}, pca, f, cfg


@pytest.fixture(autouse=True)
def _fast_bno(monkeypatch):
    no_sleep_bno055(monkeypatch)


def test_self_test_passes_on_a_healthy_machine(tmp_path):
    png = tmp_path / "hw.png"
    res, pca, f, cfg = self_test_on_mock_pi(plot=str(png))
    bad = {k: (r.status, r.detail) for k, r in res.items() if r.status != "PASS"}
    assert not bad, bad
    assert len(res) == 7
    # both servos were left at the safe pose: servo 105°, 115°
    assert pca.pulse_us(0) == pytest.approx(500 + (180 - SAFE_LINK_DEG[0]) / 180 * 2000, abs=5)
    assert pca.pulse_us(1) == pytest.approx(500 + (180 - SAFE_LINK_DEG[1]) / 180 * 2000, abs=5)
    assert "calibration sys 3" in res[("imu-bno055", "reading, calibration")].detail
    assert "+2.3°" in res[("imu-bno055", "reading, calibration")].detail
    # everything safe afterwards
    assert f.pin(cfg.slider.pwm_pin).state == 0 and f.pin(cfg.brush.pin).state == 0
    assert png.stat().st_size > 10_000


def test_self_test_reports_each_broken_device():
    def break_things(rig, bno):
        rig.end_stuck = True
        bno.calib = (1, 3, 2, 0)

    res, *_ = self_test_on_mock_pi(break_things)
    sw = res[("slider", "limit switches")]
    assert sw.status == "FAIL" and "end switch reads pressed" in sw.detail
    imu = res[("imu-bno055", "reading, calibration")]
    assert imu.status == "FAIL" and "not calibrated" in imu.detail
    assert res[("brush", "pulse")].status == "PASS"
    assert res[("servo-q1", "safe angle and back")].status == "PASS"


def test_self_test_reports_a_jammed_slider():
    def jam(rig, bno):
        rig.jam = True

    res, *_ = self_test_on_mock_pi(jam)
    home = res[("slider", "homing")]
    assert home.status == "FAIL" and "stall" in home.detail
    assert res[("slider", "short move, encoder")].status == "SKIP"


def test_self_test_reports_a_reversed_encoder():
    def reverse(rig, bno):
        rig.m_per_count = -rig.m_per_count  # channels A/B swapped in the harness
        rig.count = round(rig.pos / rig.m_per_count)

    res, *_ = self_test_on_mock_pi(reverse)
    home = res[("slider", "homing")]
    assert home.status == "FAIL" and "invert_encoder" in home.detail


@pytest.mark.skipif(bool(glob.glob("/dev/i2c-*") or glob.glob("/dev/gpiochip*")),
                    reason="this machine has Pi hardware")
def test_cli_without_hardware_exits_2_and_says_so():
    r = subprocess.run([sys.executable, "-m", "companion", "hw", "check", "--hardware", "pi"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "no Raspberry Pi hardware" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_bad_config_exits_2_one_line(tmp_path):
    bad = tmp_path / "hw.toml"
    bad.write_text("name = 'x'\n[servos]\nbackend = 'arduino'\n")
    r = subprocess.run([sys.executable, "-m", "companion", "hw", "check", "--config", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert str(bad) in r.stderr and "servos.backend" in r.stderr


def test_cli_sim_backend_runs_the_same_self_test():
    r = subprocess.run([sys.executable, "-m", "companion", "hw", "check", "--hardware", "sim"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "PASS" in r.stdout and "FAIL" not in r.stdout


def test_hw_pins_prints_the_map_and_refuses_a_bad_one(tmp_path):
    r = subprocess.run([sys.executable, "-m", "companion", "hw", "pins"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "slider.encoder_a_pin" in r.stdout and "GPIO 5" in r.stdout and "29" in r.stdout
    bad = tmp_path / "hw.toml"
    from hardware.config import hardware_preset_path

    bad.write_text(hardware_preset_path("pi-default").read_text()
                   .replace("encoder_b_pin = 6", "encoder_b_pin = 30"))
    r = subprocess.run([sys.executable, "-m", "companion", "hw", "pins", "--config", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "slider.encoder_b_pin = 30: not a GPIO on the 40-pin header" in r.stderr
