"""Build a :class:`hardware.interfaces.HardwareSet` from a hardware config and an airframe.

``open_hardware(config, airframe, backend="pi")`` opens the Raspberry Pi drivers (pins, I2C bus,
pigpiod) in a safe order: first the slider motor and the brush (both forced off), then the servos
(no pulse until the first set-point), then the IMU. If anything fails, what was already opened is
closed again before the error propagates.

The simulated machine is not built here: ``hardware`` imports only ``mission`` (DESIGN.md's
dependency rule), so the CLI that wires ``--sim`` builds it with
``sim_bridge.sim_hw.sim_hardware(world)`` / ``standalone_sim_hardware(airframe)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from hardware.config import HardwareConfig, load_hardware_config
from hardware.interfaces import HardwareError, HardwareSet, Imu
from mission.airframe import Airframe, load_airframe

__all__ = ["open_hardware", "pi_libraries_needed"]


def pi_libraries_needed(cfg: HardwareConfig, own_i2c: bool = True) -> list[str]:
    """Import names of the libraries the pi backend needs for this config (``own_i2c``: the
    backend opens ``/dev/i2c-N`` itself)."""
    libs = ["gpiozero"]
    if cfg.servos.backend == "pca9685":
        libs.append("adafruit_pca9685")
    else:
        libs.append("pigpio")
    if cfg.imu.source == "bno055":
        libs.append("adafruit_bno055")
    if cfg.uses_i2c() and own_i2c:
        libs.append("Adafruit_PureIO")
    return libs


def open_hardware(config: HardwareConfig | str | Path | None = None,
                  airframe: Airframe | str | Path | None = None,
                  backend: Literal["pi", "sim"] = "pi", *,
                  pin_factory: Any = None, i2c: Any = None, pigpio_pi: Any = None,
                  clock: Callable[[], float] | None = None) -> HardwareSet:
    """Open the devices of one machine.

    ``config``: a loaded :class:`HardwareConfig`, a TOML path or preset name (None: pi-default).
    ``airframe``: joint ranges (A1), servo pulse range, pulley radius and encoder counts.
    Pi only: ``pin_factory`` (a gpiozero factory; default: gpiozero's own), ``i2c`` (a busio.I2C-
    like bus; default ``/dev/i2c-<i2c.bus>``), ``pigpio_pi`` (a connected ``pigpio.pi``),
    ``clock`` (seconds, the service loop's clock; default ``time.monotonic``).

    Raises :class:`HardwareError` with what to install or wire when the pi backend cannot run,
    and for ``backend="sim"``, which ``sim_bridge.sim_hw`` builds (the dependency rule).
    """
    if backend == "sim":
        raise HardwareError("the sim hardware backend is built by sim_bridge.sim_hw "
                            "(standalone_sim_hardware(airframe) or sim_hardware(world)), "
                            "not by hardware.factory")
    af = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
    if backend != "pi":
        raise HardwareError(f"unknown hardware backend {backend!r} (pi or sim)")
    cfg = config if isinstance(config, HardwareConfig) else load_hardware_config(config)
    return _open_pi(cfg, af, pin_factory=pin_factory, i2c=i2c, pigpio_pi=pigpio_pi,
                    clock=clock or time.monotonic)


def _open_pi(cfg: HardwareConfig, af: Airframe, *, pin_factory, i2c, pigpio_pi,
             clock: Callable[[], float]) -> HardwareSet:
    from hardware.pi import pi_hardware_problems, require

    require(*pi_libraries_needed(cfg, own_i2c=i2c is None))  # one error naming every missing one
    if pin_factory is None:
        problems = pi_hardware_problems(None, need_gpio=True)
        if problems:
            raise HardwareError("; ".join(problems))
    from hardware.pi.brush import PiBrush
    from hardware.pi.imu import AutopilotAttitudeImu, Bno055Imu
    from hardware.pi.servos import Pca9685Board, PcaServo, PigpioLink, PigpioServo
    from hardware.pi.slider import PiSlider

    opened: list[object] = []
    bus = None
    own_bus = None
    try:
        if cfg.uses_i2c():
            if i2c is None:
                from hardware.pi.i2c import LinuxI2C

                i2c = own_bus = LinuxI2C(cfg.i2c.bus)
            bus = i2c
        slider = PiSlider(cfg.slider, af, pin_factory=pin_factory, clock=clock)
        opened.append(slider)
        brush = PiBrush(cfg.brush, pin_factory=pin_factory)
        opened.append(brush)
        speed = math.radians(cfg.servos.default_speed_deg_s)
        cals = (cfg.servos.q1, cfg.servos.q2)
        if cfg.servos.backend == "pca9685":
            board = Pca9685Board(_acquire(bus), cfg.servos)
            servos = tuple(PcaServo(board, f"servo-q{i + 1}", i, af, cals[i], speed, clock)
                           for i in range(2))
        else:
            link = PigpioLink(pi=pigpio_pi) if pigpio_pi is not None else PigpioLink()
            servos = tuple(PigpioServo(link, f"servo-q{i + 1}", i, af, cals[i],
                                       cfg.servos.frequency_hz, speed, clock) for i in range(2))
        opened.extend(servos)
        imu: Imu
        if cfg.imu.source == "bno055":
            imu = Bno055Imu(_acquire(bus), cfg.imu.address, cfg.imu.mounting,
                            cfg.imu.min_system_calibration, clock=clock)
        else:
            imu = AutopilotAttitudeImu(clock=clock)
        opened.append(imu)
    except BaseException:
        for dev in reversed(opened):
            try:
                dev.close()  # type: ignore[attr-defined]
            except Exception:
                pass
        if own_bus is not None:
            own_bus.deinit()
        raise
    return HardwareSet(servos=servos, slider=slider, imu=imu, brush=brush)  # type: ignore[arg-type]


def _acquire(bus):
    acq = getattr(bus, "acquire", None)
    return acq() if acq is not None else bus
