"""Actions: mode changes confirmed from the HEARTBEAT, taking control, arming with retries and
the autopilot's reasons, takeoff, land, RTL (MAVSDK's action plugin)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Sequence

import numpy as np

from companion.link import (
    CommandDenied,
    CommandError,
    CommandFailed,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
    mavlink2,
)
from companion.vehicle.errors import ArmingError, ModeChangeError, TakeoffError, VehicleTimeout
from companion.vehicle.modes import (
    LAND_MODE,
    RTL_MODES,
    Flavor,
    canonical_mode,
    custom_mode_word,
    encode_mode,
)
from companion.vehicle.plugin import Plugin

log = logging.getLogger("companion.vehicle")

__all__ = ["ActionPlugin"]


class ActionPlugin(Plugin):
    """Commands that change what the vehicle does."""

    async def set_mode(self, name: str, timeout: float = 3.0) -> None:
        """Switch to mode ``name`` and wait (at most ``timeout`` s) until the HEARTBEAT shows
        it. Raises :class:`ModeChangeError` (refused, or accepted and not shown)."""
        flavor = self.ap._flavor()
        target = canonical_mode(flavor, name)
        if self.ap.mode == target:
            return
        base, p2, p3 = encode_mode(flavor, target, armed=self.ap.armed)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        sub = self.ap.subscribe_state(maxsize=16)
        self.ap._requested.add(target)
        try:
            try:
                await self.ap.link.command_long(mavlink2.MAV_CMD_DO_SET_MODE, [base, p2, p3],
                                             timeout=min(1.0, timeout))
            except CommandUnsupported:
                # old firmware: the SET_MODE message has no ack; the heartbeat tells
                self.ap.link.send(self.ap.link.mav.set_mode_encode(self.ap.link.target_system or 0,
                                                             base,
                                                             custom_mode_word(flavor, target)))
            except CommandError as exc:
                raise ModeChangeError(f"{target} refused by {flavor.value}: {exc}") from exc
            while self.ap.mode != target:
                remaining = deadline - loop.time()
                if remaining <= 0:
                    raise ModeChangeError(
                        f"{target} accepted but the HEARTBEAT still shows {self.ap.mode} after "
                        f"{timeout:.3g} s (RC mode switch or failsafe overriding?)")
                with contextlib.suppress(TimeoutError):
                    await sub.get(remaining)
        finally:
            sub.close()
            self.ap._requested.discard(target)

    async def take_control(self, timeout: float = 5.0) -> None:
        """Enter the companion's control mode, holding the current position.

        PX4: stream a hold set-point for 1 s before switching to OFFBOARD (it refuses the mode
        without a live stream). ArduCopter: switch to GUIDED.
        """
        flavor = self.ap._flavor()
        if self.ap._target is None or not self.ap.in_control:
            # from the pilot's (or AUTO's) hands: hold where the vehicle is now, never fly back
            # to a set-point left over from before a takeover
            self.ap.setpoints._hold_target()
        if flavor is Flavor.PX4 and not self.ap.in_control:
            self.ap._stream_always = True
            try:
                await asyncio.sleep(1.0)
                await self.set_mode("OFFBOARD", timeout=max(1.0, timeout - 1.0))
            finally:
                self.ap._stream_always = False
        else:
            await self.set_mode(self.ap.control_mode, timeout=timeout)

    async def arm(self, timeout: float = 30.0, confirm_s: float = 3.0,
                  backoff_s: Sequence[float] = (0.5, 1.0, 2.0, 4.0)) -> None:
        """Arm; retry with backoff while the autopilot refuses (pre-arm checks, EKF not ready)
        until ``timeout`` s; confirmed from the HEARTBEAT (within ``confirm_s`` s of the ack).

        Raises :class:`ArmingError` with the autopilot's STATUSTEXT reasons.
        """
        if self.ap.armed:
            return
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        reasons: list[str] = []
        attempt = 0
        while True:
            attempt += 1
            since = loop.time()
            error = ""
            try:
                await self.ap.link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1, 0])
                if await self._wait_for(lambda: self.ap.armed, min(confirm_s,
                                                                 max(0.1, deadline - loop.time()))):
                    return
                error = "accepted but HEARTBEAT not armed"
            except (CommandDenied, CommandTemporarilyRejected, CommandFailed,
                    CommandTimeout) as exc:
                error = str(exc)
            except CommandUnsupported as exc:
                raise ArmingError(f"arming not supported: {exc}", reasons) from exc
            await asyncio.sleep(0.05)  # let the STATUSTEXT sent with a refusal be processed
            new = [s.text for s in self.ap.statustexts if s.t >= since
                   and s.severity <= mavlink2.MAV_SEVERITY_WARNING]
            for r in new:
                if r not in reasons:
                    reasons.append(r)
            wait = backoff_s[min(attempt - 1, len(backoff_s) - 1)]
            msg = f"arm attempt {attempt} failed ({error})" + (f": {new[-1]}" if new else "")
            self._say(msg, mavlink2.MAV_SEVERITY_WARNING)
            if loop.time() + wait >= deadline:
                raise ArmingError(f"could not arm within {timeout:.3g} s after {attempt} "
                                  f"attempt(s): {error}", reasons)
            await asyncio.sleep(wait)

    async def disarm(self, timeout: float = 3.0, force: bool = False) -> None:
        """Disarm (``force`` = 21196, the MAVLink magic to disarm in flight: emergencies
        only) and confirm from the HEARTBEAT."""
        await self.ap.link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                                     [0, 21196 if force else 0])
        if not await self._wait_for(lambda: not self.ap.armed, timeout):
            raise VehicleTimeout(f"disarm accepted but still armed after {timeout:.3g} s")

    async def takeoff(self, alt_m: float, timeout: float = 60.0, tolerance_m: float = 0.3
                      ) -> None:
        """Take off to ``alt_m`` metres above home and wait until within ``tolerance_m``.

        ArduCopter: GUIDED (confirmed), arm, NAV_TAKEOFF param7 = height above home; then the
        companion holds the climb-out point. PX4: arm, NAV_TAKEOFF param7 = AMSL altitude of
        home + ``alt_m`` (lat/lon/yaw NaN = here); PX4 climbs in AUTO.TAKEOFF and holds in
        AUTO.LOITER (call :meth:`take_control` to fly OFFBOARD afterwards).
        Retries NAV_TAKEOFF with backoff while refused (EKF still converging).
        """
        if not alt_m > 0:
            raise TakeoffError(f"takeoff altitude must be > 0 m, got {alt_m!r}")
        flavor = self.ap._flavor()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        if flavor is Flavor.ARDUCOPTER:
            await self.set_mode("GUIDED", timeout=min(5.0, timeout))
        attempt = 0
        while True:
            attempt += 1
            await self.arm(timeout=max(1.0, deadline - loop.time()))
            try:
                if flavor is Flavor.ARDUCOPTER:
                    # zeros for the unused params, as ArduPilot's own clients send them
                    await self.ap.link.command_long(mavlink2.MAV_CMD_NAV_TAKEOFF,
                                                 [0, 0, 0, 0, 0, 0, alt_m])
                else:
                    home = self.ap.telemetry.home
                    if home is None:
                        raise TakeoffError("PX4 takeoff needs the home position (none yet)")
                    await self.ap.link.command_long(mavlink2.MAV_CMD_NAV_TAKEOFF,
                                                 [None] * 6 + [home.alt_amsl_m + alt_m])
                break
            except (CommandDenied, CommandTemporarilyRejected, CommandFailed,
                    CommandTimeout) as exc:
                wait = min(4.0, 0.5 * 2 ** (attempt - 1))
                self._say(f"takeoff refused ({exc}); retrying in {wait:.1f} s",
                          mavlink2.MAV_SEVERITY_WARNING)
                if loop.time() + wait >= deadline:
                    raise TakeoffError(f"takeoff refused after {attempt} attempt(s): {exc}"
                                       ) from exc
                await asyncio.sleep(wait)
        home_z = self._home_z()

        def reached() -> bool:
            lp = self.ap.telemetry.local_position
            return lp is not None and (home_z - lp.pos_ned[2]) >= alt_m - tolerance_m
        self.ap._requested.update(("AUTO.TAKEOFF", "AUTO.LOITER"))
        try:
            ok = await self._wait_for(reached, max(0.0, deadline - loop.time()),
                                      abort=self._left_takeoff)
        finally:
            self.ap._requested.difference_update(("AUTO.TAKEOFF", "AUTO.LOITER"))
        if not ok:
            if self._left_takeoff():
                raise TakeoffError(f"takeoff interrupted: vehicle now in {self.ap.mode}"
                                   f"{'' if self.ap.armed else ', disarmed'}")
            raise TakeoffError(f"did not reach {alt_m:.2f} m within {timeout:.3g} s "
                               f"(height {home_z - self.ap.position_ned()[2]:.2f} m)")
        if flavor is Flavor.ARDUCOPTER:
            # hold the climb-out point from now on (not during the climb: a position target
            # would replace ArduCopter's takeoff controller)
            p = self.ap.position_ned()
            self.ap.setpoints._set_target(np.array([p[0], p[1], home_z - alt_m]), self.ap.yaw(),
                                          None)

    def _left_takeoff(self) -> bool:
        if not self.ap.armed:
            return True
        if self.ap.flavor is Flavor.ARDUCOPTER:
            return self.ap.mode != "GUIDED"
        return self.ap.mode not in ("AUTO.TAKEOFF", "AUTO.LOITER", "OFFBOARD")

    def _home_z(self) -> float:
        home = self.ap.telemetry.home
        if home is None:
            return 0.0
        z = float(home.pos_ned[2])
        if math.isfinite(z):
            return z
        # ArduPilot 4.7 sends NaN x/y/z without a home-to-origin vector (older ones 0):
        # the altitudes, both AMSL, give it
        o = self.ap.telemetry.origin
        return float(o.alt_amsl_m - home.alt_amsl_m) if o is not None else 0.0

    async def land(self, timeout: float = 5.0) -> None:
        """NAV_LAND here (yaw NaN = keep); confirmed by LAND / AUTO.LAND in the HEARTBEAT."""
        flavor = self.ap._flavor()
        self.ap._target = None
        # param4 (yaw) NaN = keep heading; lat/lon NaN (PX4) / 0 (ArduCopter) = land here
        here = math.nan if flavor is Flavor.PX4 else 0.0
        await self._command_to_mode(mavlink2.MAV_CMD_NAV_LAND,
                                    [0, 0, 0, math.nan, here, here, math.nan if
                                     flavor is Flavor.PX4 else 0.0],
                                    (LAND_MODE[flavor],), timeout, "land")

    async def rtl(self, timeout: float = 5.0) -> None:
        """NAV_RETURN_TO_LAUNCH; confirmed by RTL / AUTO.RTL in the HEARTBEAT."""
        flavor = self.ap._flavor()
        self.ap._target = None
        await self._command_to_mode(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, [],
                                    RTL_MODES[flavor], timeout, "RTL")

    async def wait_landed(self, timeout: float) -> None:
        """Wait until the vehicle is on the ground and disarmed (ArduCopter/PX4 disarm after
        landing), at most ``timeout`` s."""
        def landed() -> bool:
            return not self.ap.armed and self.ap.telemetry.landed_state in (
                None, mavlink2.MAV_LANDED_STATE_ON_GROUND, mavlink2.MAV_LANDED_STATE_UNDEFINED)
        if not await self._wait_for(landed, timeout):
            raise VehicleTimeout(f"not landed and disarmed within {timeout:.3g} s")

    async def _command_to_mode(self, command: int, params: Sequence[float | None],
                               modes: Sequence[str], timeout: float, what: str) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        self.ap._requested.update(modes)
        try:
            try:
                await self.ap.link.command_long(command, params, timeout=min(1.0, timeout))
            except CommandError as exc:
                # fall back to the mode itself (e.g. a firmware that refuses the NAV command)
                log.warning("%s command refused (%s); setting mode %s", what, exc, modes[0])
                await self.set_mode(modes[0], timeout=max(0.5, deadline - loop.time()))
                return
            if not await self._wait_for(lambda: self.ap.mode in modes,
                                        max(0.0, deadline - loop.time())):
                raise ModeChangeError(f"{what} accepted but the HEARTBEAT shows {self.ap.mode}")
        finally:
            self.ap._requested.difference_update(modes)
