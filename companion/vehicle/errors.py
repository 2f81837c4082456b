"""The vehicle facade's exception types."""

from __future__ import annotations

from collections.abc import Sequence

from companion.link import LinkError

__all__ = [
    "ArmingError",
    "ModeChangeError",
    "NotInControlError",
    "TakeoffError",
    "VehicleError",
    "VehicleNotReady",
    "VehicleTimeout",
]


class VehicleError(LinkError):
    """Base of the facade's errors."""


class VehicleTimeout(VehicleError, TimeoutError):
    """A wait on the vehicle ran out of time (what was waited for is in the message)."""


class VehicleNotReady(VehicleTimeout):
    """``wait_ready`` timed out; ``missing`` lists the unmet conditions."""

    def __init__(self, missing: Sequence[str], timeout: float):
        self.missing = list(missing)
        super().__init__(f"vehicle not ready after {timeout:.3g} s: {', '.join(self.missing)}")


class ModeChangeError(VehicleError):
    """The mode did not change (refused, or accepted but not shown by the HEARTBEAT)."""


class ArmingError(VehicleError):
    """Arming failed; ``reasons`` are the autopilot's STATUSTEXTs (e.g. 'PreArm: ...')."""

    def __init__(self, message: str, reasons: Sequence[str]):
        self.reasons = list(reasons)
        why = f"; autopilot says: {' | '.join(self.reasons)}" if self.reasons else ""
        super().__init__(message + why)


class TakeoffError(VehicleError):
    """Take-off refused or not completed."""


class NotInControlError(VehicleError):
    """The vehicle is not in the companion's control mode (GUIDED / OFFBOARD): the pilot or a
    failsafe has it. ``mode`` is the mode it is in."""

    def __init__(self, mode: str, what: str):
        self.mode = mode
        super().__init__(f"cannot {what}: vehicle is in {mode}, not under companion control")
