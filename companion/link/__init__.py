"""The companion's MAVLink link: one asyncio connection to the autopilot over pymavlink.

:mod:`.core` the link itself (:class:`MavLink`: heartbeat, watchdog, subscriptions, commands),
:mod:`.transports` (UDP, TCP, serial as non-blocking fds), :mod:`.signing` (MAVLink 2 signing),
:mod:`.tlog` (the frame log), :mod:`.url` (connection URLs), :mod:`.subscription` (bounded
queues), :mod:`.events` (state changes, counters, acks), :mod:`.errors` (exception types).
Every public name is importable from ``companion.link``.
"""

import os

# MAVLink 2 everywhere; mavutil reads this at import time (we import the v20 dialect directly).
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.core import INT32_UNUSED, MavLink
from companion.link.errors import (
    CommandCancelled,
    CommandDenied,
    CommandError,
    CommandFailed,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
    CommandWrongMessage,
    LinkClosedError,
    LinkError,
    LinkUrlError,
    MessageTimeout,
    NotConnectedError,
    SigningKeyError,
)
from companion.link.events import CommandAck, LinkEvent, LinkState, LinkStats
from companion.link.signing import (
    DEFAULT_UNSIGNED_ALLOWED,
    load_private_signing_key,
    load_signing_key,
)
from companion.link.subscription import Subscription
from companion.link.tlog import TlogWriter, read_tlog
from companion.link.url import LinkUrl, parse_url

__all__ = [
    "DEFAULT_UNSIGNED_ALLOWED",
    "INT32_UNUSED",
    "CommandAck",
    "CommandCancelled",
    "CommandDenied",
    "CommandError",
    "CommandFailed",
    "CommandTemporarilyRejected",
    "CommandTimeout",
    "CommandUnsupported",
    "CommandWrongMessage",
    "LinkClosedError",
    "LinkError",
    "LinkEvent",
    "LinkState",
    "LinkStats",
    "LinkUrl",
    "LinkUrlError",
    "MavLink",
    "MessageTimeout",
    "NotConnectedError",
    "SigningKeyError",
    "Subscription",
    "TlogWriter",
    "load_private_signing_key",
    "load_signing_key",
    "mavlink2",
    "parse_url",
    "read_tlog",
]
