"""Exception types of the pure layer.

Every error a user can cause carries enough to fix it: the file, the field, the value and the
reason. The CLI turns any :class:`PanelsweepError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "AirframeError",
    "FieldProblem",
    "HardwareConfigError",
    "KinematicsError",
    "MissionError",
    "PanelsweepError",
    "PlanningError",
    "UnreachableError",
]


@dataclass(frozen=True)
class FieldProblem:
    """One thing wrong with one field of an input file.

    ``line`` is 1-based and ``None`` when the format does not give it (TOML via tomllib).
    """

    file: str
    field: str
    value: object
    reason: str
    line: int | None = None

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{where}: {self.field} = {self.value!r}: {self.reason}"


class PanelsweepError(Exception):
    """Base of every error panelsweep raises for bad input or an impossible request."""


class _FileError(PanelsweepError):
    def __init__(self, problems: list[FieldProblem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


class AirframeError(_FileError):
    """An airframe file (TOML) or preset name that cannot be used."""


class MissionError(_FileError):
    """A mission file (YAML) that cannot be used."""


class HardwareConfigError(_FileError):
    """A hardware config file (TOML: pins, buses, addresses) that cannot be used."""


class KinematicsError(PanelsweepError, ValueError):
    """Bad arguments to a kinematics function (shapes, non-finite values)."""


class UnreachableError(KinematicsError):
    """A target the arm cannot reach; ``reason`` says which constraint fails."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class PlanningError(PanelsweepError):
    """A plan that cannot be made (the message says for which panel and why)."""
