"""What every facade plugin shares: the :class:`~companion.vehicle.Autopilot` it belongs to
(its link, flavour, telemetry cache and mode state, as MAVSDK plugins share one System), waits
on the loop clock and operator notices."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

from companion.link import mavlink2

if TYPE_CHECKING:   # the Autopilot imports the plugins: the type only
    from companion.vehicle.core import Autopilot

__all__ = ["Plugin"]

log = logging.getLogger("companion.vehicle")


class Plugin:
    """One concern of the facade over the shared :class:`Autopilot` state ``ap``."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap

    async def _wait_for(self, pred: Callable[[], bool], timeout: float,
                        abort: Callable[[], bool] | None = None, poll_s: float = 0.02) -> bool:
        """Poll ``pred`` on the loop clock until true (True) or timeout / ``abort`` (False)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            if pred():
                return True
            if abort is not None and abort():
                return False
            remaining = deadline - loop.time()
            if remaining <= 0:
                return False
            await asyncio.sleep(min(poll_s, remaining))

    def _say(self, text: str, severity: int) -> None:
        log.warning(text) if severity <= mavlink2.MAV_SEVERITY_WARNING else log.info(text)
        if self.ap._notify is not None:
            try:
                self.ap._notify(text, severity)
            except Exception:
                self.ap.link.stats.handler_errors += 1
