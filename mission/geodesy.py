"""Geodetic conversions about the mission origin (pymap3d, WGS-84).

Frames:

- *mission-local NED*: north, east, down metres about the mission file's ``origin``
  (``Mission.origin``); every position the planner produces is in this frame.
- *autopilot-local NED*: the autopilot's own local frame, whose origin is its
  ``GPS_GLOBAL_ORIGIN`` (ArduCopter: EKF origin) or, failing that, its ``HOME_POSITION``.
  DESIGN.md: the mission origin is **not** the autopilot's origin. Set-points sent as
  ``SET_POSITION_TARGET_LOCAL_NED`` must be re-expressed with
  :func:`mission_ned_to_autopilot_ned` (or flown as global set-points from
  :func:`ned_to_geodetic`).

Altitudes are used as given (AMSL in the mission file, AMSL in MAVLink's GLOBAL_ORIGIN); pymap3d
treats them as ellipsoidal heights. The geoid offset between the two is a constant over a site
(changes by centimetres over kilometres), so it cancels in every local difference as long as the
mission and the autopilot origin use the same datum, which MAVLink's AMSL fields do.

All functions are vectorised: inputs broadcast, the last axis of a point array has size 3.
"""

from __future__ import annotations

import numpy as np
import pymap3d
from numpy.typing import ArrayLike

__all__ = [
    "Geodetic",
    "enu_to_geodetic",
    "enu_to_ned",
    "geodetic_to_enu",
    "geodetic_to_ned",
    "mission_ned_to_autopilot_ned",
    "ned_to_enu",
    "ned_to_geodetic",
]

Geodetic = tuple[float, float, float]
"""(latitude deg, longitude deg, altitude m)."""


def geodetic_to_ned(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike,
                    origin: Geodetic) -> np.ndarray:
    """Geodetic (deg, deg, m) to NED metres about ``origin``; returns (..., 3) = (n, e, d)."""
    n, e, d = pymap3d.geodetic2ned(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                   np.asarray(alt_m, float), *origin)
    return np.stack(np.broadcast_arrays(n, e, d), axis=-1).astype(float)


def ned_to_geodetic(ned_m: ArrayLike,
                    origin: Geodetic) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """NED metres (..., 3) about ``origin`` to (lat deg, lon deg, alt m), each of shape (...)."""
    p = np.asarray(ned_m, float)
    lat, lon, alt = pymap3d.ned2geodetic(p[..., 0], p[..., 1], p[..., 2], *origin)
    return np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)


def geodetic_to_enu(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike,
                    origin: Geodetic) -> np.ndarray:
    """Geodetic (deg, deg, m) to ENU metres about ``origin``; returns (..., 3) = (e, n, u)."""
    return ned_to_enu(geodetic_to_ned(lat_deg, lon_deg, alt_m, origin))


def enu_to_geodetic(enu_m: ArrayLike,
                    origin: Geodetic) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ENU metres (..., 3) about ``origin`` to (lat deg, lon deg, alt m), each of shape (...)."""
    return ned_to_geodetic(enu_to_ned(enu_m), origin)


def ned_to_enu(ned_m: ArrayLike) -> np.ndarray:
    """(n, e, d) -> (e, n, u), last axis, m (the swap is its own inverse: also ENU -> NED)."""
    p = np.asarray(ned_m, float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


enu_to_ned = ned_to_enu
"""(e, n, u) -> (n, e, d), last axis, m: the same swap as :func:`ned_to_enu`."""


def mission_ned_to_autopilot_ned(ned_m: ArrayLike, mission_origin: Geodetic,
                                 autopilot_origin: Geodetic) -> np.ndarray:
    """Re-express mission-local NED points (..., 3) in the autopilot's local NED frame, m.

    ``autopilot_origin`` is the (lat deg, lon deg, alt m AMSL) the autopilot reports in
    GPS_GLOBAL_ORIGIN (latitude/longitude in degE7 and altitude in mm there: convert first) or
    HOME_POSITION. The conversion goes through geodetic coordinates, so it is exact for any
    distance between the two origins (the two tangent planes are not parallel; a plain offset
    would tilt the frame by ~1.6e-4 rad per km between origins).
    """
    lat, lon, alt = ned_to_geodetic(ned_m, mission_origin)
    return geodetic_to_ned(lat, lon, alt, autopilot_origin)
