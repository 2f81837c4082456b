"""The brush holder's travel sensor (issue 17): a linear potentiometer on the spring-loaded
holder read by an ADS1115 (I2C, adafruit-circuitpython-ads1x15).

The wiper goes to A0 and the potentiometer's supply to A1, both single-ended: the ratio
A0/A1 is the slide's position whatever the supply does (ratiometric). A calibration gives the
ratio at the holder's free length and at full travel; the compression between them, times
the holder's stiffness (plus its preload), is the contact force the brush presses with.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from hardware.interfaces import (
    DeviceFault,
    DeviceFaultKind,
    HardwareError,
    HolderSample,
    holder_force,
)
from hardware.pi import require

__all__ = ["Ads1115HolderTravel"]


class Ads1115HolderTravel:
    """:class:`hardware.interfaces.HolderTravel` on an ADS1115.

    ``travel_m`` the holder's full travel (m), ``stiffness_n_m`` its spring (N/m),
    ``preload_n`` its preload (N): the airframe's ``brush.mount_*`` (defaults: the f550's);
    ``ratio_free`` / ``ratio_full`` the wiper/supply ratio at the free length and at full
    compression (calibrated once); a ratio more than
    ``tolerance`` (of the span) outside them is an invalid sample (a broken wire).
    """

    def __init__(self, i2c, address: int = 0x48, *, travel_m: float = 0.10,
                 stiffness_n_m: float = 10.0, preload_n: float = 0.5,
                 ratio_free: float = 0.1, ratio_full: float = 0.9, tolerance: float = 0.05,
                 clock: Callable[[], float] = time.monotonic, name: str = "holder"):
        require("adafruit_ads1x15")
        from adafruit_ads1x15 import ADS1115, AnalogIn, ads1x15

        if not (travel_m > 0 and stiffness_n_m >= 0 and preload_n >= 0
                and abs(ratio_full - ratio_free) > 0.05):
            raise HardwareError(f"{name}: needs travel_m > 0, stiffness_n_m >= 0, preload_n >= "
                                "0 and ratio_free, ratio_full at least 0.05 apart")
        self.name = name
        self.travel_m = travel_m
        self._k, self._pre = stiffness_n_m, preload_n
        self._r0, self._r1, self._tol = ratio_free, ratio_full, tolerance
        self._i2c = i2c
        self._clock = clock
        self._closed = False
        try:
            self._ads = ADS1115(i2c, gain=1, address=address)
            self._wiper = AnalogIn(self._ads, ads1x15.Pin.A0)
            self._supply = AnalogIn(self._ads, ads1x15.Pin.A1)
        except (ValueError, OSError) as exc:  # nothing at the address, a bus error
            raise HardwareError(f"{name}: ADS1115 at {address:#04x} unusable: {exc}") from None

    def read(self) -> HolderSample:
        """One reading: compression (m, clipped to [0, travel]), force (N), valid."""
        if self._closed:
            raise HardwareError(f"{self.name}: read after close()")
        try:
            w, s = self._wiper.value, self._supply.value
        except OSError as exc:
            raise DeviceFault(self.name, DeviceFaultKind.I2C_READ, str(exc)) from exc
        t = self._clock()
        if s <= 0:
            return HolderSample(t, 0.0, 0.0, valid=False)   # no supply on the potentiometer
        frac = (w / s - self._r0) / (self._r1 - self._r0)
        valid = -self._tol <= frac <= 1 + self._tol
        x = min(max(frac, 0.0), 1.0) * self.travel_m
        return HolderSample(t, x, holder_force(x, self._k, self._pre), valid=valid)

    def close(self) -> None:
        """Release the bus (the ADC idles in single-shot mode). Idempotent."""
        if not self._closed:
            self._closed = True
            if hasattr(self._i2c, "release"):
                self._i2c.release()
