"""The Linux I2C bus as the ``busio.I2C`` interface the Adafruit drivers expect.

Blinka's ``busio.I2C(board.SCL, board.SDA)`` needs its board detection; the bus number of the
hardware config is opened here directly through Adafruit_PureIO (what Blinka uses underneath),
with the ``try_lock``/``unlock`` pair the drivers call around each transaction.
"""

from __future__ import annotations

import threading
from pathlib import Path

from hardware.interfaces import HardwareError
from hardware.pi import require

WritableBuffer = bytes | bytearray | memoryview
"""What busio.I2C takes as a buffer (written from, or read into when mutable)."""

__all__ = ["LinuxI2C"]


class LinuxI2C:
    """``/dev/i2c-<bus>`` with the busio.I2C methods (scan, writeto, readfrom_into,
    writeto_then_readfrom, try_lock, unlock, deinit). Shared by several drivers: each
    :meth:`acquire` needs one :meth:`release`; the file closes with the last one."""

    def __init__(self, bus: int):
        if not Path(f"/dev/i2c-{bus}").exists():
            raise HardwareError(f"no /dev/i2c-{bus}: enable I2C (sudo raspi-config nonint "
                                "do_i2c 0) and check hardware config i2c.bus")
        require("Adafruit_PureIO")
        from adafruit_blinka.microcontroller.generic_linux.i2c import I2C as _LinuxI2C

        try:
            self._bus = _LinuxI2C(bus)
        except (OSError, RuntimeError) as exc:
            raise HardwareError(f"cannot open /dev/i2c-{bus}: {exc}") from None
        self.bus = bus
        self._lock = threading.Lock()
        self._users = 0

    def acquire(self) -> LinuxI2C:
        """Register one more driver using the bus; returns the bus."""
        self._users += 1
        return self

    def release(self) -> None:
        """One driver is done with the bus; the last one closes the file."""
        self._users -= 1
        if self._users <= 0:
            self.deinit()

    def try_lock(self) -> bool:
        """Take the bus for one transaction (non-blocking, as busio)."""
        return self._lock.acquire(blocking=False)

    def unlock(self) -> None:
        """Give the bus back."""
        self._lock.release()

    def scan(self) -> list[int]:
        """7-bit addresses that answer (0x08-0x77)."""
        return self._bus.scan()

    def writeto(self, address: int, buffer: WritableBuffer, *, start: int = 0,
                end: int | None = None) -> None:
        """Write ``buffer[start:end]`` to ``address``."""
        self._bus.writeto(address, buffer, start=start, end=end)

    def readfrom_into(self, address: int, buffer: WritableBuffer, *, start: int = 0,
                      end: int | None = None) -> None:
        """Read ``len(buffer[start:end])`` bytes from ``address``."""
        self._bus.readfrom_into(address, buffer, start=start, end=end)

    def writeto_then_readfrom(self, address: int, buffer_out: WritableBuffer,
                              buffer_in: WritableBuffer, *, out_start: int = 0,
                              out_end: int | None = None, in_start: int = 0,
                              in_end: int | None = None) -> None:
        """Write then read in one transaction (repeated start): a register read."""
        self._bus.writeto_then_readfrom(address, buffer_out, buffer_in, out_start=out_start,
                                        out_end=out_end, in_start=in_start, in_end=in_end)

    def deinit(self) -> None:
        """Close ``/dev/i2c-N`` (idempotent)."""
        bus = getattr(self._bus, "_i2c_bus", None)
        if bus is not None:
            bus.close()
            self._bus._i2c_bus = None
