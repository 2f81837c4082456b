"""Set-points: the position target the companion flies, streamed with
SET_POSITION_TARGET_LOCAL_NED (PX4 OFFBOARD needs > 2 Hz; ArduCopter GUIDED holds a target,
re-sent at a low rate only against lost packets) (MAVSDK's offboard plugin)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Sequence

import numpy as np

from companion.link import (
    LinkError,
    mavlink2,
)
from companion.vehicle.errors import NotInControlError, VehicleError, VehicleTimeout
from companion.vehicle.modes import Flavor
from companion.vehicle.plugin import Plugin

log = logging.getLogger("companion.vehicle")

__all__ = ["POSITION_VELOCITY_YAW_MASK", "POSITION_YAW_MASK", "SetpointPlugin"]

#: SET_POSITION_TARGET type_mask: position + yaw (ignore velocity, acceleration, yaw rate)
POSITION_YAW_MASK = 0b0000_1001_1111_1000  # 2552, what MAVSDK sends
#: position + velocity feed-forward + yaw
POSITION_VELOCITY_YAW_MASK = 0b0000_1001_1100_0000  # 2496


class SetpointPlugin(Plugin):
    """The companion's position target and its stream."""

    @property
    def target(self) -> tuple[np.ndarray, float, np.ndarray | None] | None:
        """The position target being streamed: (pos_ned m, yaw rad, vel_ned m/s or None),
        or None (no target: takeoff, land, RTL, or not flying)."""
        if self.ap._target is None:
            return None
        pos, yaw, vel = self.ap._target
        return pos.copy(), yaw, None if vel is None else vel.copy()

    def keep_control_available(self, on: bool) -> None:
        """While ``on`` and the pilot (not the companion) flies, keep the companion's control
        mode available to the pilot's mode switch: PX4 refuses OFFBOARD unless a set-point
        stream above 2 Hz is already running, so the set-point task streams a hold set-point
        that follows the vehicle's current position and yaw (switching back holds where the
        pilot left the vehicle). PX4 ignores set-points in every other mode, so this does not
        fight the pilot. ArduCopter's GUIDED needs no stream: nothing is sent there."""
        self.ap._keep_available = bool(on)

    def set_position_target(self, pos_ned: Sequence[float], yaw: float,
                            vel_ned: Sequence[float] | None = None) -> None:
        """Track ``pos_ned`` (m, local NED) with heading ``yaw`` (rad) and optional velocity
        feed-forward ``vel_ned`` (m/s); streamed by the set-point task. Requires control."""
        if not self.ap.in_control:
            raise NotInControlError(self.ap.mode, "set a position target")
        self._set_target(np.asarray(pos_ned, float), float(yaw),
                         None if vel_ned is None else np.asarray(vel_ned, float))

    async def goto_local_ned(self, pos_ned: Sequence[float], yaw: float, *,
                             tolerance_m: float = 0.2, speed_tolerance: float = 0.3,
                             timeout: float = 60.0) -> None:
        """Fly to ``pos_ned`` (m, local NED) with heading ``yaw`` (rad); return when within
        ``tolerance_m`` and slower than ``speed_tolerance`` (m/s).

        Raises :class:`NotInControlError` when not (or no longer) in GUIDED / OFFBOARD (the
        pilot took over) and :class:`VehicleTimeout` after ``timeout`` s.
        """
        target = np.asarray(pos_ned, float)
        if target.shape != (3,) or not np.all(np.isfinite(target)) or not math.isfinite(yaw):
            raise VehicleError(f"goto target must be 3 finite NED metres and a finite yaw, got "
                               f"{pos_ned!r}, {yaw!r}")
        self.set_position_target(target, yaw)

        def arrived() -> bool:
            lp = self.ap.telemetry.local_position
            return (lp is not None and float(np.linalg.norm(lp.pos_ned - target)) <= tolerance_m
                    and float(np.linalg.norm(lp.vel_ned)) <= speed_tolerance)
        ok = await self._wait_for(arrived, timeout, abort=lambda: not self.ap.in_control)
        if not self.ap.in_control:
            raise NotInControlError(self.ap.mode, "continue goto")
        if not ok:
            d = float(np.linalg.norm(self.ap.position_ned() - target))
            raise VehicleTimeout(f"goto {target.round(2).tolist()} not reached within "
                                 f"{timeout:.3g} s ({d:.2f} m away)")

    def hold(self) -> None:
        """Hold the current position and yaw (stays in the control mode)."""
        if not self.ap.in_control:
            raise NotInControlError(self.ap.mode, "hold")
        self._hold_target()

    def _hold_target(self) -> None:
        p = self.ap.position_ned()
        if self.ap.floor is not None:  # a hold never asks to sink (the pilot may be below it)
            p = self.ap.floor.clamp(p)
        self._set_target(p, self.ap.yaw(), None)

    def _set_target(self, pos: np.ndarray, yaw: float, vel: np.ndarray | None) -> None:
        self.ap._target = (pos.copy(), yaw, None if vel is None else vel.copy())
        self._send_setpoint()  # now, not at the next tick: the pilot sees no lag

    def _send_setpoint(self) -> None:
        if self.ap._target is None or self.ap.link.target_system is None:
            return
        pos, yaw, vel = self.ap._target
        if self.ap.floor is not None and not self.ap.floor.allows(pos):
            # the one place set-points leave the companion: nothing below the floor does
            self.ap._target = None
            self.ap.floor.refuse(self, pos)
            return
        mask = POSITION_YAW_MASK if vel is None else POSITION_VELOCITY_YAW_MASK
        v = (0.0, 0.0, 0.0) if vel is None else tuple(float(x) for x in vel)
        msg = self.ap.link.mav.set_position_target_local_ned_encode(
            self.ap.link.boot_ms(), self.ap.link.target_system, self.ap.link.target_component,
            mavlink2.MAV_FRAME_LOCAL_NED, mask, float(pos[0]), float(pos[1]), float(pos[2]),
            *v, 0.0, 0.0, 0.0, float(yaw), 0.0)
        with contextlib.suppress(LinkError):
            self.ap.link.send(msg)
            self.ap.setpoints_sent += 1

    async def _setpoint_loop(self) -> None:
        rate = self.ap._setpoint_rate_hz or (20.0 if self.ap.flavor is Flavor.PX4 else 4.0)
        period = 1.0 / rate
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while True:
            # stream only while we fly (or prime OFFBOARD): never fight the pilot's mode
            if self.ap._target is not None and (self.ap.in_control or self.ap._stream_always):
                self._send_setpoint()
            elif (self.ap._keep_available and self.ap.flavor is Flavor.PX4 and self.ap.armed
                  and self.ap.telemetry.local_position is not None
                  and self.ap.telemetry.attitude is not None):
                self._hold_target()  # follows the pilot: sent now, so OFFBOARD stays possible
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))
