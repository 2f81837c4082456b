"""The cleaning planner: from panel poses to hover points, strokes and timed set-points.

Paper section IV-A4 (eqs 15-19, Fig. 10), completed where the paper leaves things open:

1. **Strokes** (17): n = ⌈W_S/W_b⌉ strokes at x_i across the width, the overlap W_e spread over
   the gaps (with ``cleaning.min_overlap_m`` = o the strip W_S + o, so neighbours overlap by at
   least o and a cross-track hover error up to o/2 leaves no stripe: ``mission.panels``);
   the brush point travels u ∈ [d_n/2 − e, L_S − d_n/2 + e] up the slope (e =
   ``cleaning.end_overrun_m``, auto 40 mm: the brush overhangs the bottom and top edges so an
   along-track hover error leaves no unbrushed band there); odd strokes up, even
   strokes down (counted over the whole panel, so the arm path is continuous).
2. **Brush path in the arm plane** (19): with the drone at (x_i, Δp_y, Δp_z) in F_S and heading
   ψ = ψ_S + π/2, every stroke of a segment maps to the *same* straight line in F_M: direction
   (c_α, −s_α) (z down), length ℓ. It is solved by A's IK with one configuration kept along the
   whole line (continuity is checked). The target ψ_n = −α_S (MODEL-NOTES 13) cannot be held:
   two joints fix the brush point, so **the position is kept exact and the orientation error is
   reported** (``max_tilt_error_deg``) and bounded by ``cleaning.max_brush_tilt_deg``. The paper
   gets ψ_n by making α_n a joint (section IV-A1); the arm we build has a rigid brush.
3. **Hover offsets** (``auto``): the paper's Δp_y, Δp_z "to be determined". A signed-distance
   field of W_c (W_c = A1 ∩ A2 ∩ A3 minus the high-torque region, mission CoG bounds) is
   rasterised in F_M once per airframe (:data:`GRID_STEP_M` cells, per IK configuration). For a
   slope α the field is resampled in line-aligned coordinates, and a sliding-window minimum over
   the stroke length gives, for every start point, the smallest distance of the stroke to W_c's
   boundary; the start with the largest such margin whose brush stays within the tilt tolerance
   is chosen. Δp follows from the start point by (19).
4. **Segments**: the longest stroke one hover point can sweep at slope α (longest run of feasible
   cells along the slope direction) sets K = ⌈(L_S − d_n)/ℓ_max⌉ segments along the length, each
   with its own hover point shifted up the slope; a panel where no stroke of
   :data:`MIN_SEGMENT_M` fits is reported with the reason and the rest of the mission plans.
5. **Time scaling**: along the line, joint speeds |q̇_i| ≤ servo speed, joint accelerations
   ≤ servo accel, slider |ḋ_c| ≤ ``slider_speed_fraction`` × the no-load top speed
   (airframe.slider.max_speed_m_s, 13.4 mm/s: "On-During", the slider follows the arm), the CoG
   bound *during* the motion (a slider that lags its set-point by ``slider_lag_s`` shifts the CoG
   by (∂p̄_x/∂d_c)·τ·ḋ_c, which must stay inside [ε_l, ε_u]), and the requested stroke speed.
   A forward/backward pass over the path gives the time-optimal speed profile under these
   bounds; the down stroke is its time reverse (symmetric limits).
6. **Route**: nearest neighbour from the origin, then 2-opt; transit at the transit altitude and
   every panel approached from straight above its first hover point.

Everything is batched over panels (one IK call, one mask call, one time-scaling pass per chunk of
panels); :func:`plan_mission` accepts a progress callback ``progress(done, total)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import IO

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from mission import fieldcache
from mission.airframe import Airframe
from mission.cog import cog_shift_x, hexacopter_centre, static_law
from mission.geodesy import ned_to_geodetic
from mission.kinematics import IK_LABELS, PAPER_BRANCH, inverse_kinematics
from mission.loader import Cleaning, Mission, Panel
from mission.panels import (
    hover_offsets_from_brush,
    panel_axes_ned,
    stroke_x,
    yaw_over_panel,
)
from mission.plan_io import PanelPlan, PanelPose, Plan, PlanWriter, Segment, Stroke, Waypoint
from mission.workspace import workspace_masks

__all__ = [
    "GRID_STEP_M",
    "MIN_SEGMENT_M",
    "N_SAMPLES",
    "SETTLE_S",
    "L_x_star",
    "PlanOutline",
    "RouteStop",
    "WorkspaceField",
    "iter_panel_plans",
    "plan_mission",
    "plan_route",
    "route_order",
    "stream_plan",
    "time_scale",
    "workspace_field",
]

GRID_STEP_M = 0.005
"""Cell size of the rasterised W_c in F_M, m (margins are reported to this resolution)."""
_GRID_X = (-0.45, 1.10)
_GRID_Z = (-0.35, 1.10)
N_SAMPLES = 41
"""Set-points per stroke (uniform in path length; the executor interpolates in time)."""
MIN_SEGMENT_M = 0.05
"""Shortest useful brush travel per hover point, m; below it a panel is reported uncleanable."""
SETTLE_S = 1.0
"""Time the hexacopter needs to settle after a sideways step before the next stroke, s."""
_TILT_BIN = math.radians(0.25)
_ROT_CACHE = 128
_CHUNK = 1024


def L_x_star(af: Airframe) -> float:
    """Reference horizontal length L_x* = −R1 c_φ1 + L1 + L3 (section VI), m: 58.48 cm."""
    return -af.base.R1_m * math.cos(math.radians(af.base.phi1_deg)) + af.arm.L1_m + af.arm.L3_m


# ---- the rasterised constrained workspace ------------------------------------------------------

@dataclass(eq=False)
class WorkspaceField:
    """W_c rasterised in F_M for one airframe and one set of CoG bounds, per IK configuration.

    ``x0, z0`` the first cell centre, ``h`` the cell size (m); ``inside`` (C, nx, nz) bool;
    ``sdf`` (C, nx, nz) signed distance to the boundary, m (positive inside); ``psi`` (C, nx, nz)
    brush angle ψ_n, rad (NaN outside); ``why`` (nx, nz) int8 the first failing constraint of
    the paper's configuration (0 inside, 1 reach, 2 A1, 3 A2, 4 A3, 5 high torque).
    ``configs`` the IK configuration indices (of kinematics.IK_CONFIGS) considered.
    """

    af: Airframe
    x0: float
    z0: float
    h: float
    inside: np.ndarray
    sdf: np.ndarray
    psi: np.ndarray
    why: np.ndarray
    configs: tuple[int, ...]

    def __post_init__(self) -> None:
        self._rot: dict[int, tuple] = {}

    def points(self) -> np.ndarray:
        """Cell centres (nx, nz, 2) in F_M, m."""
        nx, nz = self.inside.shape[1:]
        X, Z = np.meshgrid(self.x0 + self.h * np.arange(nx), self.z0 + self.h * np.arange(nz),
                           indexing="ij")
        return np.stack([X, Z], axis=-1)

    def sample(self, p: np.ndarray, c: int, what: str = "sdf") -> np.ndarray:
        """Bilinear sample of ``sdf`` (or ``psi``) of configuration slot ``c`` at p (..., 2) m."""
        arr = self.sdf[c] if what == "sdf" else np.nan_to_num(self.psi[c], nan=10.0)
        p = np.asarray(p, float)
        ij = np.stack([(p[..., 0] - self.x0) / self.h, (p[..., 1] - self.z0) / self.h])
        out = ndimage.map_coordinates(arr, ij.reshape(2, -1), order=1, mode="constant",
                                      cval=-1.0 if what == "sdf" else 10.0)
        return out.reshape(p.shape[:-1])

    def rotated(self, tilt_rad: float) -> tuple:
        """Fields resampled in stroke-aligned coordinates for slope α (cached per bin).

        Returns (alpha_bin, u0, v0, sdf_rot (C, nu, nv), err_rot (C, nu, nv)): u runs along the
        up-slope direction d = (c_α, −s_α) of F_M, v along n = (s_α, c_α); cell (i, j) is the
        point (u0 + i h) d + (v0 + j h) n; err = |ψ_n + α| (orientation error, rad).
        """
        b = round(tilt_rad / _TILT_BIN)
        if b in self._rot:
            return self._rot[b]
        a = b * _TILT_BIN
        d = np.array([math.cos(a), -math.sin(a)])
        n = np.array([math.sin(a), math.cos(a)])
        # only the bounding box of W_c matters (outside it no stroke is feasible); 3 cells pad
        pts = self.points()[self.inside.any(axis=0)]
        if len(pts) == 0:
            pts = self.points().reshape(-1, 2)
        u, v = pts @ d, pts @ n
        u0, v0 = u.min() - 3 * self.h, v.min() - 3 * self.h
        u, v = np.append(u, u.max() + 3 * self.h), np.append(v, v.max() + 3 * self.h)
        nu = int((u.max() - u0) / self.h) + 1
        nv = int((v.max() - v0) / self.h) + 1
        U, V = np.meshgrid(u0 + self.h * np.arange(nu), v0 + self.h * np.arange(nv),
                           indexing="ij")
        P = U[..., None] * d + V[..., None] * n
        sdf = np.stack([self.sample(P, c) for c in range(len(self.configs))])
        err = np.stack([np.abs(self.sample(P, c, "psi") + a) for c in range(len(self.configs))])
        out = (a, u0, v0, sdf.astype(np.float32), err.astype(np.float32))
        if len(self._rot) >= _ROT_CACHE:
            self._rot.pop(next(iter(self._rot)))      # bounded memory: drop the oldest bin
        self._rot[b] = out
        return out


@lru_cache(maxsize=8)
def _field_cached(af_json: str, bounds: tuple[float, float]) -> WorkspaceField:
    af = Airframe.model_validate_json(af_json)
    # per process the lru cache, across processes the disk (mission.fieldcache: keyed by the
    # airframe, the bounds and the mission package's source, so a hit is the same arrays)
    key = fieldcache.field_key(af_json, bounds)
    stored = fieldcache.load(key) if key is not None else None
    if stored is not None:
        try:
            return _field_from_arrays(af, bounds, stored)
        except (KeyError, ValueError):
            pass                # an entry of another layout: build it again
    fld = _build_field(af, bounds)
    if key is not None:
        fieldcache.store(key, _field_arrays(fld))
    return fld


def _field_arrays(fld: WorkspaceField) -> dict[str, np.ndarray]:
    return {"x0": np.array(fld.x0), "z0": np.array(fld.z0), "h": np.array(fld.h),
            "inside": fld.inside, "sdf": fld.sdf, "psi": fld.psi, "why": fld.why,
            "configs": np.array(fld.configs, dtype=np.int64)}


def _field_from_arrays(af: Airframe, bounds: tuple[float, float],
                       a: dict[str, np.ndarray]) -> WorkspaceField:
    configs = tuple(int(c) for c in a["configs"])
    n = len(configs)
    if not (n and a["inside"].shape[0] == n and a["sdf"].shape == a["inside"].shape
            and a["psi"].shape == a["inside"].shape and a["why"].shape == a["inside"].shape[1:]):
        raise ValueError("workspace field entry with inconsistent shapes")
    return WorkspaceField(af=_with_bounds(af, bounds), x0=float(a["x0"]), z0=float(a["z0"]),
                          h=float(a["h"]), inside=a["inside"], sdf=a["sdf"], psi=a["psi"],
                          why=a["why"], configs=configs)


def workspace_field(af: Airframe, bounds: tuple[float, float] | None = None) -> WorkspaceField:
    """The rasterised W_c of ``af`` with CoG bounds (ε_l, ε_u) m (default the airframe's)."""
    b = bounds if bounds is not None else (af.cog.eps_lower_m, af.cog.eps_upper_m)
    return _field_cached(af.model_dump_json(), (float(b[0]), float(b[1])))


def _with_bounds(af: Airframe, bounds: tuple[float, float]) -> Airframe:
    if (af.cog.eps_lower_m, af.cog.eps_upper_m) == bounds:
        return af
    return af.model_copy(update={"cog": af.cog.model_copy(
        update={"eps_lower_m": bounds[0], "eps_upper_m": bounds[1]})})


def _build_field(af: Airframe, bounds: tuple[float, float]) -> WorkspaceField:
    afb = _with_bounds(af, bounds)
    h = GRID_STEP_M
    xs = np.arange(_GRID_X[0], _GRID_X[1] + h / 2, h)
    zs = np.arange(_GRID_Z[0], _GRID_Z[1] + h / 2, h)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    P = np.stack([X, Z], axis=-1)
    ik = inverse_kinematics(afb, P, reasons=False)
    configs = tuple(k for k in range(4) if np.any(ik.ok[..., k] & (ik.branch[..., k] == 1)))
    inside, sdf, psi = [], [], []
    why = None
    for k in configs:
        ok = ik.ok[..., k] & (ik.branch[..., k] == PAPER_BRANCH)
        qa = np.where(ok[..., None], ik.q[..., k, :2], 1.0)
        m = workspace_masks(afb, qa)
        ins = ok & m.Wc & ~m.high_torque
        inside.append(ins)
        sdf.append((ndimage.distance_transform_edt(ins) - ndimage.distance_transform_edt(~ins))
                   * h)
        psi.append(np.where(ins, ik.q[..., k, 3] + afb.alpha_n, np.nan))
        if why is None:
            why = np.select([ins, ~ok, ~m.A1, ~m.A2, ~m.A3, m.high_torque],
                            [0, 1, 2, 3, 4, 5], 1).astype(np.int8)
    return WorkspaceField(af=afb, x0=float(xs[0]), z0=float(zs[0]), h=h,
                          inside=np.stack(inside), sdf=np.stack(sdf).astype(np.float32),
                          psi=np.stack(psi), why=why, configs=configs)


_WHY = {1: "out of the arm's reach", 2: "servo range A1", 3: "link clearance A2",
        4: "CoG bound A3", 5: "high-torque region"}


# ---- per-panel geometry decisions (hover search) ----------------------------------------------

@dataclass
class _Choice:
    ok: bool
    reason: str = ""
    K: int = 0
    ell: float = 0.0
    slot: int = 0
    p0: np.ndarray | None = None      # brush point at the start of an up stroke, F_M
    margin: float = 0.0
    tilt_err: float = 0.0


def _longest_run(mask: np.ndarray) -> np.ndarray:
    """Longest run of True along axis 0 for every column of a 2-D mask (cells)."""
    nu = mask.shape[0]
    idx = np.arange(nu)[:, None]
    last_false = np.maximum.accumulate(np.where(~mask, idx, -1), axis=0)
    return (np.where(mask, idx - last_false, 0)).max(axis=0)


def _choose(fld: WorkspaceField, panel: Panel, cl: Cleaning, d_n: float,
            cache: dict) -> _Choice:
    """Pick the segment count, IK configuration and stroke start for one panel."""
    travel = panel.length_m - d_n
    b = round(panel.tilt_rad / _TILT_BIN)
    settings = (cl.hover_offset_y_m, cl.hover_offset_z_m, cl.min_margin_m, cl.max_brush_tilt_rad,
                cl.rotor_radius_m, cl.rotor_clearance_m)
    fixed = cl.hover_offset_y_m is not None or cl.hover_offset_z_m is not None
    # per tilt bin: the feasible cells and the longest stroke one hover point can sweep
    kb = ("bin", b, *settings)
    if kb not in cache:
        a, u0, v0, sdf, err = fld.rotated(panel.tilt_rad)
        m_min, tol = cl.min_margin_m, cl.max_brush_tilt_rad
        feas = (sdf >= m_min) & (err <= tol)
        j_min = _rotor_row(fld, a, v0, cl)
        feas[:, :, :j_min] = False
        runs = np.array([_longest_run(feas[c]).max(initial=0) for c in range(feas.shape[0])])
        ell_max = (runs.max() - 1) * fld.h if runs.max() > 0 else -1.0
        reason = ("" if ell_max >= MIN_SEGMENT_M - 1e-9 else
                  _infeasible_reason(fld, sdf, err, a, m_min, tol, ell_max, j_min))
        cache[kb] = (ell_max, j_min, reason)
    ell_max, j_min, reason = cache[kb]
    if reason:
        return _Choice(False, reason)
    # the auto search depends only on the window length in cells: panels of one tilt bin whose
    # segments span the same number of cells share it (their own ℓ is used for the path, and
    # every plan is re-checked exactly afterwards); fixed offsets sample the exact line
    K0 = max(1, math.ceil(travel / ell_max - 1e-9))
    key = (("fixed", b, round(travel * 2000)) if fixed else
           ("auto", b, K0, math.ceil(travel / K0 / fld.h) + 1)) + settings
    if key in cache:
        ch = cache[key]
        return replace(ch, ell=travel / ch.K) if ch.ok else ch
    a, u0, v0, sdf, err = fld.rotated(panel.tilt_rad)
    h = fld.h
    m_min, tol = cl.min_margin_m, cl.max_brush_tilt_rad
    K = K0
    best: _Choice | None = None
    for K_try in range(K, K + (12 if fixed else 3)):
        ell = travel / K_try
        w = math.ceil(ell / h) + 1
        cand = _best_start(fld, sdf, err, a, u0, v0, w, ell, panel, cl, d_n, m_min, tol,
                           j_min)
        if cand is not None:
            best = _Choice(True, K=K_try, ell=ell, slot=cand[0], p0=cand[1], margin=cand[2],
                           tilt_err=cand[3])
            break
    if best is None:
        if fixed:
            reason = (f"no stroke keeps inside W_c (margin {m_min * 1000:g} mm, brush within "
                      f"{math.degrees(tol):g}° of the slope) from the given hover offsets "
                      f"(Δp_y, Δp_z) = ({_fmt(cl.hover_offset_y_m)}, "
                      f"{_fmt(cl.hover_offset_z_m)}) m; try auto")
        else:
            reason = "no hover point fits the strokes inside W_c"
        best = _Choice(False, reason)
    cache[key] = best
    return best


def _fmt(v: float | None) -> str:
    return "auto" if v is None else f"{v:g}"


def _rotor_row(fld: WorkspaceField, a: float, v0: float, cl: Cleaning) -> int:
    """First v row (of :meth:`WorkspaceField.rotated`) whose stroke keeps the rotors clear.

    A stroke is parallel to the panel, so the hexacopter's height above the panel plane is the
    same all along it: (p_n^M − p_B^M)·n with n = (s_α, c_α) (the brush's offset below the drone
    measured normal to the slope). The rotor disc of radius r reaches r c_α... forward over the
    rising plane, so it clears the panel by ``rotor_clearance_m`` (vertically) when that offset is
    ≥ r s_α + clearance·c_α (conservative: the plane is taken as unbounded).
    """
    n = np.array([math.sin(a), math.cos(a)])
    v_req = (cl.rotor_radius_m * math.sin(a) + cl.rotor_clearance_m * math.cos(a)
             + float(hexacopter_centre(fld.af) @ n))
    return max(0, math.ceil((v_req - v0) / fld.h - 1e-9))


def _best_start(fld, sdf, err, a, u0, v0, w, ell, panel, cl, d_n, m_min, tol, j_min):
    """Best (slot, p0, margin, tilt error) over the start points allowed by the offsets."""
    h = fld.h
    d = np.array([math.cos(a), -math.sin(a)])
    n = np.array([math.sin(a), math.cos(a)])
    best = None
    if cl.hover_offset_y_m is None and cl.hover_offset_z_m is None:
        for c in range(sdf.shape[0]):
            mins = _window(sdf[c], w, np.minimum)
            maxe = _window(err[c], w, np.maximum)
            ok = (mins >= m_min) & (maxe <= tol)
            ok[:, :j_min] = False
            if not ok.any():
                continue
            score = np.where(ok, mins - 1e-3 * maxe, -np.inf)
            i, j = np.unravel_index(np.argmax(score), score.shape)
            if best is None or mins[i, j] > best[2]:
                p0 = (u0 + i * h) * d + (v0 + j * h) * n
                best = (c, p0, float(mins[i, j]), float(maxe[i, j]))
        return best
    # one or both offsets fixed: candidates on a line (or one point) of start points, sampled
    # directly in F_M (the first segment starts at u = d_n/2)
    centre = hexacopter_centre(fld.af)
    u_a = d_n / 2
    ca, sa = math.cos(panel.tilt_rad), math.sin(panel.tilt_rad)
    span = np.arange(-1.5, 1.5 + h / 2, h)
    dy = np.full_like(span, cl.hover_offset_y_m) if cl.hover_offset_y_m is not None else span
    dz = np.full_like(span, cl.hover_offset_z_m) if cl.hover_offset_z_m is not None else span
    if cl.hover_offset_y_m is not None and cl.hover_offset_z_m is not None:
        dy, dz = dy[:1], dz[:1]
    # brush in body: (u c − Δp_y, Δp_z − u s) -> F_M: + centre (19 with MODEL-NOTES 13)
    p0 = np.stack([u_a * ca - dy, dz - u_a * sa], axis=-1) + centre
    s = np.linspace(0.0, 1.0, max(w, 2))
    line = p0[:, None, :] + (s[:, None] * ell)[None] * np.array([ca, -sa])
    v_ok = (p0 @ n) >= v0 + j_min * h - 1e-9
    for c in range(sdf.shape[0]):
        m = fld.sample(line, c).min(axis=1)
        e = np.abs(fld.sample(line, c, "psi") + panel.tilt_rad).max(axis=1)
        ok = (m >= m_min) & (e <= tol) & v_ok
        if not ok.any():
            continue
        k = int(np.argmax(np.where(ok, m, -np.inf)))
        if best is None or m[k] > best[2]:
            best = (c, p0[k], float(m[k]), float(e[k]))
    return best


def _window(arr: np.ndarray, w: int, op) -> np.ndarray:
    """op-reduction over windows [i, i + w) along axis 0; out-of-range windows are excluded."""
    nu = arr.shape[0]
    if w > nu:
        return np.full((1, arr.shape[1]), -np.inf if op is np.minimum else np.inf)
    # doubling: reduce windows of length 1, 2, 4, ... then combine two overlapping windows
    k = 1
    acc = arr
    while 2 * k <= w:
        acc = op(acc[:-k], acc[k:])
        k *= 2
    out = op(acc[: nu - w + 1], acc[w - k: w - k + nu - w + 1])
    return out


def _infeasible_reason(fld, sdf, err, a, m_min, tol, ell_max, j_min) -> str:
    deg = math.degrees(a)
    inside = sdf >= m_min
    if not inside.any():
        return "W_c is empty for this airframe and these CoG bounds"
    if not inside[:, :, j_min:].any():
        return (f"on a {deg:.1f}° slope no brush point inside W_c keeps the rotors "
                "clear of the panel")
    inside[:, :, :j_min] = False
    if not (inside & (err <= tol)).any():
        best = float(np.min(np.where(inside, err, np.inf)))
        return (f"no arm pose inside W_c holds the brush within {math.degrees(tol):g}° of a "
                f"{deg:.1f}° slope (closest {math.degrees(best):.1f}°)")
    return (f"one hover point sweeps at most {max(ell_max, 0) * 1000:.0f} mm along a {deg:.1f}° "
            f"slope inside W_c with the brush within {math.degrees(tol):g}° of it (needs "
            f"{MIN_SEGMENT_M * 1000:.0f} mm; a larger cleaning.max_brush_tilt_deg may help)")


# ---- time scaling (pure numpy) -----------------------------------------------------------------

def time_scale(du: np.ndarray, q: np.ndarray, d: np.ndarray, room: np.ndarray,
               dshift_dd: np.ndarray, *, omega_max: float, alpha_max: float, v_slider: float,
               lag_s: float, v_stroke: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Time-optimal timing of paths sampled uniformly in path length (section IV-B, "On-During").

    ``du`` (P,) sample spacing along each path, m; ``q`` (P, N, 2) joint angles rad; ``d``
    (P, N) slider set-point m; ``room`` (P, N) m the smallest distance of the static CoG offset
    to ε_l or ε_u; ``dshift_dd`` (P, N) ∂(p̄_x − x_M)/∂d_c (dimensionless, about −m_c/m_T).
    Bounds: |q̇_i| ≤ ``omega_max`` rad/s, |q̈_i| = |q_i' ü + q_i'' u̇²| ≤ ``alpha_max`` rad/s²
    (half of it for each term),
    |ḋ_c| ≤ ``v_slider`` m/s, |dshift_dd|·``lag_s``·|ḋ_c| ≤ room (a slider lagging by lag_s keeps
    the CoG inside A3), path speed ≤ ``v_stroke`` m/s. Returns (t (P, N) s, path speed (P, N) m/s)
    from rest to rest.
    """
    P, N = d.shape
    # per-segment slopes (one-sided: a slider that saturates has a kink the central difference
    # would smooth away); a sample's speed is bounded by both of its segments, so the mean speed
    # over every segment respects the bound as well
    dq = np.diff(q, axis=1) / du[:, None, None]                     # (P, N-1, 2)
    dd = np.diff(d, axis=1) / du[:, None]                           # (P, N-1)
    big = 1e9
    with np.errstate(divide="ignore", invalid="ignore"):
        qn = np.abs(dq).max(axis=-1)
        seg = np.where(qn > 0, omega_max / qn, big)
        seg = np.minimum(seg, np.where(np.abs(dd) > 0, v_slider / np.abs(dd), big))
        room_seg = np.maximum(np.minimum(room[:, 1:], room[:, :-1]), 1e-6)
        k_seg = np.maximum(np.abs(dshift_dd[:, 1:]), np.abs(dshift_dd[:, :-1]))
        lag = k_seg * np.abs(dd) * lag_s
        seg = np.minimum(seg, np.where(lag > 0, room_seg / lag, big))
        # q̈ = q' ü + q'' u̇²: half the acceleration budget for the path acceleration ü, half
        # for the curvature term, which becomes a speed bound u̇ ≤ √(α/2 / |q''|)
        acc_seg = np.where(qn > 0, 0.5 * alpha_max / qn, big)
        q2 = np.zeros_like(q)
        q2[:, 1:-1] = (q[:, 2:] - 2 * q[:, 1:-1] + q[:, :-2]) / du[:, None, None] ** 2
        q2n = np.abs(q2).max(axis=-1)
        q2seg = np.maximum(q2n[:, 1:], q2n[:, :-1])
        seg = np.minimum(seg, np.where(q2seg > 0, np.sqrt(0.5 * alpha_max / q2seg), big))
    if v_stroke is not None:
        seg = np.minimum(seg, v_stroke)
    v = np.empty((P, N))
    v[:, 1:-1] = np.minimum(seg[:, 1:], seg[:, :-1])
    acc = np.empty((P, N))
    acc[:, 1:-1] = np.minimum(acc_seg[:, 1:], acc_seg[:, :-1])
    acc[:, 0], acc[:, -1] = acc_seg[:, 0], acc_seg[:, -1]
    v[:, 0] = 0.0
    v[:, -1] = 0.0
    # forward (accelerate) and backward (brake) passes: v_{j+1}² ≤ v_j² + 2 a Δu
    for j in range(N - 1):
        a = np.minimum(acc[:, j], acc[:, j + 1])
        v[:, j + 1] = np.minimum(v[:, j + 1], np.sqrt(v[:, j] ** 2 + 2 * a * du))
    for j in range(N - 1, 0, -1):
        a = np.minimum(acc[:, j], acc[:, j - 1])
        v[:, j - 1] = np.minimum(v[:, j - 1], np.sqrt(v[:, j] ** 2 + 2 * a * du))
    vm = v[:, 1:] + v[:, :-1]
    dt = 2 * du[:, None] / np.maximum(vm, 1e-12)
    t = np.concatenate([np.zeros((P, 1)), np.cumsum(dt, axis=1)], axis=1)
    return t, v


# ---- route (pure numpy) ------------------------------------------------------------------------

def route_order(points: np.ndarray, start: np.ndarray | None = None,
                max_sweeps: int = 4) -> np.ndarray:
    """Visiting order of ``points`` (M, 2) m: nearest neighbour from ``start`` (default the
    origin), then 2-opt on the closed tour start → points → start. Returns indices (M,)."""
    pts = np.asarray(points, float).reshape(-1, 2)
    M = len(pts)
    if M <= 1:
        return np.arange(M)
    s = np.zeros(2) if start is None else np.asarray(start, float)
    left = np.ones(M, bool)
    order = np.empty(M, int)
    tree = cKDTree(pts)
    cur = s
    kq = min(M, 16)
    for k in range(M):
        # nearest unvisited: a few nearest from the k-d tree, brute force if all are visited
        _, cand = tree.query(cur, k=kq)
        cand = np.atleast_1d(cand)
        free = cand[left[cand]]
        if free.size:
            i = int(free[0])
        else:
            rest = np.flatnonzero(left)
            i = int(rest[np.argmin(np.hypot(*(pts[rest] - cur).T))])
        order[k], left[i] = i, False
        cur = pts[i]
    tour = np.vstack([s, pts[order], s])
    X, Y = tour[:, 0].copy(), tour[:, 1].copy()
    idx = np.concatenate([[-1], order, [-1]])
    window = M if M <= 2000 else 300
    n = len(X)
    for _ in range(max_sweeps):
        improved = False
        for i in range(1, n - 2):
            hi = min(n - 1, i + window)
            # reverse tour[i..j]: edges (i-1, i) + (j, j+1) -> (i-1, j) + (i, j+1)
            cx, cy, ex, ey = X[i + 1:hi], Y[i + 1:hi], X[i + 2:hi + 1], Y[i + 2:hi + 1]
            ax_, ay_, bx, by = X[i - 1], Y[i - 1], X[i], Y[i]
            gain = (math.hypot(ax_ - bx, ay_ - by) + np.hypot(cx - ex, cy - ey)
                    - np.hypot(ax_ - cx, ay_ - cy) - np.hypot(bx - ex, by - ey))
            if gain.size == 0:
                continue
            k = int(np.argmax(gain))
            if gain[k] > 1e-9:
                jj = i + 1 + k
                X[i:jj + 1] = X[i:jj + 1][::-1].copy()
                Y[i:jj + 1] = Y[i:jj + 1][::-1].copy()
                idx[i:jj + 1] = idx[i:jj + 1][::-1].copy()
                improved = True
        if not improved:
            break
    return idx[1:-1]


# ---- the planner -------------------------------------------------------------------------------

ProgressFn = Callable[[int, int], None]


def plan_mission(mission: Mission, progress: ProgressFn | None = None,
                 chunk: int = _CHUNK) -> Plan:
    """Plan every panel of ``mission`` (eqs 15-19 plus segments, timing and route); see the
    module docstring. Uncleanable panels come back with ``feasible=False`` and the reason.

    ``progress(done, total)`` is called after each chunk of panels.
    """
    out = [pp for part in iter_panel_plans(mission, progress, chunk) for pp in part]
    plan = Plan(mission=mission.name, origin=tuple(mission.origin),
                airframe=mission.airframe.name, transit_alt_m=mission.cleaning.transit_alt_m,
                panels=out, settings=_settings(mission.cleaning))
    plan.route, plan.waypoints, plan.duration_s = plan_route(
        mission, [RouteStop.of(pp) for pp in out if pp.feasible])
    return plan


def iter_panel_plans(mission: Mission, progress: ProgressFn | None = None,
                     chunk: int = _CHUNK) -> Iterator[list[PanelPlan]]:
    """The panels' plans, ``chunk`` at a time in the mission's order (what
    :func:`plan_mission` collects; a caller that writes and drops each chunk never holds the
    farm's plan whole). ``progress(done, total)`` after each chunk."""
    fld = workspace_field(mission.airframe, mission.cleaning.cog_bounds_m)
    cache: dict = {}
    total = len(mission.panels)
    for c0 in range(0, total, chunk):
        part = _plan_chunk(mission, fld, mission.panels[c0:c0 + chunk], cache)
        if progress is not None:
            progress(min(c0 + chunk, total), total)
        yield part


@dataclass(frozen=True)
class RouteStop:
    """What the route needs of a cleanable panel: its id, the first and last hover points
    (mission NED, m), its yaw (rad) and its cleaning time (s)."""

    id: str
    first_ned_m: np.ndarray
    last_ned_m: np.ndarray
    yaw_rad: float
    duration_s: float

    @classmethod
    def of(cls, pp: PanelPlan) -> RouteStop:
        """The stop of a feasible panel's plan."""
        return cls(pp.id, pp.segments[0].strokes[0].hover_ned_m, pp.strokes[-1].hover_ned_m,
                   pp.segments[0].yaw_rad, float(pp.duration_s))


@dataclass
class PlanOutline:
    """What :func:`stream_plan` keeps of a plan it wrote: the route, the counts, and the
    first ``keep`` panels' plans (for a table)."""

    mission: str
    airframe: str
    route: list[str]
    waypoints: list[Waypoint]
    duration_s: float
    n_panels: int
    n_feasible: int
    first_panels: list[PanelPlan]


def stream_plan(mission: Mission, out: IO[str] | None, progress: ProgressFn | None = None,
                chunk: int = _CHUNK, keep: int = 60) -> PlanOutline:
    """Plan ``mission`` and write its JSON to ``out`` (None: nowhere) chunk by chunk
    (:class:`mission.plan_io.PlanWriter`): the same text as ``plan_mission(mission).to_json()``,
    but no more than one chunk of panels, the route's stops and ``keep`` panels in memory."""
    cl = mission.cleaning
    writer = None if out is None else PlanWriter(out, Plan(
        mission=mission.name, origin=tuple(mission.origin), airframe=mission.airframe.name,
        transit_alt_m=cl.transit_alt_m, panels=[], settings=_settings(cl)).head())
    stops: list[RouteStop] = []
    first: list[PanelPlan] = []
    n = 0
    for part in iter_panel_plans(mission, progress, chunk):
        if writer is not None:
            writer.add(part)
        stops += [RouteStop.of(pp) for pp in part if pp.feasible]
        first += part[:max(0, keep - len(first))]
        n += len(part)
    route, waypoints, duration = plan_route(mission, stops)
    if writer is not None:
        writer.close(route, waypoints, duration)
    return PlanOutline(mission.name, mission.airframe.name, route, waypoints, duration, n,
                       len(stops), first)


def _stroke_patch(af, cl: Cleaning) -> float:
    """The brush length the stroke ends are laid out with, m: d_n less the overrun at both
    ends, so the brush point travels u ∈ [d_n/2 − e, L_S − d_n/2 + e]."""
    return af.brush.d_n_m - 2 * cl.end_overrun_m


def _settings(cl: Cleaning) -> dict:
    return {"brush_width_m": cl.brush_width_m, "passes": cl.passes,
            "stroke_speed_m_s": cl.stroke_speed_m_s, "end_overrun_m": cl.end_overrun_m,
            "hover_offset_y_m": cl.hover_offset_y_m,
            "hover_offset_z_m": cl.hover_offset_z_m, "cog_bounds_m": list(cl.cog_bounds_m),
            "max_brush_tilt_deg": math.degrees(cl.max_brush_tilt_rad),
            "min_margin_m": cl.min_margin_m, "slider_speed_fraction": cl.slider_speed_fraction,
            "slider_lag_s": cl.slider_lag_s, "lateral_speed_m_s": cl.lateral_speed_m_s,
            "transit_speed_m_s": cl.transit_speed_m_s, "grid_step_m": GRID_STEP_M,
            "samples_per_stroke": N_SAMPLES}


def _pose(panel: Panel) -> PanelPose:
    """The panel's pose as the plan carries it (the executor presses along its normal)."""
    return PanelPose(corner_ned_m=np.asarray(panel.corner_ned_m, dtype=float).copy(),
                     azimuth_rad=float(panel.azimuth_rad), tilt_rad=float(panel.tilt_rad),
                     width_m=float(panel.width_m), length_m=float(panel.length_m))


def _plan_chunk(mission: Mission, fld: WorkspaceField, panels: list[Panel],
                cache: dict) -> list[PanelPlan]:
    af, cl = fld.af, mission.cleaning
    d_n = _stroke_patch(af, cl)
    choices = [_choose(fld, p, cl, d_n, cache) for p in panels]
    good = [i for i, ch in enumerate(choices) if ch.ok]
    result: list[PanelPlan | None] = [None] * len(panels)
    for i, ch in enumerate(choices):
        if not ch.ok:
            result[i] = PanelPlan(id=panels[i].id, feasible=False, pose=_pose(panels[i]),
                                  reason=ch.reason)
    if good:
        _plan_feasible(mission, fld, [panels[i] for i in good], [choices[i] for i in good],
                       result, good)
    return [r for r in result if r is not None]


def _plan_feasible(mission, fld, panels, choices, result, where) -> None:
    af = fld.af
    tilt = np.array([p.tilt_rad for p in panels])
    ell = np.array([c.ell for c in choices])
    p0 = np.stack([c.p0 for c in choices])
    slot = np.array([c.slot for c in choices], dtype=float)
    # The arm's motion depends only on the brush line in F_M (slope, length, start point, IK
    # configuration): panels sharing it share one IK / mask / timing computation.
    key = np.column_stack([tilt, ell, p0, slot])
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    arm = _arm_paths(fld, mission.cleaning, uniq[:, 0], uniq[:, 1], uniq[:, 2:4],
                     uniq[:, 4].astype(int))
    Lx = L_x_star(af)
    centre = hexacopter_centre(af)
    d_n = _stroke_patch(af, mission.cleaning)
    specs = []
    for i, (panel, ch) in enumerate(zip(panels, choices)):
        u = inv[i]
        if arm["fail"][u]:
            result[where[i]] = PanelPlan(id=panel.id, feasible=False, pose=_pose(panel),
                                         reason=arm["fail"][u])
            continue
        specs.append((i, _layout(mission, panel, ch, arm["line"][u], centre, d_n)))
    # one geodetic conversion for every hover point of the chunk
    if specs:
        allned = np.concatenate([sp["hov_ned"] for _, sp in specs])
        lat, lon, alt = ned_to_geodetic(allned, mission.origin)
        lla = np.stack([lat, lon, alt], axis=-1).tolist()
        k0 = 0
        for i, sp in specs:
            n_s = len(sp["hov_ned"])
            u = inv[i]
            result[where[i]] = _assemble(panels[i], choices[i], sp, lla[k0:k0 + n_s],
                                         arm["t"][u], arm["qa"][u], arm["d_c"][u],
                                         arm["shift"][u], float(arm["psi_err"][u]),
                                         float(arm["margin"][u]), arm["line"][u], Lx,
                                         arm["label"][u], mission.cleaning)
            k0 += n_s


def _arm_paths(fld: WorkspaceField, cl: Cleaning, tilt: np.ndarray, ell: np.ndarray,
               p0: np.ndarray, slot: np.ndarray) -> dict:
    """IK along each brush line (U of them), its checks against W_c, the static law and timing.

    ``tilt`` (U,) rad, ``ell`` (U,) m, ``p0`` (U, 2) the up-stroke start in F_M, ``slot`` (U,)
    the configuration slot of ``fld``. Returns arrays indexed by line: ``line`` (U, N, 2),
    ``qa`` (U, N, 2), ``d_c``, ``t``, ``shift`` (U, N), ``psi_err``, ``margin`` (U,) and ``fail``
    (U,) the reason a line cannot be used ('' when it can), ``label`` the IK configuration names.
    """
    af = fld.af
    U, N = len(tilt), N_SAMPLES
    s = np.linspace(0.0, 1.0, N)
    dvec = np.stack([np.cos(tilt), -np.sin(tilt)], axis=-1)             # (U, 2) up-slope in F_M
    line = p0[:, None, :] + (s[None, :, None] * ell[:, None, None]) * dvec[:, None, :]
    ik = inverse_kinematics(af, line, reasons=False)                     # (U, N, 4, 4)
    cfg = np.array([fld.configs[c] for c in slot], dtype=int)
    qk = np.take_along_axis(ik.q, cfg[:, None, None, None], axis=2)[:, :, 0, :]
    okk = np.take_along_axis(ik.ok, cfg[:, None, None], axis=2)[:, :, 0]
    okk &= np.take_along_axis(ik.branch, cfg[:, None, None], axis=2)[:, :, 0] == PAPER_BRANCH
    qa = np.where(okk[..., None], qk[..., :2], 1.0)
    masks = workspace_masks(af, qa)
    inside = okk & masks.Wc & ~masks.high_torque
    # continuity of the kept configuration: no jump between neighbouring samples
    step = np.abs(np.diff(np.unwrap(qa, axis=1), axis=1)).max(axis=(1, 2))
    d_c = static_law(af, qa)
    shift0 = cog_shift_x(af, qa, d_c)
    dd = 1e-4
    k_shift = (cog_shift_x(af, qa, d_c + dd) - shift0) / dd
    lo, hi = cl.cog_bounds_m
    room = np.minimum(hi - shift0, shift0 - lo)
    t, _ = time_scale(ell / (N - 1), qa, d_c, room, k_shift,
                      omega_max=math.radians(af.servo.max_speed_deg_s),
                      alpha_max=math.radians(af.servo.max_accel_deg_s2),
                      v_slider=cl.slider_speed_fraction * af.slider.max_speed_m_s,
                      lag_s=cl.slider_lag_s, v_stroke=cl.stroke_speed_m_s)
    ddot = np.gradient(d_c, axis=1) / np.maximum(np.gradient(t, axis=1), 1e-12)
    shift_dyn = shift0 + k_shift * cl.slider_lag_s * ddot
    psi_err = np.abs(qk[..., 3] + af.alpha_n + tilt[:, None]).max(axis=1)
    margin = np.empty((U, N))
    for c in np.unique(slot):
        margin[slot == c] = fld.sample(line[slot == c], int(c))
    fail = []
    for i in range(U):
        if not inside[i].all():
            j = int(np.argmin(inside[i]))
            if not okk[i, j]:
                why = "IK has no solution on the kept configuration"
            else:
                why = "; ".join(name for name, bad in (
                    ("servo range A1", not masks.A1[i, j]),
                    ("link clearance A2", not masks.A2[i, j]),
                    ("CoG bound A3", not masks.A3[i, j]),
                    ("high-torque region", masks.high_torque[i, j])) if bad)
            fail.append(f"planned stroke leaves W_c at {s[j] * ell[i] * 1000:.0f} mm along it "
                        f"({why})")
        elif step[i] > 0.2:
            fail.append(f"IK configuration {IK_LABELS[cfg[i]]} jumps "
                        f"{math.degrees(step[i]):.0f}° between set-points along the stroke")
        else:
            fail.append("")
    return {"line": line, "qa": qa, "d_c": d_c, "t": t, "shift": shift_dyn,
            "psi_err": psi_err, "margin": margin.min(axis=1), "fail": fail,
            "label": [IK_LABELS[c] for c in cfg]}


def _layout(mission, panel, ch, line, centre, d_n) -> dict:
    """Stroke order, hover points (NED) and brush paths in F_S of one panel (vectorised)."""
    cl = mission.cleaning
    K, ell = ch.K, ch.ell
    xs = stroke_x(panel.width_m, cl.brush_width_m, cl.min_overlap_m)
    ca, sa = math.cos(panel.tilt_rad), math.sin(panel.tilt_rad)
    u_seg0 = d_n / 2
    dp0 = hover_offsets_from_brush(line[0], u_seg0, panel.tilt_rad, centre)   # (Δp_y, Δp_z)
    # serpentine across the width, segment after segment up the slope; each stroke line is
    # brushed `passes` times; directions alternate over the whole panel (odd up, even down)
    seg = np.repeat(np.arange(K), len(xs) * cl.passes)
    xo = np.concatenate([(xs if k % 2 == 0 else xs[::-1]) for k in range(K)])
    x = np.repeat(xo, cl.passes)
    is_up = np.arange(len(x)) % 2 == 0
    shift = seg * ell
    hov_S = np.stack([x, dp0[0] + shift * ca, dp0[1] + shift * sa], axis=-1)
    hov_ned = panel.corner_ned_m + hov_S @ panel_axes_ned(panel.azimuth_rad)
    s = np.linspace(0.0, 1.0, N_SAMPLES)
    # brush y_S along the up and the down strokes of each segment (shared by its strokes)
    y_up = (u_seg0 + np.arange(K)[:, None] * ell + s * ell) * ca
    return {"seg": seg, "x": x, "is_up": is_up, "hov_ned": hov_ned, "y_up": y_up,
            "y_down": y_up[:, ::-1], "dp0": dp0, "u0": u_seg0, "ca": ca, "sa": sa}


def _assemble(panel, ch, sp, lla, t, qa, d_c, shift, tilt_err, margin, line, Lx, label,
              cl: Cleaning) -> PanelPlan:
    K, ell = ch.K, ch.ell
    ca, sa, dp0 = sp["ca"], sp["sa"], sp["dp0"]
    yaw = float(yaw_over_panel(panel.azimuth_rad))
    T = float(t[-1])
    # arrays shared by every up stroke; down strokes are their time reverse
    up = (t, qa, d_c, shift)
    down = (T - t[::-1], qa[::-1], d_c[::-1], shift[::-1])
    segs = []
    for k in range(K):
        u_a = sp["u0"] + k * ell
        segs.append(Segment(index=k, u_range_m=(float(u_a), float(u_a + ell)),
                            hover_offset_m=(float(dp0[0] + k * ell * ca),
                                            float(dp0[1] + k * ell * sa)),
                            hover_ned_m=sp["hov_ned"][0], hover_lla=(0.0, 0.0, 0.0),
                            yaw_rad=yaw))
    seg_of, xs, ups, hov = sp["seg"].tolist(), sp["x"].tolist(), sp["is_up"].tolist(), \
        sp["hov_ned"]
    # one y_S array per segment and direction, shared by its strokes (as t, q_a, ... are)
    y_up, y_down = list(sp["y_up"]), list(sp["y_down"])
    for j in range(len(xs)):
        tt, qq, dd, sh = up if ups[j] else down
        k = seg_of[j]
        st = Stroke(index=j, direction="up" if ups[j] else "down", x_S_m=xs[j],
                    hover_ned_m=hov[j], hover_lla=tuple(lla[j]), t=tt, q_a=qq, d_c=dd,
                    y_S_m=y_up[k] if ups[j] else y_down[k], cog_shift_m=sh, duration_s=T)
        sg = segs[seg_of[j]]
        if not sg.strokes:
            sg.hover_ned_m, sg.hover_lla = st.hover_ned_m, st.hover_lla
        sg.strokes.append(st)
    # duration: strokes + sideways steps (+ settling) + moves up the slope between segments
    x = sp["x"]
    seg = sp["seg"]
    moved = (np.diff(x) != 0) | (np.diff(seg) != 0)
    dist = np.abs(np.diff(x)) + np.where(np.diff(seg) != 0, ell, 0.0)
    dur = T * len(x) + float(np.sum(np.where(moved, dist / cl.lateral_speed_m_s + SETTLE_S, 0)))
    return PanelPlan(id=panel.id, feasible=True, pose=_pose(panel), segments=segs, duration_s=dur,
                     max_cog_shift_pct=float(np.abs(shift).max() / Lx * 100),
                     margin_mm=margin * 1000, max_tilt_error_deg=math.degrees(tilt_err),
                     ik_config=label, arm_line_M=np.stack([line[0], line[-1]]),
                     stroke_length_m=ell)


def plan_route(mission: Mission,
               stops: list[RouteStop]) -> tuple[list[str], list[Waypoint], float]:
    """The visiting order of the cleanable panels (ids), the route's waypoints (home, transit,
    each panel's first hover point from straight above) and the mission's predicted duration
    (s: climbs, transits, descents and every panel's cleaning time)."""
    cl = mission.cleaning
    if not stops:
        return [], [], 0.0
    entry = np.stack([st.first_ned_m for st in stops])
    order = route_order(entry[:, :2])
    route = [stops[i].id for i in order]
    up = -cl.transit_alt_m
    pts, kinds, ids, yaws = [np.array([0.0, 0.0, up])], ["transit"], [None], [None]
    dur = cl.transit_alt_m / 1.0   # climb at ~1 m/s
    prev = pts[0]
    for i in order:
        p = stops[i]
        first = p.first_ned_m
        last = p.last_ned_m
        above = np.array([first[0], first[1], up])
        pts += [above, first.copy(), np.array([last[0], last[1], up])]
        kinds += ["transit", "hover", "transit"]
        ids += [p.id, p.id, p.id]
        yaws += [p.yaw_rad] * 3
        dur += (np.hypot(*(above - prev)[:2]) / cl.transit_speed_m_s
                + 2 * abs(up - first[2]) / 1.0 + p.duration_s)
        prev = pts[-1]
    pts.append(np.array([0.0, 0.0, up]))
    kinds.append("home")
    ids.append(None)
    yaws.append(None)
    dur += np.hypot(*prev[:2]) / cl.transit_speed_m_s + cl.transit_alt_m / 1.0
    P = np.stack(pts)
    lat, lon, alt = ned_to_geodetic(P, mission.origin)
    waypoints = [Waypoint(kind=k, ned_m=P[j], lla=(float(lat[j]), float(lon[j]),
                                                   float(alt[j])), panel_id=ids[j],
                          yaw_rad=yaws[j]) for j, k in enumerate(kinds)]
    return route, waypoints, float(dur)
