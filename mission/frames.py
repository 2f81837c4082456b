"""Frames and rotations of the aerial manipulator, written once (pure numpy).

Frames (all SI: m, rad):

- NED: the autopilot's local frame (x north, y east, z down) about the EKF origin, and the
  mission-local NED of :mod:`mission.geodesy` (same axes, the mission origin). ENU: east, north,
  up (the BNO055's earth frame, the paper's F_E of eq 16).
- F_B, the body frame FRD: x forward, y right, z down. Attitude = ZYX (aerospace) Euler angles
  (roll φ, pitch θ, yaw ψ): R_B^E = Rz(ψ) Ry(θ) Rx(φ) maps F_B vectors into NED
  (v_NED = R v_B). Yaw is clockwise from north seen from above; pitch nose-up positive.
- F_M, the manipulator frame (paper section II-A, Fig. 2): the axes of F_B (the identity
  rotation T_M^B), origin at the slider's zero; the hexacopter centre is at p_B^M
  (:func:`mission.cog.hexacopter_centre`), so p^M = p^B + p_B^M (MODEL-NOTES 13). The planar arm
  works in its x-z plane; angles there run from +x towards +z (eq 5), z down.
- F_S, the panel frame (Fig. 10, eq 16): origin at the panel's bottom-left corner, X_S along the
  bottom edge, Y_S horizontal and up-slope, Z_S up. A panel facing compass bearing A (down-slope,
  clockwise from north) has X_S at bearing A − π/2 and Y_S at A − π; the surface of slope α_S
  is spanned by X_S and the up-slope unit vector c_α Y_S + s_α Z_S, with the outward
  (upward) normal −s_α Y_S + c_α Z_S. The vehicle over the panel faces up the slope: NED yaw
  ψ = A − π (the paper's ψ = ψ_S + π/2 with ψ_S = π − A, eq 16).

Quaternions are (w, x, y, z), MAVLink's order (ATTITUDE_TARGET.q, the BNO055's), and rotate a
vector of the body (or sensor) frame into the earth frame: v_earth = R(q) v.

Every function takes scalars or arrays (broadcasting over leading axes) unless it says not.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from mission.errors import PanelsweepError

__all__ = [
    "ENU_TO_NED",
    "FramesError",
    "body_to_ned",
    "body_xy_to_ned",
    "cross_track",
    "euler_from_matrix",
    "euler_to_quaternion",
    "heading_vector",
    "panel_axes_ned",
    "panel_inward_normal",
    "panel_surface_axes_ned",
    "quaternion_to_euler",
    "quaternion_to_matrix",
    "rot_x",
    "rot_y",
    "rot_z",
    "wrap_pi",
    "yaw_over_panel",
]

#: ENU -> NED: north = y_ENU, east = x_ENU, down = −z_ENU (its own inverse)
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


class FramesError(PanelsweepError, ValueError):
    """A rotation input that is no rotation (a zero or non-finite quaternion)."""


def _stack3x3(rows: list[list[np.ndarray]]) -> np.ndarray:
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rot_x(angle: ArrayLike) -> np.ndarray:
    """Rx(angle) (..., 3, 3): rotation by ``angle`` (rad) about +x, right-handed."""
    a = np.asarray(angle, float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return _stack3x3([[o, z, z], [z, c, -s], [z, s, c]])


def rot_y(angle: ArrayLike) -> np.ndarray:
    """Ry(angle) (..., 3, 3): rotation by ``angle`` (rad) about +y, right-handed."""
    a = np.asarray(angle, float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return _stack3x3([[c, z, s], [z, o, z], [-s, z, c]])


def rot_z(angle: ArrayLike) -> np.ndarray:
    """Rz(angle) (..., 3, 3): rotation by ``angle`` (rad) about +z, right-handed."""
    a = np.asarray(angle, float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return _stack3x3([[c, -s, z], [s, c, z], [z, z, o]])


def body_to_ned(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """R_B^E (..., 3, 3) = Rz(yaw) Ry(pitch) Rx(roll): F_B (FRD) vectors into NED; angles rad
    (ZYX Euler, the attitude of ATTITUDE and of the paper's T_B^E in eq 16)."""
    r, p, y = np.broadcast_arrays(*(np.asarray(a, float) for a in (roll, pitch, yaw)))
    cr, sr = np.cos(r), np.sin(r)
    cp, sp = np.cos(p), np.sin(p)
    cy, sy = np.cos(y), np.sin(y)
    return _stack3x3([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                      [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                      [-sp, cp * sr, cp * cr]])


def euler_from_matrix(R: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(roll, pitch, yaw) rad of a body-to-NED rotation R (..., 3, 3), the inverse of
    :func:`body_to_ned` (pitch in [−π/2, π/2], roll and yaw in (−π, π])."""
    R = np.asarray(R, float)
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return roll, pitch, yaw


def quaternion_to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of unit quaternion(s) ``q`` (..., 4) (w, x, y, z):
    v_earth = R v_body. Not normalised here (see :func:`quaternion_to_euler`)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def euler_to_quaternion(roll: float, pitch: float, yaw: float
                        ) -> tuple[float, float, float, float]:
    """ZYX Euler angles (rad, body FRD in NED) -> unit quaternion (w, x, y, z) of the same
    rotation as :func:`body_to_ned` (scalars)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Quaternion (w, x, y, z; body FRD to NED) -> ZYX Euler (roll, pitch, yaw; rad), scalars.
    Divided by its norm here; raises :class:`FramesError` for a zero or non-finite one."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0 or not math.isfinite(n):
        raise FramesError(f"not a rotation quaternion: {(w, x, y, z)!r}")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(max(2 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def heading_vector(yaw: ArrayLike) -> np.ndarray:
    """Horizontal unit vector (..., 3) in NED along heading ``yaw`` (rad): F_B's x axis of a
    level vehicle, R_B^E e_x with roll = pitch = 0."""
    y = np.asarray(yaw, float)
    return np.stack([np.cos(y), np.sin(y), np.zeros_like(y)], axis=-1)


def body_xy_to_ned(v_xy: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """A horizontal body vector (..., 2) (forward, right) as (north, east) (..., 2) at heading
    ``yaw`` (rad): the horizontal block of Rz(yaw) (MAV_FRAME_BODY_NED set-points)."""
    v = np.asarray(v_xy, float)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def cross_track(err_ned: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """Component (m) of a NED vector ``err_ned`` (..., 3) along the body's y axis (right) at
    heading ``yaw`` (rad), horizontal: across the arm's x-z plane."""
    e = np.asarray(err_ned, float)
    return -np.sin(yaw) * e[..., 0] + np.cos(yaw) * e[..., 1]


def wrap_pi(angle: ArrayLike) -> np.ndarray:
    """``angle`` (rad) wrapped into (−π, π]."""
    return math.pi - np.mod(math.pi - np.asarray(angle, float), 2 * math.pi)


def panel_axes_ned(azimuth_rad: ArrayLike) -> np.ndarray:
    """Unit vectors of F_S in NED, shape (..., 3, 3): rows X_S, Y_S, Z_S (eq 16's T_S^E
    rotation, written for a NED earth frame).

    ``azimuth_rad``: compass bearing the panel faces (down-slope, clockwise from north). X_S
    (bottom edge, left to right seen from the front) is at bearing A − π/2, Y_S (horizontal,
    up-slope) at A − π, Z_S up.
    """
    a = np.asarray(azimuth_rad, float)
    sa, ca = np.sin(a), np.cos(a)
    z = np.zeros_like(a)
    x_s = np.stack([sa, -ca, z], axis=-1)
    y_s = np.stack([-ca, -sa, z], axis=-1)
    z_s = np.stack([z, z, z - 1.0], axis=-1)
    return np.stack([x_s, y_s, z_s], axis=-2)


def panel_surface_axes_ned(azimuth_rad: ArrayLike, tilt_rad: ArrayLike) -> np.ndarray:
    """The panel surface's axes in NED (..., 3, 3): rows X_S (along the bottom edge), the
    up-slope unit vector c_α Y_S + s_α Z_S, and the outward (upward) surface normal
    −s_α Y_S + c_α Z_S, for bearing ``azimuth_rad`` and slope α_S = ``tilt_rad`` (rad).

    The rows are orthonormal and right-handed; a point x along the bottom edge, u up the slope
    and h above the surface is corner + x·row0 + u·row1 + h·row2.
    """
    ax = panel_axes_ned(azimuth_rad)
    t = np.asarray(tilt_rad, float)[..., None]
    ca, sa = np.cos(t), np.sin(t)
    x_s, y_s, z_s = ax[..., 0, :], ax[..., 1, :], ax[..., 2, :]
    x_s = np.broadcast_to(x_s, np.broadcast_shapes(x_s.shape, t.shape))
    return np.stack([x_s, ca * y_s + sa * z_s, -sa * y_s + ca * z_s], axis=-2)


def panel_inward_normal(yaw: ArrayLike, tilt_rad: ArrayLike) -> np.ndarray:
    """Unit vector (..., 3) in NED pointing *into* a panel of slope ``tilt_rad`` that a vehicle
    with heading ``yaw`` (rad) faces up-slope (yaw = A − π): the negative of the outward normal
    of :func:`panel_surface_axes_ned` at A = yaw + π, i.e. (cos ψ sin α, sin ψ sin α, cos α)."""
    y, t = np.broadcast_arrays(np.asarray(yaw, float), np.asarray(tilt_rad, float))
    st = np.sin(t)
    return np.stack([np.cos(y) * st, np.sin(y) * st, np.cos(t)], axis=-1)


def yaw_over_panel(azimuth_rad: ArrayLike) -> np.ndarray:
    """Vehicle yaw over a panel facing bearing ``azimuth_rad``, NED (clockwise from north), rad
    in (−π, π]: ψ = ψ_S + π/2 (Fig. 10) with ψ_S = π − A in ENU, i.e. facing up the slope, A − π.
    """
    return wrap_pi(np.asarray(azimuth_rad, float) - math.pi)
