"""The ``Autopilot`` facade: what the mission executor needs from the flight controller.

One plugin per concern, as MAVSDK has them: :mod:`.telemetry`, :mod:`.action`,
:mod:`.setpoints`; :class:`Autopilot` composes them and keeps the state they share.

One object over one :class:`companion.link.MavLink`, for both autopilot flavours:

* ArduCopter: the companion flies in GUIDED; position targets are SET_POSITION_TARGET_LOCAL_NED
  (they hold, so they are re-sent at a low rate only to survive lost packets).
* PX4: the companion flies in OFFBOARD, which needs a continuous set-point stream above 2 Hz
  before and during the mode (COM_OF_LOSS_T); the set-point task streams at 20 Hz.

It requests every message it needs with SET_MESSAGE_INTERVAL (real ArduCopter streams nothing
on a companion port) and again after the link comes back, keeps a telemetry cache in SI units
and the local NED frame, confirms mode changes from the HEARTBEAT (never from the COMMAND_ACK
alone), retries arming with backoff and reports the autopilot's STATUSTEXT reasons, and
announces mode / armed changes within one heartbeat. Every wait has a timeout.

Library choice: everything here is pymavlink through our own link, not MAVSDK-Python. MAVSDK
4.x owns its own connection (a second UDP port or a mavlink-router endpoint), runs its own
threads in real time (it cannot run on the lockstep virtual-time loop of ``sim_bridge.clock``),
cannot be given our signing key or tlog, and hides the ACK/heartbeat details the pilot-takeover
and retry logic need. One link keeps one system/component identity, one signed channel and one
complete log.

Units: SI (m, m/s, rad, rad/s, s, V, A) in the local NED frame of the autopilot (origin = EKF
origin); degrees only in lat/lon (WGS-84, deg) and in mode names at the edges.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from companion.link import (
    MavLink,
    Subscription,
)
from companion.vehicle.action import ActionPlugin
from companion.vehicle.convert import MSG_IDS
from companion.vehicle.errors import VehicleError, VehicleTimeout
from companion.vehicle.modes import CONTROL_MODE, Flavor
from companion.vehicle.params import ParamPlugin
from companion.vehicle.records import Readiness, StateChange, StatusText, Telemetry
from companion.vehicle.setpoints import SetpointPlugin
from companion.vehicle.telemetry import DEFAULT_RATES_HZ, TELEMETRY_TYPES, TelemetryPlugin

log = logging.getLogger("companion.vehicle")

__all__ = ["Autopilot"]


class Autopilot:
    """Facade over a :class:`MavLink` to ArduCopter or PX4.

    ``flavor``: "arducopter", "px4" or None (from the HEARTBEAT's autopilot field).
    ``rates_hz``: message -> rate overrides of :data:`DEFAULT_RATES_HZ` (0 = do not request).
    ``setpoint_rate_hz``: set-point stream rate (default 20 Hz PX4, 4 Hz ArduCopter).
    ``notify(text, severity)``: called for things an operator should see (arming retries...);
    the service wires it to :class:`companion.telemetry.GroundStation.statustext`.
    Start with ``await ap.start(timeout)``; stop with ``await ap.close()`` (the link stays open).
    """

    def __init__(self, link: MavLink, *, flavor: str | Flavor | None = None,
                 rates_hz: Mapping[str, float] | None = None,
                 setpoint_rate_hz: float | None = None,
                 notify: Callable[[str, int], Any] | None = None):
        self.link = link
        self.flavor: Flavor | None = None if flavor is None else Flavor(flavor)
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        if rates_hz:
            unknown = sorted(set(rates_hz) - set(MSG_IDS))
            if unknown:
                raise VehicleError(f"rates_hz: unknown message type(s) {unknown}")
            self.rates_hz.update(rates_hz)
        self._setpoint_rate_hz = setpoint_rate_hz
        self._notify = notify
        self.telemetry = Telemetry()
        self.mode: str = "UNKNOWN"
        self.armed: bool = False
        self.custom_mode: int | None = None
        self.heartbeat_t: float | None = None
        self.statustexts: collections.deque[StatusText] = collections.deque(maxlen=200)
        self.interval_results: dict[str, str] = {}
        self.interval_rounds = 0  # how many times the intervals were (re)requested
        self._chunks: dict[int, list[str]] = {}
        self._state_subs: list[Subscription] = []
        self._state_callbacks: list[Callable[[StateChange], Any]] = []
        self._requested: set[str] = set()
        self._target: tuple[np.ndarray, float, np.ndarray | None] | None = None
        self._stream_always = False
        self._keep_available = False
        self.setpoints_sent = 0
        # the run-time floor (issue 15): companion.altitude.SetpointFloor, set once the
        # altitude checks established it; the set-point plugin sends nothing below it
        self.floor: Any = None
        self._tasks: list[asyncio.Task[Any]] = []
        self._sub: Subscription | None = None
        #: called with every DISTANCE_SENSOR (the autopilot's rangefinder, issue 17)
        self.distance_listeners: list[Callable[[Any], object]] = []
        self._first_hb = asyncio.Event()
        self._started = False
        self._closed = False
        #: the concerns, one plugin each (MAVSDK's telemetry / action / offboard / param)
        self.telemetry_plugin = TelemetryPlugin(self)
        self.action = ActionPlugin(self)
        self.setpoints = SetpointPlugin(self)
        self.params = ParamPlugin(self)

    async def start(self, timeout: float = 10.0) -> None:
        """Wait (at most ``timeout`` s) for the autopilot's heartbeat, learn the flavour,
        start the telemetry and set-point tasks and request the message intervals."""
        if self._started:
            return
        loop = asyncio.get_running_loop()
        self._sub = self.link.subscribe(TELEMETRY_TYPES, self._from_autopilot, maxsize=1024)
        self._tasks.append(loop.create_task(self.telemetry_plugin._telemetry_loop(),
                                            name="vehicle-telemetry"))
        hb = self.link.autopilot.last_heartbeat if self.link.autopilot else None
        if hb is not None:
            self.telemetry_plugin._on_heartbeat(hb)
        try:
            await asyncio.wait_for(self._first_hb.wait(), timeout)
        except TimeoutError:
            await self.close()
            raise VehicleTimeout(f"no autopilot HEARTBEAT within {timeout:.3g} s") from None
        self._tasks.append(loop.create_task(self.setpoints._setpoint_loop(),
                                            name="vehicle-setpoints"))
        self.link.on_link_change(self.telemetry_plugin._on_link_change)
        self._started = True
        await self.request_message_intervals()
        await self.telemetry_plugin._request_once("HOME_POSITION")
        await self.telemetry_plugin._request_once("GPS_GLOBAL_ORIGIN")

    async def close(self) -> None:
        """Stop the facade's tasks (the link itself stays open)."""
        self._closed = True
        self._target = None
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        self._tasks.clear()
        if self._sub is not None:
            self._sub.close()
        for s in self._state_subs:
            s.close()

    def _from_autopilot(self, m: Any) -> bool:
        ts = self.link.target_system
        return (m.get_srcComponent() == self.link.target_component
                and (ts is None or m.get_srcSystem() == ts))

    @property
    def control_mode(self) -> str:
        """The mode the companion flies in: GUIDED (ArduCopter) or OFFBOARD (PX4)."""
        return CONTROL_MODE[self._flavor()]

    @property
    def in_control(self) -> bool:
        """The vehicle is in the companion's control mode."""
        return self.flavor is not None and self.mode == CONTROL_MODE[self.flavor]

    def _flavor(self) -> Flavor:
        if self.flavor is None:
            raise VehicleError("autopilot flavour unknown: call await start() first")
        return self.flavor

    # ---- the plugins' API, so callers keep one object ---------------------------------
    async def request_message_intervals(self, timeout: float = 1.0) -> dict[str, str]:
        """See :meth:`TelemetryPlugin.request_message_intervals`."""
        return await self.telemetry_plugin.request_message_intervals(timeout)

    def subscribe_state(self, maxsize: int = 32) -> Subscription:
        """See :meth:`TelemetryPlugin.subscribe_state`."""
        return self.telemetry_plugin.subscribe_state(maxsize)

    def on_state_change(self, callback: Callable[[StateChange], Any]) -> None:
        """See :meth:`TelemetryPlugin.on_state_change`."""
        return self.telemetry_plugin.on_state_change(callback)

    def position_ned(self) -> np.ndarray:
        """See :meth:`TelemetryPlugin.position_ned`."""
        return self.telemetry_plugin.position_ned()

    def attitude_target(self, max_age_s: float | None = None
                        ) -> tuple[float, float, float] | None:
        """See :meth:`TelemetryPlugin.attitude_target`."""
        return self.telemetry_plugin.attitude_target(max_age_s)

    def yaw(self) -> float:
        """See :meth:`TelemetryPlugin.yaw`."""
        return self.telemetry_plugin.yaw()

    def readiness(self) -> Readiness:
        """See :meth:`TelemetryPlugin.readiness`."""
        return self.telemetry_plugin.readiness()

    async def wait_ready(self, timeout: float, poll_s: float = 0.25) -> Readiness:
        """See :meth:`TelemetryPlugin.wait_ready`."""
        return await self.telemetry_plugin.wait_ready(timeout, poll_s)

    async def set_mode(self, name: str, timeout: float = 3.0) -> None:
        """See :meth:`ActionPlugin.set_mode`."""
        return await self.action.set_mode(name, timeout)

    async def take_control(self, timeout: float = 5.0) -> None:
        """See :meth:`ActionPlugin.take_control`."""
        return await self.action.take_control(timeout)

    async def arm(self, timeout: float = 30.0, confirm_s: float = 3.0,
                  backoff_s: Sequence[float] = (0.5, 1.0, 2.0, 4.0)) -> None:
        """See :meth:`ActionPlugin.arm`."""
        return await self.action.arm(timeout, confirm_s, backoff_s)

    async def disarm(self, timeout: float = 3.0, force: bool = False) -> None:
        """See :meth:`ActionPlugin.disarm`."""
        return await self.action.disarm(timeout, force)

    async def takeoff(self, alt_m: float, timeout: float = 60.0, tolerance_m: float = 0.3
                      ) -> None:
        """See :meth:`ActionPlugin.takeoff`."""
        return await self.action.takeoff(alt_m, timeout, tolerance_m)

    async def land(self, timeout: float = 5.0) -> None:
        """See :meth:`ActionPlugin.land`."""
        return await self.action.land(timeout)

    async def rtl(self, timeout: float = 5.0) -> None:
        """See :meth:`ActionPlugin.rtl`."""
        return await self.action.rtl(timeout)

    async def wait_landed(self, timeout: float) -> None:
        """See :meth:`ActionPlugin.wait_landed`."""
        return await self.action.wait_landed(timeout)

    @property
    def target(self) -> tuple[np.ndarray, float, np.ndarray | None] | None:
        """See :attr:`SetpointPlugin.target`."""
        return self.setpoints.target

    def keep_control_available(self, on: bool) -> None:
        """See :meth:`SetpointPlugin.keep_control_available`."""
        return self.setpoints.keep_control_available(on)

    def set_position_target(self, pos_ned: Sequence[float], yaw: float,
                            vel_ned: Sequence[float] | None = None) -> None:
        """See :meth:`SetpointPlugin.set_position_target`."""
        return self.setpoints.set_position_target(pos_ned, yaw, vel_ned)

    async def goto_local_ned(self, pos_ned: Sequence[float], yaw: float, *,
                             tolerance_m: float = 0.2, speed_tolerance: float = 0.3,
                             timeout: float = 60.0) -> None:
        """See :meth:`SetpointPlugin.goto_local_ned`."""
        return await self.setpoints.goto_local_ned(pos_ned, yaw, tolerance_m=tolerance_m,
                                                   speed_tolerance=speed_tolerance,
                                                   timeout=timeout)

    def hold(self) -> None:
        """See :meth:`SetpointPlugin.hold`."""
        return self.setpoints.hold()

    async def get_param(self, name: str, timeout: float = 1.0, retries: int = 2) -> float:
        """See :meth:`ParamPlugin.get_param`."""
        return await self.params.get_param(name, timeout, retries)

    async def set_param(self, name: str, value: float, timeout: float = 1.0,
                        retries: int = 2) -> float:
        """See :meth:`ParamPlugin.set_param`."""
        return await self.params.set_param(name, value, timeout, retries)
