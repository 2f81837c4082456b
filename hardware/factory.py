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
from hardware.interfaces import HardwareError, HardwareSet, HolderTravel, Imu, Rangefinder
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
    if cfg.rangefinder.source == "vl53l1x":
        libs.append("adafruit_vl53l1x")
    if cfg.holder.source == "ads1115":
        libs.append("adafruit_ads1x15")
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
        rangefinder, holder = _issue17_sensors(cfg, af, bus, clock)
        opened.extend(d for d in (rangefinder, holder) if d is not None)
    except BaseException:
        for dev in reversed(opened):
            try:
                dev.close()  # type: ignore[attr-defined]
            except Exception:
                pass
        if own_bus is not None:
            own_bus.deinit()
        raise
    return HardwareSet(servos=servos, slider=slider, imu=imu, brush=brush,  # type: ignore[arg-type]
                       rangefinder=rangefinder, holder=holder)


def _issue17_sensors(cfg: HardwareConfig, af: Airframe, bus, clock: Callable[[], float]
                     ) -> tuple[Rangefinder | None, HolderTravel | None]:
    """The arm's rangefinder and the brush holder's travel sensor the config names (the
    holder's travel, spring and preload from the airframe's ``brush.mount_*``)."""
    from hardware.pi.holder import Ads1115HolderTravel
    from hardware.pi.rangefinder import AutopilotRangefinder, Vl53l1xRangefinder

    rf_cfg, h_cfg = cfg.rangefinder, cfg.holder
    rangefinder: Rangefinder | None = None
    if rf_cfg.source == "vl53l1x":
        rangefinder = Vl53l1xRangefinder(_acquire(bus), rf_cfg.address,
                                         distance_mode=rf_cfg.distance_mode,
                                         timing_budget_ms=rf_cfg.timing_budget_ms,
                                         roi=rf_cfg.roi_spads, clock=clock)
    elif rf_cfg.source == "autopilot":
        rangefinder = AutopilotRangefinder(sensor_id=rf_cfg.sensor_id,
                                           orientation=rf_cfg.orientation, clock=clock)
    holder: HolderTravel | None = None
    if h_cfg.source == "ads1115":
        try:
            b = af.brush
            if not b.compliant:
                raise HardwareError(f"holder.source = ads1115, but airframe {af.name!r} has no "
                                    "spring-loaded brush holder (brush.mount_travel_m = 0)")
            holder = Ads1115HolderTravel(_acquire(bus), h_cfg.address,
                                         travel_m=b.mount_travel_m,
                                         stiffness_n_m=b.mount_stiffness_n_m,
                                         preload_n=b.mount_preload_n, ratio_free=h_cfg.ratio_free,
                                         ratio_full=h_cfg.ratio_full, clock=clock)
        except BaseException:
            if rangefinder is not None:
                rangefinder.close()
            raise
    return rangefinder, holder


def _acquire(bus):
    acq = getattr(bus, "acquire", None)
    return acq() if acq is not None else bus
