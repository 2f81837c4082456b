"""The .tlog every frame goes to: pymavlink's format (8-byte big-endian microsecond timestamp +
the raw frame), readable by ``mavlogdump.py``."""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["TlogWriter", "read_tlog"]


class TlogWriter:
    """Append MAVLink frames to a .tlog: big-endian uint64 microseconds + the raw frame.

    ``clock()`` returns the timestamp in seconds since the Unix epoch. Writes are buffered by the
    file object (a frame is < 300 bytes) and flushed by :meth:`flush` (the link does it once a
    second) and on close, so disk I/O never stalls the event loop for long.
    """

    def __init__(self, path: str | os.PathLike[str], clock: Callable[[], float]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "ab")  # lives as long as the link
        self._clock = clock
        self.frames = 0

    def write(self, frame: bytes | bytearray) -> None:
        """Log one raw frame stamped with ``clock()`` (µs)."""
        if self._f.closed:
            return
        usec = int(self._clock() * 1e6)
        self._f.write(struct.pack(">Q", usec) + bytes(frame))
        self.frames += 1

    def flush(self) -> None:
        """Push buffered frames to the OS."""
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        """Flush and close the file."""
        if not self._f.closed:
            self._f.close()


def read_tlog(path: str | os.PathLike[str]) -> list[Any]:
    """Read every message of a .tlog with pymavlink's own reader (mavutil.mavlink_connection).

    Returns the messages in file order; each has ``_timestamp`` (s since the epoch). Used to
    check that our logs are what mavlogdump reads.
    """
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    out = []
    try:
        while True:
            m = mlog.recv_msg()
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        mlog.close()
    return out
