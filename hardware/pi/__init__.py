"""The Raspberry Pi backend of the device interfaces (extra ``pi``).

Drivers for the electronics of the paper's section II-E / Fig. 6: the joint servos
(:mod:`hardware.pi.servos`, PCA9685 or pigpio hardware PWM), the counterweight slider
(:mod:`hardware.pi.slider`: H-bridge motor, quadrature encoder, limit switches, homing, stall
detector), the attitude source (:mod:`hardware.pi.imu`: BNO055, or the autopilot's ATTITUDE) and
the brush (:mod:`hardware.pi.brush`), and for issue 17 the rangefinder
(:mod:`hardware.pi.rangefinder`: VL53L1X, or the autopilot's DISTANCE_SENSOR) and the brush
holder's travel sensor (:mod:`hardware.pi.holder`: a potentiometer on an ADS1115).
:func:`hardware.factory.open_hardware` builds the first four from the hardware config file
(the issue 17 sensors are not in the config and the HardwareSet yet).

The libraries (gpiozero, pigpio, adafruit-circuitpython-*) are imported only when a device is
opened, so this package imports on any machine; :func:`require` turns a missing one into one
:class:`hardware.interfaces.HardwareError` that says what to install.
"""

from __future__ import annotations

import glob
import importlib
from types import ModuleType

from hardware.interfaces import HardwareError

__all__ = ["INSTALL_HINT", "PI_LIBRARIES", "missing_libraries", "pi_hardware_problems", "require"]

INSTALL_HINT = "pip install 'panelsweep[pi]'"

#: import name -> distribution name, of every library a pi driver may need.
PI_LIBRARIES: dict[str, str] = {
    "gpiozero": "gpiozero",
    "adafruit_pca9685": "adafruit-circuitpython-pca9685",
    "adafruit_bno055": "adafruit-circuitpython-bno055",
    "pigpio": "pigpio",
    "Adafruit_PureIO": "Adafruit-PureIO",
    "adafruit_vl53l1x": "adafruit-circuitpython-vl53l1x",
    "adafruit_ads1x15": "adafruit-circuitpython-ads1x15",
}


def missing_libraries(names: list[str] | tuple[str, ...]) -> list[str]:
    """Import names among ``names`` that cannot be imported here."""
    out = []
    for n in names:
        try:
            importlib.import_module(n)
        except ImportError:
            out.append(n)
    return out


def require(*names: str) -> ModuleType:
    """Import the named libraries; raise one HardwareError listing every missing one.

    Returns the first module (``gz = require("gpiozero")``).
    """
    missing = missing_libraries(names)
    if missing:
        dists = ", ".join(PI_LIBRARIES.get(n, n) for n in missing)
        raise HardwareError(f"the pi hardware backend needs {dists} (not installed here): "
                            f"{INSTALL_HINT}")
    return importlib.import_module(names[0])


def pi_hardware_problems(i2c_bus: int | None = 1, need_gpio: bool = True) -> list[str]:
    """Why this machine cannot run the pi backend (empty list = the device files are there).

    Looks for ``/dev/gpiochip*`` (or ``/dev/gpiomem``) and ``/dev/i2c-<bus>``; touches nothing.
    """
    out = []
    if need_gpio and not (glob.glob("/dev/gpiochip*") or glob.glob("/dev/gpiomem*")):
        out.append("no GPIO here (no /dev/gpiochip*, /dev/gpiomem): not a Raspberry Pi")
    if i2c_bus is not None and not glob.glob(f"/dev/i2c-{i2c_bus}"):
        out.append(f"no /dev/i2c-{i2c_bus} (enable I2C: sudo raspi-config nonint do_i2c 0)")
    return out
