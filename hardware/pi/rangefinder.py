"""Rangefinders (issue 17): the arm's VL53L1X (I2C) and the autopilot's own (DISTANCE_SENSOR).

Why the VL53L1X: the panel's plane must be found to a centimetre from ~0.2-1 m, and the part
must sit on the arm. The VL53L1X reports millimetres over ~4 cm to 1.3 m in short distance
mode, its region of interest narrows the beam (16×16 SPADs down to 4×4), it weighs a gram,
and Adafruit maintains a CircuitPython driver (adafruit-circuitpython-vl53l1x) that speaks
busio.I2C, the bus the PCA9685 and the BNO055 already share (its address 0x29 clashes with
neither). The UART LiDARs (TF-Luna, TFmini-S) have a narrower 2° beam but centimetre
resolution and ±6 cm accuracy, and their Python drivers (adafruit-circuitpython-tfmini: the
original TFmini only) are less maintained; the autopilot's own LiDAR, when it has one, is the
alternative source (:class:`AutopilotRangefinder`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from hardware.interfaces import DeviceFault, DeviceFaultKind, HardwareError, RangeSample
from hardware.pi import require

__all__ = ["AutopilotRangefinder", "Vl53l1xRangefinder"]

_SHORT_MAX_M = 1.30
_LONG_MAX_M = 3.60


class Vl53l1xRangefinder:
    """:class:`hardware.interfaces.Rangefinder` on a VL53L1X (adafruit-circuitpython-vl53l1x).

    ``distance_mode`` 1 (short, to 1.3 m: better in sunlight) or 2 (long, to 3.6 m),
    ``timing_budget_ms`` one of the driver's (15-500), ``roi`` the region of interest in SPADs
    (4..16 each way: smaller is a narrower beam and less signal). Opening starts ranging.
    """

    min_range_m = 0.04

    def __init__(self, i2c, address: int = 0x29, *, distance_mode: int = 1,
                 timing_budget_ms: int = 50, roi: tuple[int, int] = (4, 4),
                 clock: Callable[[], float] = time.monotonic, name: str = "rangefinder"):
        vl = require("adafruit_vl53l1x")
        self.name = name
        self._i2c = i2c
        self._clock = clock
        self._closed = False
        if distance_mode not in (1, 2):
            raise HardwareError(f"{name}: distance_mode {distance_mode!r} is 1 (short) or 2 "
                                "(long)")
        if not all(isinstance(v, int) and 4 <= v <= 16 for v in roi):
            raise HardwareError(f"{name}: roi {roi!r} needs two SPAD counts in 4..16")
        self.max_range_m = _SHORT_MAX_M if distance_mode == 1 else _LONG_MAX_M
        try:
            self._dev = vl.VL53L1X(i2c, address)
            self._dev.distance_mode = distance_mode
            self._dev.timing_budget = timing_budget_ms
            self._dev.roi_xy = roi
            self._dev.start_ranging()
        except ValueError as exc:  # nothing answers at the address, or a bad timing budget
            raise HardwareError(f"{name}: VL53L1X at {address:#04x} unusable: {exc}") from None
        except (RuntimeError, OSError) as exc:  # wrong model id, bus error
            raise HardwareError(f"{name}: VL53L1X at {address:#04x} unusable: {exc}") from None

    def read(self) -> RangeSample | None:
        """The newest range (None inside the sample for no target), or None if the chip has
        no new one since the last call."""
        if self._closed:
            raise HardwareError(f"{self.name}: read after close()")
        try:
            if not self._dev.data_ready:
                return None
            cm = self._dev.distance          # None unless the range status is valid
            self._dev.clear_interrupt()
        except OSError as exc:
            raise DeviceFault(self.name, DeviceFaultKind.I2C_READ, str(exc)) from exc
        r = None if cm is None else cm / 100.0
        if r is not None and not self.min_range_m <= r <= self.max_range_m:
            r = None
        return RangeSample(self._clock(), r)

    def close(self) -> None:
        """Stop ranging, release the bus. Safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        try:
            self._dev.stop_ranging()
        except OSError:
            pass  # the bus is gone: the chip stops with its power
        finally:
            if hasattr(self._i2c, "release"):
                self._i2c.release()


class AutopilotRangefinder:
    """:class:`hardware.interfaces.Rangefinder` fed by the autopilot's DISTANCE_SENSOR.

    The link task calls :meth:`update` with each message; only the sensor ``sensor_id`` and
    ``orientation`` (MAV_SENSOR_ORIENTATION: 25 = PITCH_270, looking down) are taken. MAVLink
    gives cm: ``current_distance`` outside [min_distance, max_distance] is no target, as is
    ``signal_quality`` 1 (invalid; 0 is unknown, 100 best).
    """

    def __init__(self, *, sensor_id: int = 0, orientation: int = 25,
                 clock: Callable[[], float] = time.monotonic, name: str = "rangefinder-ap"):
        self.name = name
        self._id = sensor_id
        self._orientation = orientation
        self._clock = clock
        self._new: RangeSample | None = None
        self.min_range_m = 0.0
        self.max_range_m = math.inf
        self._closed = False

    def update(self, msg: object) -> RangeSample | None:
        """Take one DISTANCE_SENSOR; returns the sample (None if it is another sensor's or
        malformed: input from the link never crashes the service)."""
        if self._closed:
            return None
        try:
            sid, ori = int(msg.id), int(msg.orientation)
            cur = float(msg.current_distance)
            lo, hi = float(msg.min_distance), float(msg.max_distance)
            quality = int(getattr(msg, "signal_quality", 0))
        except (AttributeError, TypeError, ValueError):
            return None
        if sid != self._id or ori != self._orientation:
            return None
        self.min_range_m, self.max_range_m = lo / 100.0, hi / 100.0
        ok = lo <= cur <= hi and quality != 1 and math.isfinite(cur)
        s = RangeSample(self._clock(), cur / 100.0 if ok else None)
        self._new = s
        return s

    def read(self) -> RangeSample | None:
        """The reading received since the last call, or None."""
        s, self._new = self._new, None
        return s

    def close(self) -> None:
        """Stop taking messages (nothing to release). Idempotent."""
        self._closed = True
