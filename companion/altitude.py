"""Altitude sanity before anything flies, and the run-time floor (issue 15).

A real ArduCopter SITL with its home at 584 m AMSL flew rooftop-3 (12 m AMSL) into the ground:
the mission was mapped through GPS_GLOBAL_ORIGIN exactly as designed and the first GUIDED
set-point was 564 m below the EKF origin. Two checks keep that from happening again:

1. :func:`check_altitudes`, once the vehicle is ready and before arming
   (:func:`preflight_altitudes`): the mission's altitudes (resolved to
   AMSL with its ``altitude_ref``: ``amsl`` as given, ``home`` on top of HOME_POSITION's
   altitude) are compared with the autopilot's home. HOME_POSITION.altitude and
   GPS_GLOBAL_ORIGIN.altitude are AMSL in mm (common.xml: "Altitude (MSL). Positive for up.";
   ArduPilot fills them from Location.alt in cm x 10, GCS_Common.cpp send_home_position /
   send_gps_global_origin; PX4 from home_position.alt / vehicle_local_position.ref_alt, both
   AMSL). A panel lower than :data:`MAX_BELOW_HOME_M` below home, or a panel top or the transit
   height more than :data:`MAX_ABOVE_HOME_M` above it, is refused with one line naming both
   altitudes and their datums (:class:`AltitudeRefused`, exit 2; nothing has armed).
2. :class:`SetpointFloor`, the floor those checks establish, in the autopilot's local NED
   frame: the lower of home and the lowest panel point minus the brush's reach, minus
   :data:`FLOOR_MARGIN_M`. The set-point facade (``companion.vehicle.SetpointPlugin.
   _send_setpoint``, the one place SET_POSITION_TARGET_LOCAL_NED leaves the companion) sends
   nothing below it: such a set-point is refused, logged, announced by STATUSTEXT, the vehicle
   holds where it is, and the service stows the arm and aborts the panel.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.errors import PanelsweepError
from mission.geodesy import (
    Geodetic,
    mission_ned_to_autopilot_ned,
    ned_to_geodetic,
    origin_amsl,
)

__all__ = [
    "FLOOR_MARGIN_M",
    "MAX_ABOVE_HOME_M",
    "MAX_BELOW_HOME_M",
    "AltitudeCheck",
    "AltitudeRefused",
    "SetpointFloor",
    "brush_reach_m",
    "check_altitudes",
    "preflight_altitudes",
]

log = logging.getLogger(__name__)

MAX_BELOW_HOME_M = 10.0
"""A panel may lie at most this far below the take-off point, m (chosen: a lower roof or a
carport beside the take-off spot; a mission tens of metres below home is a datum mistake)."""

MAX_ABOVE_HOME_M = 60.0
"""Panel tops and the transit height may lie at most this far above home, m (chosen: a
six-storey roof from the ground, well inside the 120 m ceiling of open-category flight)."""

FLOOR_MARGIN_M = 1.0
"""The run-time floor lies this far below the lowest point the checks allow, m (chosen: the
arm's mount offset under the body plus the EKF's height wander of a few decimetres)."""


class AltitudeRefused(PanelsweepError):
    """The mission's altitudes disagree with the autopilot's home: refused before arming."""


def brush_reach_m(af: Any) -> float:
    """An upper bound of how far the brush reaches from the arm's base, m: the longer proximal
    link, the longer distal link and the brush (Table 2 links, airframe brush.d_n_m)."""
    a = af.arm
    return float(max(a.L1_m, a.L2_m) + max(a.L3_m, a.L4_m) + af.brush.d_n_m)


@dataclass
class SetpointFloor:
    """No position set-point with its NED z (down, m) greater than ``z_ned`` is sent.

    ``on_violation(text)``: called once per refused set-point, after the facade holds (the
    service turns it into a supervisor reaction that stows the arm and aborts the panel).
    ``describe``: where the floor came from, for the log.
    """

    z_ned: float
    describe: str = ""
    on_violation: Callable[[str], Any] | None = None
    refused: list[tuple[float, float, float]] = field(default_factory=list)

    def allows(self, pos_ned: Any) -> bool:
        """True when the set-point ``pos_ned`` (m, NED) is at or above the floor (a NaN z is
        not)."""
        z = float(pos_ned[2])
        return z <= self.z_ned

    def clamp(self, pos_ned: Any) -> np.ndarray:
        """``pos_ned`` raised to the floor if it is below (a hold never sinks)."""
        p = np.array(pos_ned, dtype=float)
        if not p[2] <= self.z_ned:
            p[2] = self.z_ned
        return p

    def refuse(self, plugin: Any, pos_ned: Any) -> None:
        """The facade's reaction to a set-point below the floor (``plugin``: the facade's
        :class:`companion.vehicle.SetpointPlugin`): counted, logged, STATUSTEXT, the vehicle
        told to hold where it is (raised to the floor), then ``on_violation``."""
        p = tuple(float(v) for v in pos_ned)
        self.refused.append(p)
        text = f"PS setpoint z {p[2]:+.1f}m below floor {self.z_ned:+.1f}m: hold"
        log.error("set-point %s refused: below the floor z = %.2f m NED (%s)",
                  [round(v, 2) for v in p], self.z_ned, self.describe)
        plugin._say(text[:50], 2)  # MAV_SEVERITY_CRITICAL
        try:
            plugin._hold_target()
        except Exception:  # no position yet: nothing to hold, nothing is streamed
            plugin.ap._target = None
        if self.on_violation is not None:
            self.on_violation(f"setpoint z {p[2]:+.2f} m below the floor z {self.z_ned:+.2f} m")


@dataclass(frozen=True)
class AltitudeCheck:
    """What :func:`check_altitudes` found (altitudes AMSL, m; ``floor_z_ned``: autopilot-local
    NED down, m)."""

    mission_origin_amsl: Geodetic
    altitude_ref: str
    home_alt_amsl_m: float
    origin_alt_amsl_m: float | None
    lowest_amsl_m: float
    lowest_what: str
    highest_amsl_m: float
    highest_what: str
    floor_z_ned: float

    def summary(self) -> str:
        return (f"mission {self.lowest_amsl_m:.2f}..{self.highest_amsl_m:.2f} m AMSL "
                f"(altitude_ref {self.altitude_ref}), home {self.home_alt_amsl_m:.2f} m AMSL, "
                f"floor z {self.floor_z_ned:+.2f} m NED")


def _points(mission: Any) -> list[tuple[str, np.ndarray]]:
    """Mission-local NED points whose height matters: each panel's lowest and highest point,
    and the transit height above the origin."""
    out = []
    for p in mission.panels:
        c = np.asarray(p.corner_ned_m, dtype=float)
        rise = float(p.length_m) * math.sin(float(p.tilt_rad))
        out.append((f"panel {p.id}'s lowest point", c))
        out.append((f"panel {p.id}'s top", c + np.array([0.0, 0.0, -rise])))
    out.append(("the transit height", np.array([0.0, 0.0, -float(mission.cleaning.transit_alt_m)])))
    return out


def check_altitudes(mission: Any, home: Any, origin: Any = None, *,
                    max_below_home_m: float = MAX_BELOW_HOME_M,
                    max_above_home_m: float = MAX_ABOVE_HOME_M,
                    margin_m: float = FLOOR_MARGIN_M) -> AltitudeCheck:
    """Compare ``mission`` with the autopilot's ``home`` (:class:`companion.vehicle.Home`:
    lat/lon deg, ``alt_amsl_m``, local ``pos_ned``) and ``origin``
    (:class:`companion.vehicle.Origin` or None: the frame the set-points are in; home when
    None). Raises :class:`AltitudeRefused` (one line: both altitudes and their datums) or
    returns the check with the floor."""
    ref = getattr(mission, "altitude_ref", "amsl")
    home_alt = float(home.alt_amsl_m)
    m_origin = origin_amsl(tuple(mission.origin), ref, home_alt)
    datum = f"mission, altitude_ref {ref}"
    if ref == "home":
        datum += f" = {float(mission.origin[2]):+g} m + home {home_alt:.2f} m AMSL"
    where = f"the autopilot's home {home_alt:.2f} m AMSL (HOME_POSITION"
    o_alt = None if origin is None else float(origin.alt_amsl_m)
    where += ")" if o_alt is None else f"; EKF origin {o_alt:.2f} m AMSL, GPS_GLOBAL_ORIGIN)"
    alts = []
    for what, ned in _points(mission):
        alts.append((float(ned_to_geodetic(ned, m_origin)[2]), what))
    lo, lo_what = min(alts)
    hi, hi_what = max(alts)
    if lo < home_alt - max_below_home_m:
        raise AltitudeRefused(
            f"altitude check: {lo_what} at {lo:.2f} m AMSL ({datum}) is {home_alt - lo:.2f} m "
            f"below {where}: more than {max_below_home_m:g} m below home; refused before "
            "arming (check the mission's altitude_ref and origin.alt_m)")
    if hi > home_alt + max_above_home_m:
        raise AltitudeRefused(
            f"altitude check: {hi_what} at {hi:.2f} m AMSL ({datum}) is {hi - home_alt:.2f} m "
            f"above {where}: more than {max_above_home_m:g} m above home; refused before "
            "arming (check the mission's altitude_ref and origin.alt_m)")
    # the floor in the frame the set-points are sent in (origin, else home)
    frame = ((float(origin.lat_deg), float(origin.lon_deg), o_alt) if origin is not None
             else (float(home.lat_deg), float(home.lon_deg), home_alt))
    lowest_local = max(float(mission_ned_to_autopilot_ned(
        np.asarray(p.corner_ned_m, dtype=float), m_origin, frame)[2]) for p in mission.panels)
    # home's height in that frame from the two AMSL altitudes: HOME_POSITION.z is 0 on
    # ArduPilot before 4.7 and NaN on 4.7 without an origin vector (GCS_Common.cpp)
    home_z = (o_alt - home_alt) if o_alt is not None else 0.0
    floor = max(home_z, lowest_local + brush_reach_m(mission.airframe)) + margin_m
    return AltitudeCheck(m_origin, ref, home_alt, o_alt, lo, lo_what, hi, hi_what, floor)


async def preflight_altitudes(ap: Any, vehicle: Any, mission: Any, *, timeout_s: float = 120.0,
                              max_below_home_m: float = MAX_BELOW_HOME_M,
                              max_above_home_m: float = MAX_ABOVE_HOME_M,
                              on_violation: Callable[[str], Any] | None = None
                              ) -> AltitudeCheck:
    """Before arming (the service's ``AutopilotVehicle.wait_ready`` awaits it once the vehicle
    is ready, so it costs the flight no time): wait for HOME_POSITION only if it has not come
    yet (at most ``timeout_s``), run :func:`check_altitudes` in the frame the set-points will
    be in (GPS_GLOBAL_ORIGIN when the autopilot sent one, else home, as the service maps),
    point the service's frame mapping at the resolved AMSL origin (``vehicle.mission_origin``)
    and install the run-time floor on the facade (``ap.floor``). Raises
    :class:`AltitudeRefused` (refused, or no home in time)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    tm = ap.telemetry
    while tm.home is None:
        if loop.time() >= deadline:
            raise AltitudeRefused(f"altitude check: no HOME_POSITION from the autopilot within "
                                  f"{timeout_s:g} s: cannot compare the mission's altitudes "
                                  "with home; refused before arming")
        await asyncio.sleep(0.25)
    chk = check_altitudes(mission, tm.home, tm.origin, max_below_home_m=max_below_home_m,
                          max_above_home_m=max_above_home_m)
    vehicle.mission_origin = chk.mission_origin_amsl
    if on_violation is None:  # the service's: a supervisor reaction that stows, aborts
        on_violation = getattr(vehicle, "on_floor_violation", None)
    ap.floor = SetpointFloor(chk.floor_z_ned, chk.summary(), on_violation)
    log.info("altitude check passed: %s", chk.summary())
    return chk
