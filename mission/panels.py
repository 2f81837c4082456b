"""Panel frames and cleaning strokes (paper section IV-A4, eqs 15-19, Fig. 10).

Frames (all SI; the rotations between them are written once, in :mod:`mission.frames`, and
``panel_axes_ned`` / ``yaw_over_panel`` are re-exported from there):

- F_S, the panel frame (Fig. 10): origin at the panel's bottom-left corner, X_S along the bottom
  edge (the width W_S), Y_S horizontal and up-slope, Z_S up. A point on the panel surface at
  distance ``u`` up the slope from the bottom edge and ``x`` along it is
  (x, u cos α_S, u sin α_S) in F_S.
- mission-local NED (:mod:`mission.geodesy`). With the panel facing compass bearing A (the file's
  ``azimuth_deg``, the down-slope direction), X_S points at bearing A − 90°, Y_S at A − 180°.
  The paper's ψ_S (angle of X_S counter-clockwise from east in an east-north-up F_E, eq 16) is
  π − A, and the heading over the panel ψ = ψ_S + π/2 (Fig. 10) is, as a NED yaw (clockwise from
  north), A − π: the hexacopter faces up the slope, its arm reaching forward and down.
- F_B / F_M: the hexacopter body and manipulator frames, x forward, z down. The arm plane is the
  vertical plane through Y_S at the stroke's x_S (constraint (a) of (19): y^M = 0).

The typos of (16)/(18) (MODEL-NOTES 13) are fixed here once: the translation of T_M^E is
p_B^E + R p_M^B, so the brush in F_M is (its body-frame position) − p_B^M with p_B^M the
hexacopter centre in F_M (``mission.cog.hexacopter_centre``); the approach vector a_S is the
*downward* panel normal (0, −s_α, c_α)·(−1), the negative of (18)'s third column; and with (5)'s
convention (angles from +x towards +z, z down) the brush along the slope has ψ_n = −α_S, not α_S.
``tests/mission/test_mission_panels.py`` checks that the brush lies on the panel along every stroke.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from mission.frames import panel_axes_ned, yaw_over_panel

__all__ = [
    "brush_on_panel_error",
    "brush_orientation_S",
    "hover_offsets_from_brush",
    "panel_axes_ned",
    "panel_surface_ned",
    "panel_to_ned",
    "stroke_count",
    "stroke_u",
    "stroke_x",
    "target_psi_n",
    "yaw_over_panel",
]


def stroke_count(width_m: float, brush_width_m: float, min_overlap_m: float = 0.0) -> int:
    """n of (17) for a W_S = ``width_m`` panel and a W_b = ``brush_width_m`` brush, m.

    With ``min_overlap_m`` = 0 this is (17)'s n, the smallest n with n·W_b ≥ W_S
    (W_S/W_b = n − 1 + (W_b − W_e)/W_b). With an overlap o > 0 that covers the position
    uncertainty of the hover point (:func:`stroke_x`), the strokes sweep the widened strip
    W_S + o (the outer strokes overhang each edge by o/2) and every pair of neighbours overlaps
    by at least o: the smallest n with n·W_b − (W_S + o) ≥ (n − 1)·o, i.e. n ≥ W_S/(W_b − o).
    """
    if brush_width_m <= 0 or width_m <= 0:
        raise ValueError("widths must be positive")
    if not 0.0 <= min_overlap_m < brush_width_m:
        raise ValueError(f"min_overlap_m must be in [0, W_b = {brush_width_m:g}) m, got "
                         f"{min_overlap_m!r}")
    return max(1, math.ceil(width_m / (brush_width_m - min_overlap_m) - 1e-9))


def stroke_x(width_m: float, brush_width_m: float, min_overlap_m: float = 0.0) -> np.ndarray:
    """x_i of (17), m in F_S: x_i = W_b/2 + (i − 1)(W_b − W_e/(n − 1)), i = 1..n.

    The overlap W_e = n W_b − W_S is spread evenly over the n − 1 gaps, so the first stroke's
    brush edge is on x = 0 and the last one's on x = W_S. ``min_overlap_m`` = o > 0 (the
    hover-position uncertainty, ``cleaning.min_overlap_m``) applies (17) to the strip
    [−o/2, W_S + o/2]: neighbours overlap by at least o and the outer brush edges overhang the
    panel by o/2, so a cross-track hover error up to o/2 leaves no stripe between strokes nor
    along the panel's side edges. o = 0 is the paper's (17) exactly.
    """
    n = stroke_count(width_m, brush_width_m, min_overlap_m)
    if n == 1:
        return np.array([width_m / 2])
    w = width_m + min_overlap_m
    w_e = n * brush_width_m - w
    return (brush_width_m / 2 - min_overlap_m / 2
            + np.arange(n) * (brush_width_m - w_e / (n - 1)))


def stroke_u(length_m: float, d_n: float, s: np.ndarray, up: bool = True) -> np.ndarray:
    """Distance up the slope of the brush point along a stroke, m (eq 17 before the cos α_S).

    Odd strokes (``up``): u = d_n/2 + (L_S − d_n) s; even: u = d_n/2 s + (L_S − d_n/2)(1 − s).
    (17)'s y_i(s) is u cos α_S and z_i(s) = tan α_S y_i(s) = u sin α_S.
    """
    s = np.asarray(s, float)
    if up:
        return d_n / 2 + (length_m - d_n) * s
    return d_n / 2 * s + (length_m - d_n / 2) * (1 - s)


def brush_orientation_S(tilt_rad: float) -> np.ndarray:
    """(R_i)_n^S of (18), corrected (MODEL-NOTES 13): columns (n, s, a) of the brush frame in F_S.

    n = (0, c_α, s_α): the brush axis along the slope (up); a = (0, s_α, −c_α): the approach
    vector, the *downward* panel normal (the negative of (18)'s printed third column);
    s = a × n = (−1, 0, 0) keeps the frame right-handed.
    """
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    n = np.array([0.0, c, s])
    a = np.array([0.0, s, -c])
    return np.stack([n, np.cross(a, n), a], axis=1)


def target_psi_n(tilt_rad: ArrayLike) -> np.ndarray:
    """The brush angle ψ_n in F_M that lays the brush along the slope: −α_S, rad (MODEL-NOTES 13).

    F_M has z down and angles from +x towards +z, so the up-slope direction (c_α, −s_α) has angle
    −α_S; the paper's ψ_n = α_S is its z-up reading.
    """
    return -np.asarray(tilt_rad, float)


def panel_to_ned(corner_ned_m: ArrayLike, azimuth_rad: ArrayLike, p_S: ArrayLike) -> np.ndarray:
    """Points of F_S (..., 3) (x_S, y_S, z_S) m to mission NED (..., 3): T_S^E of (16)."""
    R = panel_axes_ned(azimuth_rad)
    return np.asarray(corner_ned_m, float) + np.einsum("...i,...ij->...j",
                                                       np.asarray(p_S, float), R)


def panel_surface_ned(corner_ned_m: ArrayLike, azimuth_rad: ArrayLike, tilt_rad: ArrayLike,
                      x_m: ArrayLike, u_m: ArrayLike) -> np.ndarray:
    """The panel-surface point ``x`` along the bottom edge and ``u`` up the slope, NED (..., 3)."""
    u = np.asarray(u_m, float)
    x = np.broadcast_to(np.asarray(x_m, float), u.shape)
    p_S = np.stack([x, u * math.cos(tilt_rad) if np.ndim(tilt_rad) == 0
                    else u * np.cos(tilt_rad), u * np.sin(tilt_rad)], axis=-1)
    return panel_to_ned(corner_ned_m, azimuth_rad, p_S)


def hover_offsets_from_brush(p_brush_M: ArrayLike, u_m: ArrayLike, tilt_rad: ArrayLike,
                             hexacopter_centre_M: ArrayLike) -> np.ndarray:
    """Δp = (Δp_y, Δp_z) of (19) in F_S that puts the brush point p_n^M (..., 2) on the slope at u.

    ``p_brush_M`` (x, z) in F_M (z down), ``hexacopter_centre_M`` p_B^M (2,) the hexacopter centre
    in F_M. The brush in F_B is p^M − p_B^M (MODEL-NOTES 13); the drone at (Δp_y, Δp_z) in the
    vertical plane of the stroke (Y_S horizontal, Z_S up) puts the brush at
    (Δp_y + x^B, Δp_z − z^B) = (u c_α, u s_α), so Δp_y = u c_α − x^B and Δp_z = u s_α + z^B.
    This is (19) solved for Δp, with F_S-aligned offsets (the paper's sec/tan ψ_S terms are the
    same offsets expressed in F_E axes, and Δp_x = x_i in F_S).
    """
    pB = np.asarray(p_brush_M, float) - np.asarray(hexacopter_centre_M, float)
    u = np.asarray(u_m, float)
    t = np.asarray(tilt_rad, float)
    return np.stack([u * np.cos(t) - pB[..., 0], u * np.sin(t) + pB[..., 1]], axis=-1)


def brush_on_panel_error(hover_S: ArrayLike, p_brush_M: ArrayLike, tilt_rad: ArrayLike,
                         hexacopter_centre_M: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of the brush point from the panel plane, m, and its slope coordinate u, m.

    ``hover_S`` (..., 2): the drone's (y_S, z_S) in the stroke plane; ``p_brush_M`` (..., 2) the
    brush point in F_M. Inverse of :func:`hover_offsets_from_brush`, used by the tests (the
    brush must lie on the surface along every stroke) and by the simulator's contact model.
    """
    pB = np.asarray(p_brush_M, float) - np.asarray(hexacopter_centre_M, float)
    h = np.asarray(hover_S, float)
    y = h[..., 0] + pB[..., 0]
    z = h[..., 1] - pB[..., 1]
    c, s = np.cos(tilt_rad), np.sin(tilt_rad)
    return z * c - y * s, y * c + z * s
