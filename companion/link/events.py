"""Small data types of the link: its state changes, counters and command acks."""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["CommandAck", "LinkEvent", "LinkState", "LinkStats"]


class LinkState(enum.Enum):
    """Kinds of :class:`LinkEvent`."""

    CONNECTED = "connected"
    LOST = "lost"
    REGAINED = "regained"


@dataclass(frozen=True)
class LinkEvent:
    """The autopilot link changed state at loop time ``t`` (s)."""

    state: LinkState
    t: float
    system_id: int
    silence_s: float = 0.0


@dataclass
class LinkStats:
    """Counters of the link (all since start)."""

    rx_frames: int = 0
    rx_bytes: int = 0
    tx_frames: int = 0
    tx_bytes: int = 0
    tx_dropped: int = 0  # no peer yet, socket full or disconnected
    bad_data: int = 0  # malformed bytes, bad CRC, bad length
    unknown_msgs: int = 0  # valid frames with an id outside the dialect
    rejected_unsigned: int = 0  # refused because signing is on and they were not (validly) signed
    bad_signature: int = 0
    foreign_datagrams: int = 0  # UDP datagrams from another address than the autopilot's
    handler_errors: int = 0  # exceptions in filters / callbacks / command handlers (logged)
    queue_overflows: int = 0  # messages dropped from full subscription queues
    reconnects: int = 0


@dataclass(frozen=True)
class CommandAck:
    """A successful command: the COMMAND_ACK fields plus attempts and round-trip time (s)."""

    command: int
    result: int
    progress: int
    result_param2: int
    attempts: int
    rtt_s: float
