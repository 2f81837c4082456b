"""QGroundControl ``.plan`` file of a plan's route, for review in QGC before flying.

Format: QGC's Plan file (JSON, ``fileType`` "Plan", ``version`` 1; mission ``version`` 2), see
https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html. Every route point
becomes a ``SimpleItem`` MAV_CMD_NAV_WAYPOINT (16) in MAV_FRAME_GLOBAL_RELATIVE_ALT (3), altitudes
relative to the planned home position, which is the mission origin: the transit point above each
panel, then the hover point of every stroke (hold time = the stroke's duration, yaw = the heading
over the panel, ψ = ψ_S + π/2), then the climb-out point, and home at the transit altitude.
The file is for review only: the companion flies the plan itself (GUIDED/OFFBOARD), not as an
AUTO mission.
"""

from __future__ import annotations

import json
import math
from typing import Any

from mission.plan_io import Plan

__all__ = ["MAV_CMD_NAV_WAYPOINT", "MAV_FRAME_GLOBAL_RELATIVE_ALT", "plan_to_qgc", "write_qgc"]

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
_FIRMWARE = {"arducopter": 3, "px4": 12}   # MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4
_MAV_TYPE_HEXAROTOR = 13


def _item(seq: int, lat: float, lon: float, rel_alt: float, hold_s: float = 0.0,
          yaw_rad: float | None = None) -> dict[str, Any]:
    yaw = None if yaw_rad is None else round(math.degrees(yaw_rad) % 360.0, 3)
    return {"AMSLAltAboveTerrain": None, "Altitude": rel_alt, "AltitudeMode": 1,
            "autoContinue": True, "command": MAV_CMD_NAV_WAYPOINT, "doJumpId": seq,
            "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [round(hold_s, 2), 0.1, 0, yaw, lat, lon, rel_alt], "type": "SimpleItem"}


def plan_to_qgc(plan: Plan, firmware: str = "arducopter") -> dict[str, Any]:
    """The QGC Plan document (dict) of ``plan``'s route; ``firmware`` 'arducopter' or 'px4'."""
    if firmware not in _FIRMWARE:
        raise ValueError(f"firmware must be one of {sorted(_FIRMWARE)}, got {firmware!r}")
    home_alt = plan.origin[2]
    items: list[dict[str, Any]] = []

    def add(lla, hold=0.0, yaw=None):
        items.append(_item(len(items) + 1, float(lla[0]), float(lla[1]),
                           round(float(lla[2]) - home_alt, 3), hold, yaw))

    by_id = {p.id: p for p in plan.panels}
    for w in plan.waypoints:
        if w.kind == "hover":
            for s in by_id[w.panel_id].strokes:
                add(s.hover_lla, s.duration_s, w.yaw_rad)
        else:
            add(w.lla, 0.0, w.yaw_rad)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "panelsweep",
        "mission": {"cruiseSpeed": float(plan.settings.get("transit_speed_m_s", 2.0)),
                    "firmwareType": _FIRMWARE[firmware], "globalPlanAltitudeMode": 1,
                    "hoverSpeed": float(plan.settings.get("transit_speed_m_s", 2.0)),
                    "items": items,
                    "plannedHomePosition": [plan.origin[0], plan.origin[1], plan.origin[2]],
                    "vehicleType": _MAV_TYPE_HEXAROTOR, "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc(plan: Plan, path: str, firmware: str = "arducopter") -> None:
    """Write ``plan``'s QGC ``.plan`` file to ``path``."""
    with open(path, "w", encoding="utf-8") as f:
        json.dump(plan_to_qgc(plan, firmware), f, indent=2)
