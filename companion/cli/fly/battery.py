"""Between sorties: the battery swap on the ground and the autopilot's reboot after it."""

from __future__ import annotations

from typing import Any

__all__ = ["reboot_autopilot"]


async def _swap_battery(ap: Any, ground: Any, fit_pack: Any, *,
                        disarm_timeout_s: float = 30.0) -> bool:
    """Between sorties: wait until the vehicle is disarmed (it has landed), ``fit_pack()`` (the
    fresh pack; raises RuntimeError when refused), reboot the autopilot and wait until it is
    back and ready. False (with a STATUSTEXT) when the swap could not be done."""
    import asyncio
    import logging

    log = logging.getLogger(__name__)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + disarm_timeout_s
    while ap.armed and loop.time() < deadline:
        await asyncio.sleep(0.25)
    try:
        if ap.armed:
            raise RuntimeError(f"still armed {disarm_timeout_s:.0f} s after the landing")
        fit_pack()
    except RuntimeError as exc:
        log.warning("battery swap: %s", exc)
        ground.statustext(f"PS battery swap refused: {exc}"[:50], 4)
        return False
    await reboot_autopilot(ap)
    ground.statustext("PS battery swapped, autopilot ready", 6)
    return True


async def reboot_autopilot(ap: Any, *, boot_timeout_s: float = 30.0,
                           ready_timeout_s: float = 120.0) -> float:
    """Reboot the autopilot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, param1 = 1) and wait until the
    new boot is ready to fly; returns the loop time (s) of its first heartbeat.

    A reboot forgets everything in RAM, so the companion cannot trust what it knew: it waits
    for the heartbeat to stop (the ACK comes before the reboot) and to come back, asks for
    its message intervals again (a rebooted autopilot streams nothing it was not asked for),
    and waits for telemetry newer than the boot: battery, GPS, home (set again once the EKF
    has a position) and, on ArduCopter, the EKF's absolute position (EKF_STATUS_REPORT), PX4 a
    global position. ``ap``: a :class:`companion.vehicle.Autopilot`. Raises PanelsweepError
    when the autopilot refuses, does not go down, or is not back and ready in time.
    """
    import asyncio

    from pymavlink.dialects.v20 import ardupilotmega as mav

    from companion.link import CommandError
    from mission.errors import PanelsweepError

    loop = asyncio.get_running_loop()
    try:
        await ap.link.command_long(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, [1, 0, 0, 0, 0, 0, 0],
                                   timeout=1.0, retries=2)
    except CommandError as exc:
        raise PanelsweepError(f"autopilot reboot refused: {exc}") from None
    # down: no heartbeat for two periods; then back: a heartbeat after that
    deadline = loop.time() + boot_timeout_s
    while ap.heartbeat_t is not None and loop.time() - ap.heartbeat_t < 2.5:
        if loop.time() > deadline:
            raise PanelsweepError("autopilot reboot: it acknowledged but never went down "
                                  f"(heartbeat for {boot_timeout_s:.0f} s)")
        await asyncio.sleep(0.1)
    t_down = loop.time()
    while ap.heartbeat_t is None or ap.heartbeat_t <= t_down:
        if loop.time() > deadline:
            raise PanelsweepError(f"autopilot reboot: no heartbeat {boot_timeout_s:.0f} s "
                                  "after the reboot command")
        await asyncio.sleep(0.1)
    t_boot = float(ap.heartbeat_t)
    await ap.request_message_intervals()
    names = ["battery", "gps", "home"] + (["ekf"] if str(ap.flavor) == "arducopter"
                                          else ["global_position"])

    def stale() -> list[str]:
        tm = ap.telemetry
        out = [n for n in names if getattr(tm, n) is None or getattr(tm, n).t < t_boot]
        if "ekf" not in out and "ekf" in names and not tm.ekf.pos_horiz_abs:
            out.append("ekf")
        return out

    deadline = loop.time() + ready_timeout_s
    next_ask = loop.time()
    while missing := stale():
        if loop.time() > deadline:
            raise PanelsweepError(f"autopilot reboot: not ready {ready_timeout_s:.0f} s after "
                                  f"the boot (waiting for {', '.join(missing)})")
        if "home" in missing and loop.time() >= next_ask:
            next_ask = loop.time() + 2.0   # home is sent once set; ask too, it may be lost
            try:
                await ap.link.command_long(mav.MAV_CMD_REQUEST_MESSAGE,
                                           [mav.MAVLINK_MSG_ID_HOME_POSITION], timeout=1.0,
                                           retries=0)
            except CommandError:
                pass
        await asyncio.sleep(0.25)
    return t_boot
