"""The MAVLink side every flavour shares: one :class:`Channel` per client, the link counters,
a normalised command, the SET_POSITION_TARGET type-mask bits, the legacy stream groups and the
wire-unit clamps.

Units: SI inside; MAVLink's wire units only where a message is built (see :mod:`.telemetry`).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["Channel", "LinkStats"]

log = logging.getLogger("sim_bridge.autopilot")

M = mavlink  # short alias for the enums

# type_mask bits of SET_POSITION_TARGET_* (POSITION_TARGET_TYPEMASK)
POS_IGNORE = 0b111
VEL_IGNORE = 0b111000
ACC_IGNORE = 0b111000000
FORCE_SET = 1 << 9
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11

MAGIC_FORCE_ARM = 2989.0
MAGIC_FORCE_DISARM = 21196.0

# legacy REQUEST_DATA_STREAM groups (ArduPilot's STREAM_* tables, the messages we can build)
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    # NAV_CONTROLLER_OUTPUT rides in EXTENDED_STATUS on ArduPilot (STREAM_EXTENDED_STATUS_msgs)
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
# SRn_* parameter suffix of each group
STREAM_PARAM = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT", M.MAV_DATA_STREAM_POSITION: "POSITION",
    M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN", M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    M.MAV_DATA_STREAM_EXTRA2: "EXTRA2", M.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}


@dataclass
class LinkStats:
    """Counters of what came in and what was dropped (all links together)."""

    packets: int = 0            # decoded messages
    malformed: int = 0          # bad CRC, bad length, junk bytes (pymavlink BAD_DATA)
    rejected_unsigned: int = 0  # signing on: unsigned, wrongly signed or replayed frames
    truncated: int = 0          # datagrams ending in an incomplete frame
    unknown: int = 0            # well-formed frames of message ids not in the dialect
    unhandled: int = 0          # known messages this autopilot does not act on
    not_for_us: int = 0         # addressed to another system or component
    handler_errors: int = 0     # a handler raised (logged, never propagated)
    dropped_rx: int = 0         # messages lost to an injected link loss, inbound
    dropped_tx: int = 0         # messages lost to an injected link loss, outbound
    commands: dict[int, int] = field(default_factory=dict)  # command id -> count
    by_type: dict[str, int] = field(default_factory=dict)   # message name -> count


class Channel:
    """One MAVLink link to one client: its own parser, sequence numbers and stream intervals.

    ``send_bytes`` writes a packet to the transport. ``datagram`` channels (UDP) parse each
    datagram on its own: an incomplete frame at a datagram's end is dropped, not glued to the
    next datagram. ``index`` selects the SRn_* stream-rate parameters of this link.
    """

    def __init__(self, name: str, send_bytes: Callable[[bytes], None], *, sysid: int,
                 compid: int, datagram: bool, index: int = 0) -> None:
        self.name = name
        self._send_bytes = send_bytes
        self.datagram = datagram
        self.index = index
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.intervals: dict[int, float] = {}      # msgid -> s, explicit (SET_MESSAGE_INTERVAL)
        self.disabled: set[int] = set()            # msgids explicitly switched off (-1)
        self.group_rates: dict[int, float] = {}    # MAV_DATA_STREAM -> Hz
        self.next_due: dict[int, float] = {}
        self.closed = False

    def write(self, buf: bytes) -> None:
        """File-like sink for pymavlink's ``MAVLink.send``."""
        if self.closed:
            return
        try:
            self._send_bytes(bytes(buf))
        except OSError as exc:  # peer not listening yet (ConnectionRefused), buffer full
            log.debug("%s: send failed: %s", self.name, exc)

    def reset_parser(self) -> int:
        """Drop a partial frame; returns the number of bytes dropped."""
        left = self.mav.buf_len()
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return left

    def period(self, msgid: int, group_of: dict[int, int]) -> float | None:
        """Current streaming period (s) of ``msgid`` on this link, None if not streamed."""
        if msgid in self.disabled:
            return None
        if msgid in self.intervals:
            return self.intervals[msgid]
        g = group_of.get(msgid)
        if g is not None:
            hz = self.group_rates.get(g, 0.0)
            if hz > 0:
                return 1.0 / hz
        return None


@dataclass
class Cmd:
    """A COMMAND_LONG or COMMAND_INT, normalised. x, y: lat/lon (deg) for location commands."""

    command: int
    p: tuple[float, float, float, float, float, float, float]
    frame: int | None      # COMMAND_INT's frame; None for COMMAND_LONG
    src_sys: int
    src_comp: int
    is_int: bool
    x_int: int = 0
    y_int: int = 0


class Failed(Exception):
    """A command refused: carries the MAV_RESULT."""

    def __init__(self, result: int, text: str | None = None) -> None:
        super().__init__(text or "")
        self.result = result
        self.text = text


def finite(v: float) -> bool:
    return v is not None and math.isfinite(v)



def u16(v: float) -> int:
    if not math.isfinite(v):
        return 65535
    return int(min(max(round(v), 0), 65535))


def i16(v: float) -> int:
    if not math.isfinite(v):
        return 0
    return int(min(max(round(v), -32768), 32767))
