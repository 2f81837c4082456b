"""Attitude sources: the Adafruit BNO055 (on-board fusion, I2C) and the autopilot's ATTITUDE.

The BNO055 gives its orientation as a unit quaternion of the sensor axes in an East-North-Up
earth frame (identity when the chip's x, y, z point east, north, up) and its gyro rates on the
sensor axes. With the mounting of the hardware config (which sensor axis lies along body forward,
right, down), :func:`attitude_from_bno_quaternion` turns that into the FRD body attitude in NED
that the rest of panelsweep uses (MAVLink ATTITUDE convention: roll right-wing-down, pitch
nose-up, yaw clockwise from north; rates p, q, r on the body axes).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from hardware.interfaces import DeviceFault, DeviceFaultKind, HardwareError, ImuSample
from hardware.pi import require
from mission.frames import ENU_TO_NED, quaternion_to_matrix
from mission.frames import euler_from_matrix as euler_zyx_from_matrix

__all__ = [
    "ENU_TO_NED",
    "AutopilotAttitudeImu",
    "Bno055Imu",
    "attitude_from_bno_quaternion",
    "euler_zyx_from_matrix",
    "mounting_matrix",
    "quaternion_to_matrix",
]



class Bno055Imu:
    """:class:`hardware.interfaces.Imu` on a BNO055 (adafruit-circuitpython-bno055, NDOF mode).

    ``calibrated`` in the samples is the chip's system calibration level ≥
    ``min_system_calibration`` (0..3); :meth:`calibration_status` gives all four levels.
    Opening the chip resets it (about 0.7 s, the driver's wait).
    """

    def __init__(self, i2c, address: int = 0x28,
                 mounting: tuple[str, str, str] = ("+y", "+x", "-z"),
                 min_system_calibration: int = 3, *,
                 clock: Callable[[], float] = time.monotonic, name: str = "imu-bno055"):
        bno = require("adafruit_bno055")
        self.name = name
        self._i2c = i2c
        self._clock = clock
        self._M = mounting_matrix(mounting)
        self._min_cal = min_system_calibration
        self._closed = False
        try:
            self._dev = bno.BNO055_I2C(i2c, address)
        except ValueError as exc:  # adafruit_bus_device: nothing answers at the address
            raise HardwareError(f"{name}: no BNO055 at {address:#04x} on the I2C bus ({exc}); "
                                "check wiring and imu.address") from None
        except (RuntimeError, OSError) as exc:  # bad chip id, bus error
            raise HardwareError(f"{name}: BNO055 at {address:#04x} unusable: {exc}") from None

    def read(self) -> ImuSample | None:
        """The latest fused sample, or ``None`` while the chip has no orientation yet."""
        if self._closed:
            raise HardwareError(f"{self.name}: read after close()")
        try:
            q = self._dev.quaternion
            g = self._dev.gyro
            sys_cal = self._dev.calibration_status[0]
        except OSError as exc:
            raise DeviceFault(self.name, DeviceFaultKind.I2C_READ, str(exc)) from exc
        t = self._clock()
        if q is None or g is None or any(v is None for v in (*q, *g)):
            return None
        qa = np.asarray(q, dtype=float)
        n = float(np.linalg.norm(qa))
        if n < 0.5:  # all-zero registers: fusion not running yet
            return None
        roll, pitch, yaw = attitude_from_bno_quaternion(qa / n, self._M)
        p, qr, r = self._M @ np.asarray(g, dtype=float)
        return ImuSample(t=t, roll=float(roll), pitch=float(pitch), yaw=float(yaw),
                         roll_rate=float(p), pitch_rate=float(qr), yaw_rate=float(r),
                         calibrated=sys_cal >= self._min_cal)

    def calibration_status(self) -> tuple[int, int, int, int]:
        """(system, gyro, accel, mag) calibration levels, 0 (none) .. 3 (full)."""
        try:
            return tuple(int(v) for v in self._dev.calibration_status)  # type: ignore[return-value]
        except OSError as exc:
            raise DeviceFault(self.name, DeviceFaultKind.I2C_READ, str(exc)) from exc

    def close(self) -> None:
        """Release the I2C bus (the chip keeps running). Safe to call more than once."""
        if not self._closed:
            self._closed = True
            if hasattr(self._i2c, "release"):
                self._i2c.release()


class AutopilotAttitudeImu:
    """:class:`hardware.interfaces.Imu` fed by the autopilot's MAVLink ATTITUDE messages.

    The link task calls :meth:`update` with each message (anything with ``roll``, ``pitch``,
    ``yaw`` in rad and ``rollspeed``, ``pitchspeed``, ``yawspeed`` in rad/s, NED/FRD as MAVLink
    sends them); the sample is stamped with this backend's clock at reception.
    """

    def __init__(self, *, clock: Callable[[], float] = time.monotonic,
                 name: str = "imu-autopilot"):
        self.name = name
        self._clock = clock
        self._last: ImuSample | None = None
        self._closed = False

    def update(self, msg: object) -> ImuSample | None:
        """Take one ATTITUDE message; returns the new sample (``None`` if it was not finite)."""
        try:
            vals = [float(getattr(msg, k)) for k in
                    ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")]
        except (AttributeError, TypeError, ValueError):
            return None  # not an ATTITUDE: malformed input never crashes the service
        if not all(math.isfinite(v) for v in vals):
            return None
        s = ImuSample(self._clock(), *vals, calibrated=True)
        self._last = s
        return s

    def read(self) -> ImuSample | None:
        """The latest sample, or ``None`` if no ATTITUDE has arrived yet."""
        return self._last

    def close(self) -> None:
        """Stop taking ATTITUDE messages (nothing to release). Idempotent."""
        self._closed = True


# ---- pure functions ---------------------------------------------------------------------------
def mounting_matrix(axes: tuple[str, str, str] | list[str]) -> np.ndarray:
    """Signed permutation M with v_body(FRD) = M v_sensor, from the sensor axis ("+y", "-z", ...)
    along body forward, right and down. Raises HardwareError unless M is a proper rotation."""
    M = np.zeros((3, 3))
    for row, a in enumerate(axes):
        if len(a) != 2 or a[0] not in "+-" or a[1] not in "xyz":
            raise HardwareError(f"imu mounting axis {a!r} is not one of +x -x +y -y +z -z")
        M[row, "xyz".index(a[1])] = 1.0 if a[0] == "+" else -1.0
    if not np.isclose(np.linalg.det(M), 1.0):
        raise HardwareError(f"imu mounting {list(axes)} is not a right-handed frame "
                            "(forward × right must be down)")
    return M


def attitude_from_bno_quaternion(q: np.ndarray, M: np.ndarray
                                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """FRD attitude (roll, pitch, yaw) rad in NED from a BNO055 quaternion (sensor → ENU) and the
    mounting M (v_body = M v_sensor): R_NED←body = ENU_TO_NED · R_ENU←sensor · Mᵀ."""
    R = ENU_TO_NED @ quaternion_to_matrix(q) @ M.T
    return euler_zyx_from_matrix(R)
