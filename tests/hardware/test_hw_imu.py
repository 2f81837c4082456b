"""Attitude sources: the real adafruit_bno055 driver on a BNO055 register model (quaternion,
gyro and calibration registers), the mounting transform into FRD/NED, and the autopilot fallback
fed with real pymavlink ATTITUDE messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("adafruit_bno055")
from hardware.interfaces import DeviceFault, HardwareError, Imu
from hardware.pi.imu import (
    AutopilotAttitudeImu,
    Bno055Imu,
    attitude_from_bno_quaternion,
    mounting_matrix,
)
from helpers.hw_fakes import Bno055Model, FakeI2C, no_sleep_bno055

LSB_RAD = 1 / (1 << 14)  # quaternion resolution; angles good to ~2 LSB
GYRO_LSB = math.radians(1 / 16)


def quat(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (math.cos(angle_rad / 2), *(math.sin(angle_rad / 2) * axis))


class Clock:
    t = 5.0

    def __call__(self):
        return self.t


@pytest.fixture
def bno(monkeypatch):
    no_sleep_bno055(monkeypatch)
    model = Bno055Model()
    imu = Bno055Imu(FakeI2C(model), 0x28, clock=Clock())
    return imu, model


def test_open_resets_chip_and_selects_ndof(bno):
    imu, model = bno
    assert isinstance(imu, Imu)
    assert model.resets == 1 and model.mode == 0x0C  # NDOF fusion


@pytest.mark.parametrize("axis,angle,expect", [
    ((1, 0, 0), math.radians(10), (0, 10, 0)),    # about the board's x (body right): nose up
    ((0, 1, 0), math.radians(5), (5, 0, 0)),      # about y (body forward): right wing down
    ((0, 0, 1), math.radians(-30), (0, 0, 30)),   # clockwise seen from above: heading 30°
])
def test_attitude_in_frd_ned(bno, axis, angle, expect):
    imu, model = bno
    model.quat = quat(axis, angle)
    s = imu.read()
    got = np.degrees([s.roll, s.pitch, s.yaw])
    np.testing.assert_allclose(got, expect, atol=math.degrees(4 * LSB_RAD))
    assert s.t == 5.0


def test_body_rates_follow_the_mounting(bno):
    imu, model = bno
    model.gyro_rad_s = (0.1, 0.2, 0.3)  # sensor x right, y forward, z up
    s = imu.read()
    # p about forward = +y, q about right = +x, r about down = -z
    np.testing.assert_allclose([s.roll_rate, s.pitch_rate, s.yaw_rate], [0.2, 0.1, -0.3],
                               atol=GYRO_LSB)


def test_other_mounting_board_x_forward(monkeypatch):
    no_sleep_bno055(monkeypatch)
    model = Bno055Model()
    imu = Bno055Imu(FakeI2C(model), 0x28, mounting=("+x", "-y", "-z"))
    model.quat = (1, 0, 0, 0)  # board x points east: the nose points east
    assert math.degrees(imu.read().yaw) == pytest.approx(90, abs=0.01)
    model.quat = quat((0, -1, 0), math.radians(8))  # about body right = board −y: nose up
    s = imu.read()
    assert math.degrees(s.pitch) == pytest.approx(8, abs=0.01)
    assert math.degrees(s.roll) == pytest.approx(0, abs=0.01)


def test_calibration_status(bno):
    imu, model = bno
    model.calib = (2, 3, 3, 1)
    assert imu.calibration_status() == (2, 3, 3, 1)
    assert imu.read().calibrated is False
    model.calib = (3, 3, 3, 3)
    assert imu.read().calibrated is True


def test_no_fusion_yet_reads_none_and_bus_errors_are_faults(bno):
    imu, model = bno
    model.quat = (0.0, 0.0, 0.0, 0.0)
    assert imu.read() is None
    imu._i2c.fail = True
    with pytest.raises(DeviceFault, match="I2C read failed"):
        imu.read()


def test_missing_or_wrong_chip(monkeypatch):
    no_sleep_bno055(monkeypatch)
    with pytest.raises(HardwareError, match="no BNO055 at 0x29"):
        Bno055Imu(FakeI2C(Bno055Model(0x28)), 0x29)
    wrong = Bno055Model()
    wrong.pages[0][0] = 0x55
    wrong._power_on = lambda: None  # a chip that never reports 0xA0
    with pytest.raises(HardwareError, match="chip id"):
        Bno055Imu(FakeI2C(wrong), 0x28)


def test_close_idempotent(bno):
    imu, _ = bno
    imu.close()
    imu.close()
    with pytest.raises(HardwareError, match="after close"):
        imu.read()


def test_mounting_matrix_refuses_mirror_frames():
    with pytest.raises(HardwareError, match="right-handed"):
        mounting_matrix(("+y", "+x", "+z"))
    M = mounting_matrix(("+y", "+x", "-z"))
    assert np.allclose(M @ [0, 1, 0], [1, 0, 0])


def test_attitude_vectorised():
    q = np.array([quat((1, 0, 0), a) for a in np.radians([0, 5, 10])])
    roll, pitch, yaw = attitude_from_bno_quaternion(q, mounting_matrix(("+y", "+x", "-z")))
    assert roll.shape == yaw.shape == (3,)
    np.testing.assert_allclose(np.degrees(pitch), [0, 5, 10], atol=1e-9)


def test_autopilot_attitude_fallback_with_pymavlink_messages():
    from pymavlink.dialects.v20 import common

    clk = Clock()
    imu = AutopilotAttitudeImu(clock=clk)
    assert isinstance(imu, Imu) and imu.read() is None
    msg = common.MAVLink_attitude_message(1234, 0.01, -0.05, 1.5, 0.1, -0.2, 0.3)
    clk.t = 7.5
    s = imu.update(msg)
    assert s == imu.read()
    assert (s.t, s.roll, s.pitch, s.yaw) == (7.5, pytest.approx(0.01), pytest.approx(-0.05),
                                             pytest.approx(1.5))
    assert (s.roll_rate, s.pitch_rate, s.yaw_rate) == (pytest.approx(0.1), pytest.approx(-0.2),
                                                       pytest.approx(0.3))
    # a wrong message or a NaN never replaces the last good sample
    assert imu.update(common.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3)) is None
    assert imu.update(common.MAVLink_attitude_message(1, math.nan, 0, 0, 0, 0, 0)) is None
    assert imu.read() is s
    imu.close()
