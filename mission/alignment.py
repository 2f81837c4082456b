"""Find a panel from range samples before touching it (issue 17): plane, edges, pose, quality.

Pure numpy. The companion scans at the approach (a sweep of the arm and/or steps of the
vehicle); every sample is a ray of the rangefinder, known from the vehicle's pose and the arm's
(:func:`sensor_rays_ned`), and the range it measured (NaN: no reading). From these:

1. :func:`fit_plane`: the panel's plane. A RANSAC over point triples keeps only planes the
   mission's pose allows (tilt and azimuth within the stated uncertainty of the mission's, the
   plane within the stated position uncertainty of the mission's at the panel centre), which
   keeps the ground or a neighbouring roof out; then a total-least-squares refit (SVD) on the
   inliers, trimmed at 3σ. Outward normal n (upwards, n_z < 0 in NED); tilt α_S = acos(−n_z);
   azimuth = the bearing of n's horizontal part (the down-slope direction the panel faces, as
   the mission file's ``azimuth_deg``; undefined on a flat panel, where the mission's is kept).
2. :func:`find_edges`: along each sweep, where the samples pass from the plane to off it (a
   range jump, or no reading) for at least ``min_run`` samples in a row (a lone dropout is not
   an edge). The edge lies between the two rays' intersections with the fitted plane; the
   crossing's direction in the plane says whether it is a side edge (across X_S) or an end
   edge (across the slope).
3. :func:`estimate_panel`: the plane fixes the normal, and with it X_S (horizontal, in the
   plane: the mission format's bottom edge is level) and the up-slope axis; the edges fix the
   corner in the plane (side edges: x, end edges: u, against the mission's width and length).
4. :func:`refusal`: why an estimate is too poor to clean on (residual, points, an edge not
   found, a size that does not match, a pose outside the stated uncertainty), or None.

Frames: mission-local (or autopilot) NED, m; angles rad; the panel frame F_S and the surface
axes of :func:`mission.frames.panel_surface_axes_ned` (rows X_S, up-slope U, outward normal N).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mission.errors import PanelsweepError
from mission.frames import body_to_ned, panel_surface_axes_ned, wrap_pi

__all__ = [
    "AlignmentError",
    "Beam",
    "EdgeHit",
    "FitLimits",
    "PanelEstimate",
    "PlaneFit",
    "PriorPose",
    "bloom",
    "estimate_panel",
    "find_edges",
    "fine_samples",
    "fit_plane",
    "panel_runs",
    "plane_errors",
    "pose_errors",
    "refusal",
    "scan_duration_s",
    "scan_pattern",
    "sensor_rays_ned",
    "sweep_extent",
    "sweep_positions",
]

FLAT_TILT_RAD = math.radians(1.0)
"""Below this slope the normal gives no usable azimuth: the mission's is kept."""


class AlignmentError(PanelsweepError, ValueError):
    """Bad arguments to an alignment function (shapes, non-finite poses)."""


@dataclass(frozen=True)
class PriorPose:
    """What the mission says of the panel and how well it knows it (SI, NED).

    ``corner_ned`` (3,) the bottom-left corner, ``azimuth_rad`` the bearing it faces,
    ``tilt_rad`` α_S, ``width_m`` W_S, ``length_m`` L_S; ``position_m``, ``tilt_unc_rad``,
    ``azimuth_unc_rad`` the stated uncertainty (half-widths, ``mission.loader.PoseUncertainty``).
    """

    corner_ned: np.ndarray
    azimuth_rad: float
    tilt_rad: float
    width_m: float
    length_m: float
    position_m: float = 0.0
    tilt_unc_rad: float = 0.0
    azimuth_unc_rad: float = 0.0

    def axes(self) -> np.ndarray:
        """Rows X_S, U (up-slope), N (outward normal), NED."""
        return panel_surface_axes_ned(self.azimuth_rad, self.tilt_rad)

    def centre(self) -> np.ndarray:
        """The panel centre, NED (3,), m."""
        X, U, _ = self.axes()
        return np.asarray(self.corner_ned, float) + 0.5 * self.width_m * X + \
            0.5 * self.length_m * U


@dataclass(frozen=True)
class FitLimits:
    """What a fit must reach to be cleaned on (:func:`refusal`). SI.

    ``max_rms_m``: RMS distance of the inliers from the plane. ``min_points``: inliers.
    ``need_side`` / ``need_end``: a side edge (fixes x) / an end edge (fixes u) must be found.
    ``size_tol_m``: a width or length measured between two opposite edges must match the
    mission's within this. ``margin``: how far beyond the stated uncertainty (as a factor) the
    estimate may lie before it is called "something else than the panel". ``inlier_tol_m``:
    a point this close to a candidate plane supports it. An edge is found when at least
    ``min_edge_hits`` crossings agree within ``edge_agree_m`` of their median.
    """

    max_rms_m: float = 0.005
    min_points: int = 30
    need_side: bool = True
    need_end: bool = True
    size_tol_m: float = 0.05
    margin: float = 1.5
    inlier_tol_m: float = 0.012
    min_edge_hits: int = 2
    edge_agree_m: float = 0.02


@dataclass(frozen=True)
class Beam:
    """What the fit needs to know of the rangefinder's beam: its cone's ``half_angle_rad`` and
    the least share of the footprint a target needs to be reported (``min_signal_fraction``;
    a ToF part reports the strongest return: over another surface in range the switch is at
    half the footprint, over nothing at this share). A zero-width beam by default."""

    half_angle_rad: float = 0.0
    min_signal_fraction: float = 0.5

    def radius(self, range_m: ArrayLike) -> np.ndarray:
        """The footprint's radius at ``range_m``, m."""
        return np.asarray(range_m, float) * math.tan(self.half_angle_rad)


def bloom(min_signal_fraction: float) -> float:
    """How far outside a straight edge (in footprint radii) a disc footprint's centre is when
    the share ``min_signal_fraction`` of it still lies on the panel: x with
    (acos x − x √(1 − x²)) / π = share (0 for a share of 1/2)."""
    f = min(max(float(min_signal_fraction), 1e-6), 0.5)
    lo, hi = 0.0, 1.0
    for _ in range(50):
        x = 0.5 * (lo + hi)
        if (math.acos(x) - x * math.sqrt(1 - x * x)) / math.pi > f:
            lo = x
        else:
            hi = x
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class PlaneFit:
    """A plane in NED: outward unit ``normal`` (3,) (n_z < 0), a ``point`` on it (3,), m; the
    ``inliers`` mask over the samples given (N,), their ``rms_m`` distance from the plane."""

    normal: np.ndarray
    point: np.ndarray
    inliers: np.ndarray
    rms_m: float

    @property
    def tilt_rad(self) -> float:
        """α_S: the angle between the normal and straight up."""
        return float(math.acos(min(1.0, max(-1.0, -float(self.normal[2])))))

    @property
    def azimuth_rad(self) -> float:
        """Bearing of the normal's horizontal part (where the panel faces), [0, 2π)."""
        return float(math.atan2(self.normal[1], self.normal[0]) % (2 * math.pi))

    def height(self, p: ArrayLike) -> np.ndarray:
        """Signed distance of points (..., 3) above the plane (along the normal), m."""
        return (np.asarray(p, float) - self.point) @ self.normal

    def intersect(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Where rays (N, 3) meet the plane (N, 3); NaN for rays parallel to it."""
        den = dirs @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((self.point - origins) @ self.normal) / den
        t = np.where(np.abs(den) > 1e-9, t, np.nan)
        return origins + t[:, None] * dirs


@dataclass(frozen=True)
class EdgeHit:
    """One crossing of a panel edge by a sweep: ``point`` (3,) NED on the fitted plane (the
    midpoint between the last sample on the panel and the first off it), ``gap_m`` the distance
    between them (the crossing's resolution), ``step`` (3,) the unit direction of the sweep
    there (from the panel outwards); ``nothing_beyond``: the first sample off the panel had no
    reading (no surface in range there: a wide beam's edge blooms outwards), ``range_m`` the
    last sample's range on the panel."""

    point: np.ndarray
    gap_m: float
    step: np.ndarray
    nothing_beyond: bool = False
    range_m: float = math.nan


@dataclass(frozen=True)
class PanelEstimate:
    """The panel as found: ``corner_ned`` (3,), ``azimuth_rad``, ``tilt_rad`` (the estimated
    pose, in the prior's frame), the ``plane``; edges found per side (``left``, ``right``,
    ``bottom``, ``top``: lists of the edge coordinate measured, m, x for the sides and u for the
    ends, in the estimated panel frame); the measured width/length where both opposite edges
    were found (else None); ``points`` the inlier count, ``rms_m`` the plane's residual."""

    corner_ned: np.ndarray
    azimuth_rad: float
    tilt_rad: float
    plane: PlaneFit
    edges: dict[str, list[float]] = field(default_factory=dict)
    width_m: float | None = None
    length_m: float | None = None
    points: int = 0
    rms_m: float = math.nan
    flat: bool = False

    def axes(self) -> np.ndarray:
        """Rows X_S, U, N of the estimated panel, NED."""
        return panel_surface_axes_ned(self.azimuth_rad, self.tilt_rad)


# ---- rays --------------------------------------------------------------------------------------

def sensor_rays_ned(vehicle_ned: ArrayLike, roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike,
                    mount_B: ArrayLike, axis_B: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The rangefinder's rays in NED: origins (N, 3) m and unit directions (N, 3).

    ``vehicle_ned`` (N, 3) the hexacopter centre, ``roll``/``pitch``/``yaw`` (N,) rad (ZYX, FRD
    body, :func:`mission.frames.body_to_ned`); ``mount_B`` (N, 3) or (3,) the sensor's optical
    centre in F_B (m, from the hexacopter centre: for a sensor on the arm, the arm's forward
    kinematics at the sample's q_a, minus p_B^M), ``axis_B`` (N, 3) or (3,) its axis in F_B.
    """
    p = np.asarray(vehicle_ned, float).reshape(-1, 3)
    n = p.shape[0]
    R = body_to_ned(np.broadcast_to(np.asarray(roll, float), (n,)),
                    np.broadcast_to(np.asarray(pitch, float), (n,)),
                    np.broadcast_to(np.asarray(yaw, float), (n,)))
    m = np.broadcast_to(np.asarray(mount_B, float), (n, 3))
    a = np.broadcast_to(np.asarray(axis_B, float), (n, 3))
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(R)) and np.all(np.isfinite(m))
            and np.all(np.isfinite(a))):
        raise AlignmentError("sensor_rays_ned: non-finite vehicle pose or mounting")
    d = np.einsum("nij,nj->ni", R, a)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if np.any(norm < 1e-9):
        raise AlignmentError("sensor_rays_ned: a zero sensor axis")
    return p + np.einsum("nij,nj->ni", R, m), d / norm


def scan_pattern(prior: PriorPose, *, standoff_m: float | None = None, spacing_m: float = 0.01,
                 lines: int = 3, margin_m: float = 0.08, cross_lines: int | None = None,
                 serpentine: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rays a scan should take over a panel: origins (N, 3), unit directions (N, 3), NED,
    and the sweep of each (N,).

    The sensor looks along the approach direction (the prior's inward normal, −N) from
    ``standoff_m`` above the prior's plane (default 1.5 × the position uncertainty + 0.15 m:
    a panel that is really that much higher than the mission says is still below the sensor,
    with room to spare). ``lines`` sweeps up the slope (the arm's sweep in
    its plane) at x spread over the width, and ``lines`` sweeps across it (the vehicle's
    sideways steps) at u spread over the length; each runs past the prior's edges by its
    position uncertainty plus ``margin_m``, with samples ``spacing_m`` apart on the plane
    (``cross_lines``: another number of sweeps across; the slope comes from the sweeps up it;
    ``serpentine``: every other sweep of each direction run backwards, so the vehicle does not
    fly back along a sweep to start the next).
    """
    if standoff_m is None:
        standoff_m = 1.5 * prior.position_m + 0.15
    if not (standoff_m > 0 and spacing_m > 0 and lines >= 1):
        raise AlignmentError("scan_pattern: standoff_m and spacing_m must be > 0, lines >= 1")
    X, U, N = prior.axes()
    c = np.asarray(prior.corner_ned, float)
    ext = prior.position_m + margin_m
    n_cross = lines if cross_lines is None else int(cross_lines)
    if n_cross < 1:
        raise AlignmentError("scan_pattern: cross_lines must be >= 1")
    xs = prior.width_m * (np.arange(lines) + 0.5) / lines
    us = prior.length_m * (np.arange(n_cross) + 0.5) / n_cross
    run_u = np.arange(-ext, prior.length_m + ext + 1e-9, spacing_m)
    run_x = np.arange(-ext, prior.width_m + ext + 1e-9, spacing_m)
    pts, sw = [], []
    for i, x in enumerate(xs):
        ru = run_u[::-1] if serpentine and i % 2 else run_u
        pts.append(c + x * X + ru[:, None] * U)
        sw.append(np.full(run_u.size, i))
    for j, u in enumerate(us):
        rx = run_x[::-1] if serpentine and j % 2 == (lines % 2) else run_x
        pts.append(c + rx[:, None] * X + u * U)
        sw.append(np.full(run_x.size, lines + j))
    P = np.concatenate(pts)
    return P + standoff_m * N, np.broadcast_to(-N, P.shape).copy(), np.concatenate(sw)


def sweep_extent(prior: PriorPose, points: ArrayLike, across: bool, *,
                 tol_m: float = 0.1, max_step_m: float = 0.02, max_slope: float = 0.15,
                 max_gap: int = 2, height_m: float | None = None,
                 height_tol_m: float = 0.05) -> tuple[float, float, float] | None:
    """Where one sweep of a coarse-then-fine scan saw the panel: (lo, hi), m, the extent of
    its run on the panel along the sweep, in the prior's panel frame (u up the slope for a
    sweep up it, x along X_S for one ``across`` it), or None when no clean run was seen.

    ``points`` (N, 3) NED: the sweep's readings as points (origin + range × direction; NaN
    rows: no reading), in the order taken. The sweep is cut where the height above the
    prior's plane jumps by ``max_step_m`` or more from one reading to the next, or more than
    ``max_gap`` readings are missing in a row (a lone dropout is bridged). A piece is the
    panel's when it runs nearly parallel to the prior's plane (its fitted height changes by at
    most ``max_slope`` per m along the sweep: the stated tilt and azimuth uncertainty; the
    ground under a tilted panel runs at the tilt's slope) and has at least 4 readings; such a
    piece is taken when its extent is within ``tol_m`` of the panel's size along the sweep
    (the beam blurs the ends by a few cm), else None (the next sweeps are then flown in full:
    nothing is trimmed on a guess); of several such pieces, the one nearest the sensor (the
    panel stands above the ground, which across the slope runs level too; within
    ``height_tol_m`` of it, the longest). ``height_m``: where an earlier sweep saw the surface
    (m above the prior's plane): a piece farther than ``height_tol_m`` from it is not the
    panel (the ground beside it can have the panel's size). Returns (lo, hi, the piece's mean
    height above the prior's plane).
    """
    P = np.asarray(points, float).reshape(-1, 3)
    X, U, N = prior.axes()
    c = np.asarray(prior.corner_ned, float)
    axis, size = (X, prior.width_m) if across else (U, prior.length_m)
    idx = np.flatnonzero(np.isfinite(P).all(axis=1))
    if idx.size < 4:
        return None
    h, s = (P[idx] - c) @ N, (P[idx] - c) @ axis
    cut = np.flatnonzero((np.abs(np.diff(h)) >= max_step_m) | (np.diff(idx) > max_gap + 1))
    pieces: list[tuple[float, float, float]] = []
    for piece in np.split(np.arange(idx.size), cut + 1):
        if piece.size < 4:
            continue
        ss, hh = s[piece], h[piece]
        slope = np.polyfit(ss - ss.mean(), hh, 1)[0] if np.ptp(ss) > 0 else math.inf
        if abs(slope) > max_slope or (height_m is not None
                                      and abs(float(hh.mean()) - height_m) > height_tol_m):
            continue
        lo, hi = float(ss.min()), float(ss.max())
        if abs((hi - lo) - size) <= tol_m:
            pieces.append((lo, hi, float(hh.mean())))
    if not pieces:
        return None
    # the panel stands above what lies under it: of the pieces of its size, the nearest the
    # sensor (across the slope the ground under a tilted panel runs level too, and beside a
    # panel displaced along the sweep it can be as long as the panel: taken by length, it
    # placed the later sweeps off the panel: rooftop-3 R1, bench seed 0, refused)
    top = max(p[2] for p in pieces)
    return max((p for p in pieces if p[2] >= top - height_tol_m), key=lambda p: p[1] - p[0])


def sweep_positions(extent: tuple[float, ...], n: int) -> np.ndarray:
    """Where (m, in the prior's frame) ``n`` parallel sweeps go once a coarse sweep across
    them found the panel at ``extent`` (:func:`sweep_extent`): spread over it as
    :func:`scan_pattern` spreads them over the prior's size (sweeps across the slope at u
    from a coarse sweep up it, sweeps up at x from a coarse one across), so that they cross
    the panel wherever the prior's error put it."""
    lo, hi = float(extent[0]), float(extent[1])
    return lo + (hi - lo) * (np.arange(n) + 0.5) / n


def fine_samples(prior: PriorPose, origins: ArrayLike, dirs: ArrayLike, sweep: ArrayLike,
                 lines: list[int], extent: tuple[float, ...], across: bool, *,
                 margin_m: float = 0.08) -> np.ndarray:
    """Which of a scan's planned samples (``origins``, ``dirs`` (N, 3), ``sweep`` (N,) from
    :func:`scan_pattern`) fine sweeps keep once a coarse one found the panel at ``extent``
    (:func:`sweep_extent`, m along the sweeps' direction: ``across`` or up the slope):
    (N,) bool, False for the samples of the sweeps ``lines`` farther than ``margin_m`` beyond
    the found extent, every other sample True. The window the prior's uncertainty asks for
    is then flown once, by the coarse sweep, not by every sweep."""
    O = np.asarray(origins, float).reshape(-1, 3)
    D = np.asarray(dirs, float).reshape(-1, 3)
    X, U, N = prior.axes()
    c = np.asarray(prior.corner_ned, float)
    # each sample's planned point on the prior's plane, along the sweeps' direction
    dn = D @ N
    t = ((c - O) @ N) / np.where(np.abs(dn) > 1e-9, dn, np.nan)
    along = (O + t[:, None] * D - c) @ (X if across else U)
    lo, hi = extent[0], extent[1]
    mine = np.isin(np.asarray(sweep).reshape(-1), lines)
    return ~mine | ((along >= lo - margin_m) & (along <= hi + margin_m))


def scan_duration_s(sweep: ArrayLike, origins: ArrayLike, *, rate_hz: float = 20.0,
                    move_speed_m_s: float = 0.2, settle_s: float = 1.0, sweep_lag_s: float = 0.0,
                    end: ArrayLike | None = None, end_speed_m_s: float | None = None) -> float:
    """The time a scan takes, s: its samples at the rangefinder's ``rate_hz`` (the VL53L1X at
    a 50 ms timing budget: 20 Hz) and ``sweep_lag_s`` per sweep (the vehicle lags its sweep's
    set-point ramp and the sweep ends when the vehicle is at its end), plus, between sweeps
    (in the order of ``sweep``'s first appearances), the move from one sweep's end to the
    next one's start at ``move_speed_m_s`` and ``settle_s`` (accelerating, braking and
    closing in on the start); ``end``: the points ((3,) or (K, 3), the origins' frame) the
    vehicle moves through after the last sweep (up to transit altitude and down to the first
    stroke's approach point) at ``end_speed_m_s`` (default ``move_speed_m_s``; a transit's
    climb and descent are faster than the short moves between sweeps) and ``settle_s`` once,
    at the last."""
    s = np.asarray(sweep).reshape(-1)
    O = np.asarray(origins, float).reshape(-1, 3)
    end_speed = move_speed_m_s if end_speed_m_s is None else end_speed_m_s
    if not (rate_hz > 0 and move_speed_m_s > 0 and end_speed > 0 and settle_s >= 0
            and sweep_lag_s >= 0) \
            or s.shape[0] != O.shape[0]:
        raise AlignmentError("scan_duration_s: rate and speed > 0, settle and lag >= 0, one "
                             "origin per sample")
    ids = list(dict.fromkeys(s.tolist()))
    t = s.size / rate_hz + sweep_lag_s * len(ids)
    for a, b in itertools.pairwise(ids):
        end_a = O[np.flatnonzero(s == a)[-1]]
        start = O[np.flatnonzero(s == b)[0]]
        t += float(np.linalg.norm(start - end_a)) / move_speed_m_s + settle_s
    if end is not None and s.size:
        path = np.vstack([O[np.flatnonzero(s == ids[-1])[-1]],
                          np.asarray(end, float).reshape(-1, 3)])
        t += float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) / end_speed + settle_s
    return t


# ---- the plane ---------------------------------------------------------------------------------

def _svd_plane(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    n = vt[-1]
    return (n if n[2] < 0 else -n), c


def _allowed(prior: PriorPose):
    """A test of candidate planes (normals (K, 3) with n_z < 0, points (K, 3)) -> (K,) bool:
    tilt, azimuth (unless the prior is flat) and offset at the prior's centre within 1.5 × the
    stated uncertainty, plus 2° and 2 cm (so an "exact" prior still allows a fit)."""
    tilt_tol = 1.5 * prior.tilt_unc_rad + math.radians(2.0)
    az_tol = 1.5 * prior.azimuth_unc_rad + math.radians(2.0)
    pos_tol = 1.5 * prior.position_m + 0.02
    N0 = prior.axes()[2]
    centre = prior.centre()
    check_az = prior.tilt_rad > FLAT_TILT_RAD + tilt_tol

    def test(n: np.ndarray, a: np.ndarray) -> np.ndarray:
        tilt = np.arccos(np.clip(-n[:, 2], -1, 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            off = ((a - centre) * n).sum(axis=1) / (n @ N0)
        ok = (np.abs(tilt - prior.tilt_rad) <= tilt_tol) & (np.abs(off) <= pos_tol)
        if check_az:
            az = np.arctan2(n[:, 1], n[:, 0])
            ok &= np.abs(wrap_pi(az - prior.azimuth_rad)) <= az_tol
        return ok

    return test


def fit_plane(points: ArrayLike, prior: PriorPose, *, inlier_tol_m: float = 0.012,
              iterations: int = 300, top_k: int = 12, seed: int = 0,
              local_m: float = 0.15, sweep: ArrayLike | None = None) -> PlaneFit | None:
    """The panel's plane from points (N, 3) NED (NaN rows: no reading), or None if no plane
    the ``prior`` allows has three points.

    RANSAC (``iterations`` uniform triples and as many of points within ``local_m`` of a
    random anchor, spanning a triangle of at least (local_m/4)² × 2 area; ``seed``:
    deterministic) scores a candidate by its points
    within ``inlier_tol_m``; candidates whose tilt, azimuth (not for flat panels) or offset at
    the prior's centre lie outside the prior's stated uncertainty (× 1.5, plus 2° and 2 cm for
    a prior that says "exact") are not considered. The ``top_k`` best are refined by SVD on
    their inliers, trimmed at max(3σ, 2 mm) twice (with ``sweep`` (N,) given, each sweep on
    its own offset along the normal: the vehicle's wander between sweeps, as in
    :func:`estimate_panel`); of the refined planes still allowed, the
    one with the most inliers wins.
    """
    P = np.asarray(points, float).reshape(-1, 3)
    ok = np.all(np.isfinite(P), axis=1)
    idx = np.flatnonzero(ok)
    if idx.size < 3:
        return None
    Q = P[idx]
    S = None
    if sweep is not None:
        S = np.unique(np.asarray(sweep).reshape(-1)[idx], return_inverse=True)[1]
    rng = np.random.default_rng(seed)
    tri = np.stack([rng.choice(Q.shape[0], 3, replace=False) for _ in range(iterations)])
    # as many triples again from the neighbourhood of a random anchor: on a small panel
    # scanned with a wide search window most samples lie on the ground, and three uniform
    # draws all on the panel become rare (a tenth of the samples: 1 triple in 1000)
    anchors = rng.choice(Q.shape[0], iterations)
    near = np.linalg.norm(Q[anchors][:, None, :] - Q[None, :, :], axis=2) <= local_m
    for i, row in zip(anchors, near):
        cand = np.flatnonzero(row)
        cand = cand[cand != i]
        if cand.size >= 2:
            j, k = rng.choice(cand, 2, replace=False)
            tri = np.vstack([tri, [[i, j, k]]])
    a, b, c = Q[tri[:, 0]], Q[tri[:, 1]], Q[tri[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    # a nearly collinear triple (three samples of one sweep) gives a plane the noise turns
    good = norm > (0.25 * local_m) ** 2
    n = n[good] / norm[good, None]
    a = a[good]
    n = np.where(n[:, 2:3] < 0, n, -n)
    allowed_fn = _allowed(prior)
    ok_c = allowed_fn(n, a)
    if not np.any(ok_c):
        return None
    n, a = n[ok_c], a[ok_c]
    dist = np.abs((Q[None, :, :] - a[:, None, :]) @ n[..., None])[..., 0]
    score = (dist < inlier_tol_m).sum(axis=1)
    # refine the best few: a plane through a strip of another surface (the ground where the
    # prior's plane meets it) can gather as many points as the panel, but its refit turns
    # towards that surface and out of what the prior allows
    best_inl, best_n = None, -1
    for cand in np.argsort(-score)[:top_k]:
        if score[cand] < 3:
            break
        inl = dist[cand] < inlier_tol_m
        normal, point = n[cand], a[cand]
        for tol in (inlier_tol_m, None, None):
            if inl.sum() < 3:
                break
            got = None if S is None else _sweep_fit(Q[inl], S[inl], normal, point)
            if got is None:
                normal, point = _svd_plane(Q[inl])
                h = np.abs((Q - point) @ normal)
            else:
                # each sweep on its own offset (the vehicle's wander between sweeps)
                normal, point, ids, off = got
                per = np.zeros(S.max() + 1)
                per[ids] = off
                h = np.abs((Q - point) @ normal - per[S])
            sigma = float(np.sqrt(np.mean(h[inl] ** 2)))
            inl = h < (tol if tol is not None else max(3 * sigma, 0.002))
        if inl.sum() >= 3 and allowed_fn(normal[None], point[None])[0] and \
                inl.sum() > best_n:
            best_inl, best_n, best_plane = inl, int(inl.sum()), (normal, point)
    if best_inl is None:
        return None
    inl = best_inl
    normal, point = best_plane
    mask = np.zeros(P.shape[0], bool)
    mask[idx[inl]] = True
    h = (P[mask] - point) @ normal
    return PlaneFit(normal=normal, point=point, inliers=mask,
                    rms_m=float(np.sqrt(np.mean(h ** 2))) if h.size else math.nan)


# ---- the edges ---------------------------------------------------------------------------------

def panel_runs(sweep: ArrayLike, inliers: ArrayLike, *, min_run: int = 2,
               missing: ArrayLike | None = None, max_missing: int = 4) -> np.ndarray:
    """The samples on the panel itself (N,) bool: per sweep, the longest run of plane inliers,
    gaps shorter than ``min_run`` samples (dropouts) bridged. A sweep crosses a convex panel
    once; other inliers are surfaces that happen to touch the plane (the ground where the
    plane, extended past the panel's bottom edge, meets it). ``missing`` (N,) bool: samples
    with no reading; a gap of nothing but those, between inliers, is bridged up to
    ``max_missing`` long (a cluster of dropouts on the panel: two in a row cut row-12's
    1.7 m panel at 1.49 m, a coarse sweep's samples 1.5 cm apart), a surface off the plane
    still ends the run after ``min_run``."""
    s = np.asarray(sweep).reshape(-1)
    on = np.asarray(inliers, bool).reshape(-1)
    miss = (np.zeros_like(on) if missing is None
            else np.asarray(missing, bool).reshape(-1))
    out = np.zeros_like(on)
    for sw in np.unique(s):
        ii = np.flatnonzero(s == sw)
        best, best_len = None, 0
        start = None
        gap = 0
        only_missing = True
        for k, v in enumerate(on[ii]):
            if v:
                if start is None:
                    start = k
                gap = 0
                only_missing = True
                end = k
            elif start is not None:
                gap += 1
                only_missing = only_missing and bool(miss[ii[k]])
                if gap >= (max_missing + 1 if only_missing else min_run):
                    if end - start + 1 > best_len:
                        best, best_len = (start, end), end - start + 1
                    start, gap, only_missing = None, 0, True
        if start is not None and end - start + 1 > best_len:
            best, best_len = (start, end), end - start + 1
        if best is not None:
            out[ii[best[0]:best[1] + 1]] = True
    return out & on


def find_edges(origins: ArrayLike, dirs: ArrayLike, sweep: ArrayLike, plane: PlaneFit,
               on_panel: ArrayLike | None = None, *, ranges: ArrayLike | None = None,
               min_run: int = 2) -> list[EdgeHit]:
    """Edge crossings of every sweep (see the module docstring): the two ends of each sweep's
    run on the panel (``on_panel``, default :func:`panel_runs` of the fit's inliers), where
    the run does not reach the sweep's own end.

    ``origins``/``dirs`` (N, 3) the samples' rays, ``sweep`` (N,) ints: which sweep a sample
    belongs to (samples of a sweep in the order taken). The edge point lies midway between the
    intersections with the plane of the run's last ray and the next one (off the panel).
    ``ranges`` (N,) m, NaN for no reading: fills ``nothing_beyond`` and ``range_m``.
    """
    O = np.asarray(origins, float).reshape(-1, 3)
    D = np.asarray(dirs, float).reshape(-1, 3)
    s = np.asarray(sweep).reshape(-1)
    if not (O.shape == D.shape and s.shape[0] == O.shape[0] == plane.inliers.shape[0]):
        raise AlignmentError("find_edges: origins, dirs, sweep and the fit's samples differ "
                             "in length")
    on = (panel_runs(s, plane.inliers, min_run=min_run) if on_panel is None
          else np.asarray(on_panel, bool).reshape(-1))
    hits = plane.intersect(O, D)
    rr = None if ranges is None else np.asarray(ranges, float).reshape(-1)
    out: list[EdgeHit] = []
    for sw in np.unique(s):
        ii = np.flatnonzero(s == sw)
        k = np.flatnonzero(on[ii])
        if k.size == 0:
            continue
        for j_on, j_off in ((k[0], k[0] - 1), (k[-1], k[-1] + 1)):
            if j_off < 0 or j_off >= ii.size:
                continue            # the run reaches the sweep's end: no edge seen there
            a, b = hits[ii[j_on]], hits[ii[j_off]]
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
                continue
            v = b - a
            gap = float(np.linalg.norm(v))
            if gap < 1e-9:
                continue
            nothing = rr is not None and not np.isfinite(rr[ii[j_off]])
            out.append(EdgeHit(point=0.5 * (a + b), gap_m=gap, step=v / gap,
                               nothing_beyond=bool(nothing),
                               range_m=float(rr[ii[j_on]]) if rr is not None else math.nan))
    return out


# ---- the pose ----------------------------------------------------------------------------------

def estimate_panel(prior: PriorPose, origins: ArrayLike, dirs: ArrayLike, ranges: ArrayLike,
                   sweep: ArrayLike, *, limits: FitLimits | None = None, beam: Beam | None = None,
                   sweep_offsets: bool = True, seed: int = 0,
                   sweep_offset_sigma_m: float | None = None) -> PanelEstimate | None:
    """The panel's pose from one scan (see the module docstring); None when no plane the prior
    allows was found (:func:`refusal` then says so). ``ranges`` (N,) m, NaN for no reading.

    The estimated corner: the prior's corner projected onto the fitted plane, moved in the
    plane by the mean of what the side edges say of x (left edge at x = 0, right at W_S) and
    the end edges say of u (bottom at u = 0, top at L_S); an edge not found leaves that
    coordinate at the prior's.

    ``beam``: the rangefinder's footprint. The plane is refitted on the samples whose
    footprint lies wholly on the panel (farther than its radius from the run's ends: a
    footprint across the edge reports the mean depth of its part on the panel, off the
    plane); an edge with nothing in range beyond it is moved inwards by
    :func:`bloom` (min_signal_fraction) footprint radii.

    ``sweep_offsets``: each sweep gets its own offset along the normal in the final fit (the
    vehicle's position wanders slowly between sweeps: centimetres over a scan with RTK), so
    the slope comes from within each sweep and the crossings of the sweeps; the residual is
    then what remains within the sweeps. Not used when the sweeps do not fix the plane (one
    direction of sweep only). ``sweep_offset_sigma_m``: how far the offsets may be expected to
    wander (m, e.g. the vehicle's vertical accuracy over the scan's duration): a prior on
    them against the range noise (:data:`SWEEP_NOISE_M`), so that the cross sweeps, whose
    offsets then tie to the others', add to the slope; None: free offsets.
    """
    lim = limits or FitLimits()
    bm = beam or Beam()
    O = np.asarray(origins, float).reshape(-1, 3)
    D = np.asarray(dirs, float).reshape(-1, 3)
    r = np.asarray(ranges, float).reshape(-1)
    if not (O.shape == D.shape and r.shape[0] == O.shape[0]):
        raise AlignmentError("estimate_panel: origins, dirs and ranges differ in length")
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    P = O + r[:, None] * D
    plane = fit_plane(P, prior, inlier_tol_m=lim.inlier_tol_m, seed=seed,
                      sweep=sweep if sweep_offsets else None)
    if plane is None:
        return None
    on = panel_runs(sweep, plane.inliers, missing=~np.isfinite(r))
    if on.sum() < 3:
        return None
    sw_all = np.asarray(sweep).reshape(-1)
    inner = _interior(on, sw_all, P, bm.radius(np.nan_to_num(r)))
    # a sweep with a few readings inside the footprint's radius gets its own offset from
    # them and tilts the plane (the tiny 0.30 x 0.25 m panel: 2 readings, tilt 29 deg for 22):
    # such a sweep's interior is not used
    for k in np.unique(sw_all[inner]):
        if np.count_nonzero(inner & (sw_all == k)) < MIN_SWEEP_INTERIOR:
            inner &= sw_all != k
    allowed = _allowed(prior)
    normal = point = h = None
    # the interior's refit, or, when it has too few readings or leaves the prior's
    # bounds, the panel runs' (the edges' blurred readings in it)
    for use in ((inner, on) if inner.sum() >= 3 else (on,)):
        got = (_with_sweep_offsets(P[use], sw_all[use], plane.normal, plane.point,
                                   sweep_offset_sigma_m) if sweep_offsets else None)
        if got is not None:
            n_, c_, h_ = got
        else:
            n_, c_ = _svd_plane(P[use])
            h_ = (P[use] - c_) @ n_
        if allowed(n_[None], c_[None])[0]:
            normal, point, h = n_, c_, h_
            break
    if normal is None or point is None or h is None:
        return None
    plane = PlaneFit(normal=normal, point=point, inliers=on,
                     rms_m=float(np.sqrt(np.mean(h ** 2))))
    flat = plane.tilt_rad < FLAT_TILT_RAD
    az = prior.azimuth_rad if flat else plane.azimuth_rad
    tilt = plane.tilt_rad
    X, U, _ = panel_surface_axes_ned(az, tilt)
    if flat:
        # a level panel: X_S from the prior's bearing, the normal from the fit
        X = X - (X @ plane.normal) * plane.normal
        X /= np.linalg.norm(X)
        U = np.cross(plane.normal, X)
    c0 = np.asarray(prior.corner_ned, float)
    c0 = c0 - plane.height(c0) * plane.normal
    shrink = bloom(bm.min_signal_fraction)
    found = []
    for e in find_edges(O, D, sweep, plane, on, ranges=r):
        p = e.point
        if e.nothing_beyond and bm.half_angle_rad > 0:
            p = p - shrink * float(bm.radius(e.range_m)) * e.step
        found.append((float((p - c0) @ X), float((p - c0) @ U), float(e.step @ X),
                      float(e.step @ U)))
    edges, wide = _classify(found,
                      prior.width_m, prior.length_m, 1.5 * prior.position_m + 0.05)
    # the sizes between opposite edges, before the edges are made to agree on one shift
    width = _size(wide["left"], wide["right"], lim.edge_agree_m, lim.min_edge_hits)
    length = _size(wide["bottom"], wide["top"], lim.edge_agree_m, lim.min_edge_hits)
    for lo, hi, size in (("left", "right", prior.width_m), ("bottom", "top", prior.length_m)):
        # an axis is fixed when at least min_edge_hits crossings (of either edge of the pair)
        # agree on the shift; one stray crossing is no edge
        says = [*edges[lo], *(e - size for e in edges[hi])]
        med = float(np.median(says)) if says else 0.0
        edges[lo] = [e for e in edges[lo] if abs(e - med) <= lim.edge_agree_m]
        edges[hi] = [e for e in edges[hi] if abs(e - size - med) <= lim.edge_agree_m]
        if len(edges[lo]) + len(edges[hi]) < lim.min_edge_hits:
            edges[lo], edges[hi] = [], []
    dx = _shift(edges["left"], edges["right"], prior.width_m)
    du = _shift(edges["bottom"], edges["top"], prior.length_m)
    corner = c0 + dx * X + du * U
    return PanelEstimate(corner_ned=corner, azimuth_rad=float(az % (2 * math.pi)),
                         tilt_rad=float(tilt), plane=plane, edges=edges, width_m=width,
                         length_m=length, points=int(plane.inliers.sum()), rms_m=plane.rms_m,
                         flat=flat)


MIN_SWEEP_INTERIOR = 5
"""Fewest readings inside the footprint's radius from its run's ends a sweep needs for its
interior to enter the plane's refit (:func:`estimate_panel`)."""

SWEEP_NOISE_M = 0.003
"""The range noise the per-sweep offsets' prior is weighed against (the VL53L1X at ~0.6 m)."""

SWEEP_OFFSET_TOL_M = 0.015
"""Largest offset of one sweep from the others' median the fit accepts as the vehicle's wander
(RTK: about a centimetre over a scan); a sweep farther off lies on another surface and is left
out of the plane."""


def _with_sweep_offsets(P: np.ndarray, sw: np.ndarray, normal: np.ndarray, point: np.ndarray,
                        offset_sigma_m: float | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The plane refitted with one offset along the normal per sweep (Gauss-Newton on the
    normal's two small rotations and the offsets; the plane through the offsets' median):
    (normal, point, residuals within the sweeps), or None when the sweeps leave it
    undetermined. Sweeps more than :data:`SWEEP_OFFSET_TOL_M` from the median are dropped
    once and the fit repeated without them."""
    keep = np.ones(P.shape[0], bool)
    for attempt in range(2):
        got = _sweep_fit(P[keep], sw[keep], normal, point, offset_sigma_m)
        if got is None:
            return None
        n, c, ids, off = got
        far = ids[np.abs(off - np.median(off)) > SWEEP_OFFSET_TOL_M]
        if far.size == 0 or attempt == 1:
            break
        keep &= ~np.isin(sw, far)
    h = (P[keep] - c) @ n
    k = np.unique(sw[keep], return_inverse=True)[1]
    means = np.bincount(k, weights=h) / np.bincount(k)
    return n, c, h - means[k]


def _sweep_fit(P: np.ndarray, sw: np.ndarray, normal: np.ndarray, point: np.ndarray,
               offset_sigma_m: float | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    ids, k = np.unique(sw, return_inverse=True)
    if ids.size < 2 or P.shape[0] < ids.size + 3:
        return None
    # offsets drawn from N(0, offset_sigma²) (the vehicle's wander over the scan) against the
    # range noise: one pseudo-observation per sweep; None: free offsets
    reg = (0.0 if offset_sigma_m is None or not offset_sigma_m > 0
           else SWEEP_NOISE_M / float(offset_sigma_m))
    n = normal.copy()
    c = point.copy()
    off = np.zeros(ids.size)
    for _ in range(3):
        # two unit vectors in the plane, perpendicular to n
        e1 = np.cross(n, [0.0, 0.0, 1.0])
        if np.linalg.norm(e1) < 1e-6:
            e1 = np.cross(n, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        d = P - c
        A = np.zeros((P.shape[0] + (ids.size if reg else 0), 2 + ids.size))
        A[:P.shape[0], 0], A[:P.shape[0], 1] = d @ e1, d @ e2
        A[np.arange(P.shape[0]), 2 + k] = -1.0
        y = np.concatenate([-(d @ n), np.zeros(ids.size if reg else 0)])
        if reg:
            A[P.shape[0] + np.arange(ids.size), 2 + np.arange(ids.size)] = reg
        sol, _, rank, _ = np.linalg.lstsq(A, y, rcond=None)
        if rank < A.shape[1]:
            return None
        a, b, off = sol[0], sol[1], sol[2:]
        n = n + a * e1 + b * e2
        n /= np.linalg.norm(n)
        if n[2] > 0:
            n = -n
        c = c + float(np.median(off)) * n
    return n, c, ids, off - np.median(off)


def _interior(on: np.ndarray, sweep: np.ndarray, P: np.ndarray,
              radius: np.ndarray) -> np.ndarray:
    """The samples of the panel runs (``on``) farther than their footprint's ``radius`` from
    both ends of their sweep's run (points P (N, 3))."""
    out = on.copy()
    for sw in np.unique(sweep):
        ii = np.flatnonzero((sweep == sw) & on)
        if ii.size == 0:
            continue
        a, b = P[ii[0]], P[ii[-1]]
        d = np.minimum(np.linalg.norm(P[ii] - a, axis=1), np.linalg.norm(P[ii] - b, axis=1))
        out[ii] = d > radius[ii]
    return out


def _shift(low: list[float], high: list[float], size: float) -> float:
    says = [*low, *(h - size for h in high)]
    return float(np.median(says)) if says else 0.0


def _cluster(v: list[float], tol: float, need: int) -> float | None:
    """The mean of the largest group of values within ``tol`` of one of them, if it has at
    least ``need`` members (strays from oblique crossings left out), else None."""
    if not v:
        return None
    a = np.asarray(v, float)
    near = np.abs(a[:, None] - a[None, :]) <= tol
    k = int(near.sum(axis=1).argmax())
    if near[k].sum() < need:
        return None
    return float(a[near[k]].mean())


def _size(low: list[float], high: list[float], tol: float, need: int) -> float | None:
    """The distance between two opposite edges, each its :func:`_cluster`, or None."""
    lo, hi = _cluster(low, tol, need), _cluster(high, tol, need)
    return None if lo is None or hi is None else hi - lo


def _classify(hits: list[tuple[float, float, float, float]], width: float, length: float,
              gate: float) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Edge hits (x, u, s_x, s_u) in the prior's panel frame (position, and the sweep's
    outward direction there) sorted onto the rectangle's sides.

    The outward direction says which side of a pair: a sweep leaving the (convex) panel
    towards +u leaves through the top, towards −x through the left, whatever the shift. Of
    the two sides its components point to (mostly along u: bottom/top first; a sweep leaving
    obliquely through a side edge: the side), the one nearer the rectangle [0, W] × [0, L]
    moved by the current shift is taken, when within ``gate`` (m); three rounds, the gate
    shrinking to 3 cm as the shift settles. Returns the x of side hits (left, right) and the
    u of end hits (bottom, top), of the last round and of the first (the wide gate: a panel
    of another size than the mission's still has both its edges there)."""
    dx = du = 0.0
    out: dict[str, list[float]] = {"left": [], "right": [], "bottom": [], "top": []}
    first = out
    for g in (gate, max(0.05, gate / 3), 0.03):
        out = {"left": [], "right": [], "bottom": [], "top": []}
        for x, u, sx, su in hits:
            xl, ul = x - dx, u - du
            cu = min(max(ul, 0.0), length)
            cx = min(max(xl, 0.0), width)
            side = "right" if sx > 0 else "left"
            end = "top" if su > 0 else "bottom"
            d_side = math.hypot(xl - (width if sx > 0 else 0.0), ul - cu)
            d_end = math.hypot(ul - (length if su > 0 else 0.0), xl - cx)
            # prefer the side the sweep mostly moved across; the other only if clearly nearer
            major, minor = ((side, d_side), (end, d_end)) if abs(sx) >= abs(su) else \
                ((end, d_end), (side, d_side))
            pick = minor if minor[1] < 0.5 * major[1] else major
            if pick[1] <= g:
                out[pick[0]].append(x if pick[0] in ("left", "right") else u)
        if g == gate:
            first = out
        dx = _shift(out["left"], out["right"], width)
        du = _shift(out["bottom"], out["top"], length)
    return out, first


def refusal(est: PanelEstimate | None, prior: PriorPose,
            limits: FitLimits | None = None) -> str | None:
    """Why ``est`` is too poor to clean on, or None: the first of no plane found, too few
    points, too large a residual, a side or end edge not found, a measured width or length
    off the mission's, a tilt, azimuth or position beyond the stated uncertainty."""
    lim = limits or FitLimits()
    if est is None:
        return "no plane found where the mission puts the panel (within its stated uncertainty)"
    if est.points < lim.min_points:
        return f"only {est.points} points on the plane (at least {lim.min_points})"
    if est.rms_m > lim.max_rms_m:
        return (f"plane residual {est.rms_m * 1000:.1f} mm RMS (at most "
                f"{lim.max_rms_m * 1000:g} mm)")
    if lim.need_side and not (est.edges.get("left") or est.edges.get("right")):
        return "no side edge found (the cross-slope position is unknown)"
    if lim.need_end and not (est.edges.get("bottom") or est.edges.get("top")):
        return "no bottom or top edge found (the position up the slope is unknown)"
    for what, got, want in (("width", est.width_m, prior.width_m),
                            ("length", est.length_m, prior.length_m)):
        if got is not None and abs(got - want) > lim.size_tol_m:
            return (f"measured {what} {got:.3f} m between its edges, the mission says "
                    f"{want:.3f} m (tolerance {lim.size_tol_m * 1000:g} mm)")
    dt = abs(est.tilt_rad - prior.tilt_rad)
    if dt > lim.margin * prior.tilt_unc_rad + math.radians(2.0):
        return (f"tilt {math.degrees(est.tilt_rad):.1f}° is {math.degrees(dt):.1f}° from the "
                f"mission's, beyond its stated ±{math.degrees(prior.tilt_unc_rad):g}°")
    da = abs(float(wrap_pi(est.azimuth_rad - prior.azimuth_rad)))
    if not est.flat and da > lim.margin * prior.azimuth_unc_rad + math.radians(2.0):
        return (f"azimuth {math.degrees(est.azimuth_rad):.1f}° is {math.degrees(da):.1f}° from "
                f"the mission's, beyond its stated ±{math.degrees(prior.azimuth_unc_rad):g}°")
    dp = float(np.linalg.norm(est.corner_ned - np.asarray(prior.corner_ned, float)))
    if dp > lim.margin * prior.position_m + 0.02:
        return (f"corner {dp:.3f} m from the mission's, beyond its stated "
                f"±{prior.position_m:g} m")
    return None


def plane_errors(est: PanelEstimate, corner_ned: ArrayLike, azimuth_rad: float,
                 tilt_rad: float, width_m: float, length_m: float) -> dict[str, float]:
    """The estimate against a true pose (simulator, tests): ``offset_m`` the estimated plane's
    distance from the true one along the true normal at the true centre (signed), ``tilt_deg``
    the slope error |α_est − α|, ``normal_deg`` the angle between the normals,
    ``azimuth_deg`` the bearing error, ``corner_m`` the corner's distance (3-D),
    ``along_m`` / ``across_m`` its error up the slope / along X_S."""
    X, U, N = panel_surface_axes_ned(azimuth_rad, tilt_rad)
    c = np.asarray(corner_ned, float)
    centre = c + 0.5 * width_m * X + 0.5 * length_m * U
    den = float(N @ est.plane.normal)
    off = float(((est.plane.point - centre) @ est.plane.normal) / den)
    dc = est.corner_ned - c
    return {"offset_m": off,
            "tilt_deg": math.degrees(abs(est.tilt_rad - tilt_rad)),
            "normal_deg": math.degrees(math.acos(min(1.0, abs(den)))),
            "azimuth_deg": math.degrees(abs(float(wrap_pi(est.azimuth_rad - azimuth_rad)))),
            "corner_m": float(np.linalg.norm(dc)),
            "along_m": float(dc @ U), "across_m": float(dc @ X)}


def pose_errors(corner_ned: ArrayLike, azimuth_rad: float, tilt_rad: float,
                true_corner_ned: ArrayLike, true_azimuth_rad: float, true_tilt_rad: float,
                width_m: float, length_m: float) -> dict[str, float]:
    """:func:`plane_errors` of an estimated *pose* (corner NED m, azimuth and tilt rad: the
    plane through the corner with that pose's normal) against the true one (same keys)."""
    c = np.asarray(corner_ned, float).reshape(3)
    n = panel_surface_axes_ned(float(azimuth_rad), float(tilt_rad))[2]
    est = PanelEstimate(corner_ned=c, azimuth_rad=float(azimuth_rad), tilt_rad=float(tilt_rad),
                        plane=PlaneFit(normal=n, point=c, inliers=np.ones(1, bool), rms_m=0.0))
    return plane_errors(est, true_corner_ned, true_azimuth_rad, true_tilt_rad, width_m,
                        length_m)
