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

Altitudes are AMSL once resolved: a mission file's ``altitude_ref`` is ``amsl`` (used as given)
or ``home`` (heights above the autopilot's home, made AMSL by :func:`origin_amsl` with
HOME_POSITION's altitude, which is AMSL in mm); MAVLink's GPS_GLOBAL_ORIGIN and HOME_POSITION
altitudes are AMSL (common.xml: "Altitude (MSL)"). pymap3d treats them as ellipsoidal heights.
The geoid offset between the two is a constant over a site (changes by centimetres over
kilometres), so it cancels in every local difference as long as the
mission and the autopilot origin use the same datum, which MAVLink's AMSL fields do.

All functions are vectorised: inputs broadcast, the last axis of a point array has size 3.
"""

from __future__ import annotations

import math
from functools import lru_cache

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
    "ned_to_geodetic_point",
    "origin_amsl",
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


_WGS84_A = 6378137.0
_WGS84_B = 6356752.31424518
"""WGS84 semi-axes (m), pymap3d's ``Ellipsoid.from_name("wgs84")``."""


@lru_cache(maxsize=16)
def _origin_ecef(origin: Geodetic) -> tuple[float, ...]:
    """ECEF (m) of ``origin`` and the sines/cosines of its latitude and longitude."""
    lat, lon = math.radians(origin[0]), math.radians(origin[1])
    a, b = _WGS84_A, _WGS84_B
    cl, sl, co, so = math.cos(lat), math.sin(lat), math.cos(lon), math.sin(lon)
    N = a * a / math.hypot(a * cl, b * sl)
    h0 = origin[2]
    return ((N + h0) * cl * co, (N + h0) * cl * so, (N * (b / a) ** 2 + h0) * sl, sl, cl, so, co)


def ned_to_geodetic_point(n: float, e: float, d: float,
                          origin: Geodetic) -> tuple[float, float, float]:
    """One NED point (m) about ``origin`` to (lat deg, lon deg, alt m) in plain floats: the
    steps of pymap3d's ``ned2geodetic`` (ENU -> ECEF, then You (2000)'s closed form, eqs 4a,
    4b, 13, 4c, 7) for one point, ~100x cheaper than the numpy path (the simulated GPS and
    autopilot convert several times a second). Equal to :func:`ned_to_geodetic` to rounding
    (tests/mission/test_mission_geodesy.py: 1e-12 deg, 1e-6 m). Not for points at the poles or
    the centre of the Earth (pymap3d's special cases are not repeated)."""
    x0, y0, z0, sl, cl, so, co = _origin_ecef((float(origin[0]), float(origin[1]),
                                               float(origin[2])))
    up = -d
    tt = cl * up - sl * n
    z = z0 + (sl * up + cl * n)
    x = x0 + (co * tt - so * e)
    y = y0 + (so * tt + co * e)
    a, b = _WGS84_A, _WGS84_B
    r = math.sqrt(x * x + y * y + z * z)
    E = math.sqrt(a * a - b * b)
    u = math.sqrt(0.5 * (r * r - E * E) + 0.5 * math.hypot(r * r - E * E, 2 * E * z))
    hxy = math.hypot(x, y)
    huE = math.hypot(u, E)
    beta = math.atan(huE / u * z / hxy)
    beta += ((b * u - a * huE + E * E) * math.sin(beta)) / (
        a * huE * 1 / math.cos(beta) - E * E * math.cos(beta))
    lat = math.atan(a / b * math.tan(beta))
    lon = math.atan2(y, x)
    alt = math.hypot(z - b * math.sin(beta), hxy - a * math.cos(beta))
    if x * x / (a * a) + y * y / (a * a) + z * z / (b * b) < 1:
        alt = -alt
    return math.degrees(lat), math.degrees(lon), alt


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


def origin_amsl(origin: Geodetic, altitude_ref: str, home_alt_amsl_m: float | None) -> Geodetic:
    """The mission origin with its altitude in metres AMSL.

    ``altitude_ref`` ``amsl``: ``origin`` as it is. ``home``: the origin's altitude is metres
    above the autopilot's home, whose AMSL altitude ``home_alt_amsl_m`` (HOME_POSITION.altitude
    / 1000) must then be given. Any other datum raises ValueError (the loader refuses
    ``ellipsoid`` before this is reached).
    """
    lat, lon, alt = (float(v) for v in origin)
    if altitude_ref == "amsl":
        return lat, lon, alt
    if altitude_ref == "home":
        if home_alt_amsl_m is None or not np.isfinite(home_alt_amsl_m):
            raise ValueError("altitude_ref home needs the autopilot's home altitude (AMSL)")
        return lat, lon, float(home_alt_amsl_m) + alt
    raise ValueError(f"altitude_ref {altitude_ref!r} cannot be resolved to AMSL")
