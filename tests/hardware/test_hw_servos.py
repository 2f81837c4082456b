"""Joint servos: the real adafruit_pca9685 driver on a PCA9685 register model (pulse widths read
back from the LEDn registers), and the real pigpio client against a fake pigpiod socket. Checks
calibration (MODEL-NOTES q_link = π − q_servo, direction, offset), clamping to A1, rate limiting
and that close() holds the pulse."""

from __future__ import annotations

import math
import socket
import struct
import threading

import numpy as np
import pytest

pytest.importorskip("adafruit_pca9685")
from hardware.config import ServoCalibration, load_hardware_config
from hardware.interfaces import HardwareError, JointServo
from hardware.pi.servos import (
    MAX_STEP_DT_S,
    Pca9685Board,
    PcaServo,
    PigpioLink,
    PigpioServo,
    link_to_pulse_us,
    pca9685_actual_frequency,
)
from helpers.hw_fakes import FakeI2C, Pca9685Model
from mission.airframe import load_airframe

AF = load_airframe("f550")  # 500-2500 µs over q_r = 180°, A1 = [0, π]
TICK_US = 1e6 / 50 / 4096  # one PCA9685 count at 50 Hz: 4.88 µs


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def board(model=None, **servo_changes):
    cfg = load_hardware_config().servos
    if servo_changes:
        cfg = cfg.model_copy(update=servo_changes)
    model = model or Pca9685Model()
    return Pca9685Board(FakeI2C(model), cfg), model


def servo(b, index=0, clock=None, af=AF, **cal):
    return PcaServo(b, f"servo-q{index + 1}", index, af, ServoCalibration(channel=index, **cal),
                    speed_rad_s=1.0, clock=clock or Clock())


def test_board_setup_frequency_wake_and_auto_increment():
    b, m = board()
    assert m.regs[0x00] & 0x10 == 0, "chip left asleep"
    assert m.regs[0x00] & 0x20, "auto-increment not enabled (4-byte LED writes would fail)"
    assert m.regs[0xFE] == 121  # round(25 MHz / 4096 / 50) - 1
    assert b.frequency_hz == pytest.approx(pca9685_actual_frequency(50.0), rel=1e-12)
    assert m.frequency_hz() == pytest.approx(50.0, rel=2e-3)
    assert m.pulse_us(0) is None and m.pulse_us(1) is None  # no pulse before a set-point


def test_paper_initial_configuration_pulses():
    """Section VI starts at servo (105°, 115°) = link (75°, 65°): 500 + s/180·2000 µs."""
    b, m = board()
    clk = Clock()
    s1, s2 = servo(b, 0, clock=clk), servo(b, 1)
    assert isinstance(s1, JointServo)
    s1.set_angle(math.radians(75))
    s2.set_angle(math.radians(65))
    assert m.pulse_us(0) == pytest.approx(500 + 105 / 180 * 2000, abs=TICK_US)
    assert m.pulse_us(1) == pytest.approx(500 + 115 / 180 * 2000, abs=TICK_US)
    on, off = m.channel(0)
    assert on == 0 and off == round(s1.pulse_us * 1e-6 * 4096 * b.frequency_hz)
    # link 90° = servo 90° = link straight down: the middle of the range
    s1.set_speed_limit(10.0)
    clk.t += 0.1
    s1.set_angle(math.pi / 2)
    assert m.pulse_us(0) == pytest.approx(1500, abs=TICK_US)


def test_direction_and_offset_calibration():
    b, m = board()
    mirrored = servo(b, 0, direction=-1)
    mirrored.set_angle(math.radians(75))  # servo 105° mirrored = 75°
    assert m.pulse_us(0) == pytest.approx(500 + 75 / 180 * 2000, abs=TICK_US)
    trimmed = servo(b, 1, offset_deg=5.0, pulse_min_us=600, pulse_max_us=2400)
    trimmed.set_angle(math.radians(75))
    assert m.pulse_us(1) == pytest.approx(600 + 110 / 180 * 1800, abs=TICK_US)


def test_reference_clock_calibration_keeps_pulses_exact():
    m = Pca9685Model(osc_hz=26.2e6)  # a chip whose oscillator runs fast
    b, _ = board(m, pca9685_reference_clock_hz=26_200_000)
    s = servo(b)
    s.set_angle(math.pi / 2)
    assert m.pulse_us(0) == pytest.approx(1500, abs=1e6 / m.frequency_hz() / 4096)
    assert m.frequency_hz() == pytest.approx(50, rel=3e-3)


def test_clamped_to_joint_range_A1():
    b, m = board()
    s = servo(b)
    assert s.set_angle(-0.4) == 0.0
    assert m.pulse_us(0) == pytest.approx(2500, abs=TICK_US)  # link 0 = servo 180°
    s2 = servo(b, 1)
    assert s2.set_angle(7.0) == pytest.approx(math.pi)
    assert m.pulse_us(1) == pytest.approx(500, abs=TICK_US)
    af = AF.model_copy(update={"servo": AF.servo.model_copy(update={"q1_min_deg": 20.0,
                                                                     "q_r_deg": 150.0})})
    s3 = servo(board()[0], 0, af=af)
    assert s3.limits == pytest.approx((math.radians(20), math.radians(170)))
    assert s3.set_angle(0.0) == pytest.approx(math.radians(20))
    with pytest.raises(HardwareError, match="not a finite"):
        s3.set_angle(float("nan"))


def test_rate_limit_of_set_points():
    b, _m = board()
    clk = Clock()
    s = servo(b, clock=clk)
    assert math.isnan(s.commanded_angle())
    assert s.set_angle(1.0) == 1.0  # first set-point goes straight out
    s.set_speed_limit(0.5)
    qs = []
    for _ in range(20):
        clk.t += 0.02
        qs.append(s.set_angle(2.0))
    steps = np.diff([1.0, *qs])
    assert np.all(steps <= 0.5 * 0.02 + 1e-12) and np.all(steps > 0)
    assert s.commanded_angle() == qs[-1] == pytest.approx(1.2)
    clk.t += 30.0  # a late call may not jump: Δt capped
    assert s.set_angle(2.0) == pytest.approx(1.2 + 0.5 * MAX_STEP_DT_S)
    with pytest.raises(HardwareError):
        s.set_speed_limit(0.0)


def test_close_holds_the_pulse_and_is_idempotent():
    b, m = board()
    s = servo(b)
    s.set_angle(1.2)
    before = m.channel(0)
    s.close()
    s.close()
    assert m.channel(0) == before and m.pulse_us(0) is not None  # still holding
    with pytest.raises(HardwareError, match="after close"):
        s.set_angle(1.0)


def test_missing_board_is_a_clear_error():
    cfg = load_hardware_config().servos.model_copy(update={"pca9685_address": 0x41})
    with pytest.raises(HardwareError, match="no PCA9685 at 0x41"):
        Pca9685Board(FakeI2C(Pca9685Model()), cfg)


def test_link_to_pulse_is_vectorised_and_monotone():
    q = np.linspace(0, np.pi, 7)
    us = link_to_pulse_us(q, np.pi, 500, 2500)
    assert us.shape == (7,)
    assert np.all(np.diff(us) < 0)  # q_link up = servo angle down
    assert us[0] == 2500 and us[-1] == 500


# ---- pigpio: the real client library against a fake pigpiod -------------------------------

class FakePigpiod:
    """Answers pigpio's socket protocol (16-byte commands, optional extension bytes) and records
    hardware_PWM (command 86) calls."""

    HP, NOIB, NC = 86, 99, 21

    def __init__(self):
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.hp: list[tuple[int, int, int]] = []
        self.closed_notify = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.srv.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _recv(self, conn, n):
        buf = b""
        while len(buf) < n:
            chunk = conn.recv(n - len(buf))
            if not chunk:
                return None
            buf += chunk
        return buf

    def _serve(self, conn):
        while True:
            head = self._recv(conn, 16)
            if head is None:
                conn.close()
                return
            cmd, p1, p2, p3 = struct.unpack("IIII", head)
            ext = self._recv(conn, p3) if cmd == self.HP else b""
            if cmd == self.HP:
                self.hp.append((p1, p2, struct.unpack("I", ext)[0]))
            if cmd == self.NC:
                self.closed_notify.set()
            conn.sendall(struct.pack("IIII", cmd, p1, p2, 0))

    def close(self):
        self.srv.close()


def test_pigpio_hardware_pwm_through_the_real_client():
    pigpio = pytest.importorskip("pigpio")
    d = FakePigpiod()
    try:
        pi = pigpio.pi("127.0.0.1", d.port)
        assert pi.connected
        link = PigpioLink(pi=pi)
        cfg = load_hardware_config().servos
        s1 = PigpioServo(link, "servo-q1", 0, AF, cfg.q1, 50.0, 1.0, Clock())
        s2 = PigpioServo(link, "servo-q2", 1, AF, cfg.q2, 50.0, 1.0, Clock())
        s1.set_angle(math.radians(75))
        s2.set_angle(math.pi / 2)
        # duty in millionths of the 20 ms frame: 1666.7 µs -> 83333, 1500 µs -> 75000
        assert d.hp == [(12, 50, 83333), (13, 50, 75000)]
        s1.close()
        assert not d.closed_notify.is_set()  # s2 still uses the link
        s2.close()
        assert d.closed_notify.wait(2.0)  # pi.stop(): PWM left running, the servos hold
        assert len(d.hp) == 2  # close() wrote no pulse change
    finally:
        d.close()


def test_pigpio_without_daemon_says_how_to_start_it():
    class NotConnected:
        connected = False

    with pytest.raises(HardwareError, match="pigpiod"):
        PigpioLink(pi=NotConnected())


def test_restart_resumes_from_the_pulse_the_board_still_outputs():
    """A restarted companion finds the PCA9685 still pulsing: no jump on the first set-point."""
    m = Pca9685Model()
    b1, _ = board(m)
    clk = Clock()
    first = servo(b1, 0, clock=clk, direction=-1, offset_deg=3.0)
    first.set_angle(math.radians(70))
    first.close()
    b2, _ = board(m)  # the new process opens the board again
    again = servo(b2, 0, clock=clk, direction=-1, offset_deg=3.0)
    assert again.commanded_angle() == pytest.approx(math.radians(70), abs=math.radians(0.5))
    clk.t += 0.05
    q = again.set_angle(math.radians(120))  # rate limited from 70°, not a jump
    assert q == pytest.approx(again.commanded_angle())
    assert q - math.radians(70) == pytest.approx(0.05, abs=math.radians(0.5))
    fresh = servo(b2, 1)
    assert math.isnan(fresh.commanded_angle())  # channel 1 never pulsed


def test_pulse_to_link_inverts_the_calibration():
    from hardware.pi.servos import pulse_us_to_link

    q = np.radians([10, 75, 160])
    for direction, off in ((1, 0.0), (-1, 0.1), (1, -0.05)):
        us = link_to_pulse_us(q, np.pi, 500, 2500, direction, off)
        np.testing.assert_allclose(pulse_us_to_link(us, np.pi, 500, 2500, direction, off), q)
