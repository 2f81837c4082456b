"""The link's exception types: one per way a link or a command fails (MAVSDK-like results)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mission.errors import PanelsweepError

__all__ = [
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
    "LinkUrlError",
    "MessageTimeout",
    "NotConnectedError",
    "SigningKeyError",
]


class LinkError(PanelsweepError):
    """Base of every error of the MAVLink link."""


class LinkUrlError(LinkError, ValueError):
    """A connection URL that cannot be used; says which URL, which part and why."""

    def __init__(self, url: str, reason: str):
        self.url = url
        self.reason = reason
        super().__init__(
            f"connection URL {url!r}: {reason} (examples: serial:///dev/serial0:921600, "
            "udpin://0.0.0.0:14550, udpout://192.168.1.10:14550, tcp://127.0.0.1:5760)")


class SigningKeyError(LinkError):
    """A signing key file that cannot be used (file, size, reason)."""


class LinkClosedError(LinkError):
    """The link (or the subscription) was closed."""


class NotConnectedError(LinkError):
    """No autopilot heartbeat yet, so the command has no target."""


class MessageTimeout(LinkError, TimeoutError):
    """No matching message arrived within the timeout."""


class CommandError(LinkError):
    """A command that did not succeed. ``result`` is the MAV_RESULT (None on timeout)."""

    def __init__(self, command: int, result: int | None, attempts: int, reason: str = "",
                 result_param2: int = 0):
        self.command = command
        self.command_name = _enum_name("MAV_CMD", command)
        self.result = result
        self.attempts = attempts
        self.result_param2 = result_param2
        self.reason = reason
        what = "no COMMAND_ACK" if result is None else _enum_name("MAV_RESULT", result)
        extra = f": {reason}" if reason else ""
        super().__init__(f"{self.command_name} ({command}) failed after {attempts} attempt(s): "
                         f"{what}{extra}")


class CommandTimeout(CommandError, TimeoutError):
    """No COMMAND_ACK after all retries (or IN_PROGRESS never finished)."""


class CommandTemporarilyRejected(CommandError):
    """MAV_RESULT_TEMPORARILY_REJECTED: valid but not now (busy); try again later."""


class CommandDenied(CommandError):
    """MAV_RESULT_DENIED: invalid parameters or not allowed in this state (e.g. pre-arm)."""


class CommandUnsupported(CommandError):
    """MAV_RESULT_UNSUPPORTED: the target does not know this command."""


class CommandFailed(CommandError):
    """MAV_RESULT_FAILED (or an unknown result): executed but failed."""


class CommandCancelled(CommandError):
    """MAV_RESULT_CANCELLED: a long-running command was cancelled."""


class CommandWrongMessage(CommandUnsupported):
    """MAV_RESULT_COMMAND_LONG_ONLY / COMMAND_INT_ONLY: resend with the other message."""


# MAV_RESULT_CANCELLED (6) is in common.xml but not in pymavlink 2.4.50's generated dialect
_MAV_RESULT_CANCELLED = 6

RESULT_ERRORS: dict[int, type[CommandError]] = {
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED: CommandTemporarilyRejected,
    mavlink2.MAV_RESULT_DENIED: CommandDenied,
    mavlink2.MAV_RESULT_UNSUPPORTED: CommandUnsupported,
    mavlink2.MAV_RESULT_FAILED: CommandFailed,
    _MAV_RESULT_CANCELLED: CommandCancelled,
    mavlink2.MAV_RESULT_COMMAND_LONG_ONLY: CommandWrongMessage,
    mavlink2.MAV_RESULT_COMMAND_INT_ONLY: CommandWrongMessage,
}


def _enum_name(enum_name: str, value: int) -> str:
    if enum_name == "MAV_RESULT" and value == _MAV_RESULT_CANCELLED:
        return "MAV_RESULT_CANCELLED"
    entry = mavlink2.enums.get(enum_name, {}).get(value)
    return entry.name if entry is not None else f"{enum_name}_{value}"
