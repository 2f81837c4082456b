"""Parameters: read and write one autopilot parameter over the MAVLink parameter protocol
(PARAM_REQUEST_READ / PARAM_SET, each answered by PARAM_VALUE; MAVSDK's param plugin).

Integer parameters travel in PARAM_VALUE's float field in the flavour's encoding (MAVLink
parameter protocol, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_*): ArduPilot casts the integer to a
float (C_CAST), PX4 puts the integer's bytes in the float (BYTEWISE). A write is confirmed only by
the autopilot's PARAM_VALUE echo of the new value; every wait has a timeout.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from companion.link import MessageTimeout, mavlink2
from companion.vehicle.errors import VehicleError
from companion.vehicle.modes import Flavor
from companion.vehicle.plugin import Plugin

__all__ = ["ParamError", "ParamPlugin"]

M = mavlink2
# struct format of each integer MAV_PARAM_TYPE inside the 4 bytes of a bytewise float
_BYTEWISE = {M.MAV_PARAM_TYPE_UINT8: "<B3x", M.MAV_PARAM_TYPE_INT8: "<b3x",
             M.MAV_PARAM_TYPE_UINT16: "<H2x", M.MAV_PARAM_TYPE_INT16: "<h2x",
             M.MAV_PARAM_TYPE_UINT32: "<I", M.MAV_PARAM_TYPE_INT32: "<i"}


class ParamError(VehicleError):
    """A parameter could not be read or written (unknown name, no reply, value not taken)."""


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamPlugin(Plugin):
    """One parameter at a time, by name (at most 16 characters, as the protocol allows)."""

    def _bytewise(self) -> bool:
        return self.ap._flavor() is Flavor.PX4

    def _decode(self, m: Any) -> float:
        ptype = int(m.param_type)
        if self._bytewise() and ptype in _BYTEWISE:
            return float(struct.unpack(_BYTEWISE[ptype], struct.pack("<f", m.param_value))[0])
        return float(m.param_value)

    def _encode(self, value: float, ptype: int) -> float:
        if self._bytewise() and ptype in _BYTEWISE:
            return struct.unpack("<f", struct.pack(_BYTEWISE[ptype], round(value)))[0]
        return float(value)

    async def _exchange(self, name: str, send: Any, timeout: float, retries: int) -> Any:
        link = self.ap.link
        if not 0 < len(name) <= 16:
            raise ParamError(f"parameter name {name!r}: must be 1 to 16 characters")
        sub = link.subscribe("PARAM_VALUE", lambda m: _name(m.param_id) == name,
                             src_component=link.target_component, maxsize=8)
        try:
            for _ in range(retries + 1):
                send()
                try:
                    return await sub.get(timeout)
                except MessageTimeout:
                    continue
        finally:
            sub.close()
        raise ParamError(f"parameter {name}: no PARAM_VALUE after {retries + 1} request(s) of "
                         f"{timeout:.3g} s (unknown to this autopilot?)")

    async def get_param(self, name: str, timeout: float = 1.0, retries: int = 2) -> float:
        """The value of parameter ``name`` (integer types decoded to their integer value)."""
        m = await self._read(name, timeout, retries)
        return self._decode(m)

    async def _read(self, name: str, timeout: float, retries: int) -> Any:
        link = self.ap.link

        def send() -> None:
            link.send(link.mav.param_request_read_encode(
                link.target_system or 0, link.target_component, name.encode("ascii"), -1))
        return await self._exchange(name, send, timeout, retries)

    async def set_param(self, name: str, value: float, timeout: float = 1.0,
                        retries: int = 2) -> float:
        """Write ``value`` to parameter ``name`` (its type read from the autopilot first) and
        return the value the autopilot echoes; raises :class:`ParamError` if the echo differs
        (the autopilot refused or rounded it) or never comes."""
        if not math.isfinite(value):
            raise ParamError(f"parameter {name}: value {value!r} is not a finite number")
        ptype = int((await self._read(name, timeout, retries)).param_type)
        link = self.ap.link
        wire = self._encode(value, ptype)

        def send() -> None:
            link.send(link.mav.param_set_encode(link.target_system or 0, link.target_component,
                                                name.encode("ascii"), wire, ptype))
        got = self._decode(await self._exchange(name, send, timeout, retries))
        want = float(round(value)) if ptype in _BYTEWISE else float(value)
        if not math.isclose(got, want, rel_tol=1e-6, abs_tol=1e-6):
            raise ParamError(f"parameter {name}: wrote {value!r}, the autopilot holds {got!r}")
        return got
