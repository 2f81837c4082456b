"""Constrained workspace of the arm (section III-B, Figs. 8 and 9).

* A1: servo range, q_a ∈ [q_min, q_min + q_r] (link angles; the same set in servo angles).
* A2: links clear of the airframe, eq 3 as corrected by MODEL-NOTES 5 (h_i measured from joint
  i): L_i sin q_i > −h_i and L_i sin q_i + L_{i+2} sin q_{i+2} > −h_i, i = 1, 2 (z down).
* A3: with the slider at d_c = f(d_c*) (static law (2) saturated by (4)), the horizontal CoG
  offset p̄_x − x_M lies in [ε_l, ε_u]. Without the compensation mechanism (``slider=False``) the
  rail and counterweight are removed and the same bound is applied to the bare arm.
* W_c: the brush points of A = A1 ∩ A2 ∩ A3 (on the chosen assembly branch).
* High torque (Fig. 9): a servo's static torque τ = J_pᵀ F under a brush contact force F exceeds
  its stall torque; this happens near the singular line q3 = q4.

Areas converge with the grid (:func:`region_area`): every region is written as the positive set
of a continuous signed margin over brush points p in F_M (:func:`region_margin`: for each of the
four IK configurations of p, the smallest slack of the constraints, in their own units; the
largest over the configurations), sampled on a square grid over the region's bounding box and
contoured at 0 by marching squares (contourpy, the library behind matplotlib's contours); the
area is that of the filled polygons (shoelace, holes subtracted). The zero line is interpolated
linearly between grid points, so the area error falls with the grid spacing instead of staying at
a raster cell's size (a 5 mm raster overstated small regions by 5-11 %). **Forward reach** is the
largest x of the W_c polygons (F_M, forward), in mm. The configuration fraction |A|/|A1| is the
same construction in the (q1, q2) square.

Three compensation cases (``compensation``): ``"slider"`` the static law (2)+(4);
``"none"`` the rail and counterweight removed (Fig. 8 left); ``"fixed-start"`` the counterweight
fixed at the rail's start d_c = L_c/2, as in the paper's uncompensated experiment (section VI-B:
"fixing its position at the beginning of the slider").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from mission.airframe import Airframe
from mission.cog import moment_without_counterweight, setpoint_and_shift, slider_limits
from mission.errors import KinematicsError
from mission.jacobians import _brush_jacobian, brush_jacobian
from mission.kinematics import (
    FK,
    PAPER_BRANCH,
    brush_effective_link,
    forward_kinematics,
    link_to_servo,
    wrap_angle,
)

__all__ = [
    "COMPENSATIONS",
    "FIG8_CASES",
    "REGIONS",
    "RegionArea",
    "WorkspaceMasks",
    "WorkspaceSummary",
    "airframe_variant",
    "clearance_mask",
    "config_fraction",
    "config_grid",
    "explain_infeasible",
    "fig8_comparison",
    "fig8_gains",
    "joint_torques",
    "polygon_area",
    "rail_cog_for_length",
    "region_area",
    "region_margin",
    "servo_degrees",
    "servo_range_mask",
    "workspace_masks",
    "workspace_summary",
]

_TWO_PI = 2.0 * math.pi

REGIONS = ("W", "A1", "A1A2", "Wc")
"""Regions of brush points: W over Q_a = [0, 2π)², then with A1, A1 ∩ A2, and W_c."""
COMPENSATIONS = ("slider", "none", "fixed-start")
"""The static law (2)+(4); no rail and counterweight; counterweight fixed at d_c = L_c/2."""

FIG8_CASES: tuple[tuple[str, float | None, float, str], ...] = tuple(
    case for x_M in (0.0, -0.050) for case in (
        ("no slider", None, x_M, "none"),
        ("L_s = 800 mm, fixed at start", 0.800, x_M, "fixed-start"),
        ("L_s = 800 mm", 0.800, x_M, "slider"),
        ("L_s = 400 mm, fixed at start", 0.400, x_M, "fixed-start"),
        ("L_s = 400 mm", 0.400, x_M, "slider")))
"""Fig. 8's six cases plus the paper's experimental baseline (the counterweight fixed at the rail's
start) for each rail: (label, slider length m or None, x_M m, compensation)."""


@dataclass(frozen=True)
class WorkspaceMasks:
    """Constraint masks over a batch of q_a (...): all bool except the values that made them.

    ``assembles`` the five-bar closes; ``A1``, ``A2``, ``A3`` the constraint sets; ``Wc`` =
    assembles ∧ A1 ∧ A2 ∧ A3; ``high_torque`` |τ_i| > stall torque for a servo; ``brush`` (..., 2)
    m F_M; ``d_c`` (...) m the saturated static-law slider position (NaN without a slider);
    ``cog_shift`` (...) m p̄_x − x_M; ``torque`` (..., 2) N·m joint torques under the contact force.
    """

    assembles: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    A3: np.ndarray
    Wc: np.ndarray
    high_torque: np.ndarray
    brush: np.ndarray
    d_c: np.ndarray
    cog_shift: np.ndarray
    torque: np.ndarray



@dataclass(frozen=True)
class RegionArea:
    """Area of one region of brush points from the contour of its margin field (SI).

    ``area_m2`` the filled polygons' area; ``reach_mm`` their largest x (F_M, forward; NaN when
    empty); ``grid_n`` the n × n task-space grid of the field; ``step_m`` its spacing (the larger
    of the two axes); ``bbox_m`` (x0, x1, z0, z1) the gridded box; ``polygons`` the outer
    boundaries (list of (k, 2) arrays, m), holes left out (for plots).
    """

    area_m2: float
    reach_mm: float
    grid_n: int
    step_m: float
    bbox_m: tuple[float, float, float, float]
    polygons: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True)
class WorkspaceSummary:
    """Areas and reach of one workspace case (SI; ``*_mm`` in mm as named).

    Every area is the contour area of :func:`region_area` on a ``grid_n`` × ``grid_n`` grid of
    brush points (``step_m`` spacing); ``config_fraction`` the contour fraction of the
    (q1, q2) square over an ``n`` × ``n`` grid; ``high_torque_fraction`` is counted on that grid.
    """

    label: str
    slider_length_m: float | None
    x_M_m: float
    eps_m: tuple[float, float]
    compensation: str
    area_m2: float                 # W: brush points over Q_a = [0, 2π)² (paper's definition)
    servo_range_area_m2: float     # brush points over A1
    clear_area_m2: float           # A1 ∩ A2
    constrained_area_m2: float     # W_c
    config_fraction: float         # |A| / |A1|
    forward_reach_mm: float        # max brush x over W_c (NaN if W_c is empty)
    reach_without_A3_mm: float     # max brush x over A1 ∩ A2
    high_torque_fraction: float    # of the W_c configurations
    grid_n: int
    step_m: float
    n: int

    def to_dict(self) -> dict:
        """JSON-ready dict (floats, NaN -> None)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and math.isnan(v):
                out[k] = None
        return out


# ---- thin layer ------------------------------------------------------------------------
def rail_cog_for_length(af: Airframe, slider_length_m: float) -> tuple[float, float]:
    """The rail's CoG (x, z) in F_M, m, for a rail of ``slider_length_m`` built like ``af``'s.

    The rail starts behind joint 1 (x = J1_x − d_x, the slider start of eq 1) and runs backwards
    (−x) for L_s; its CoG keeps the airframe file's offset from mid-rail, so a rail ΔL longer
    moves its CoG back by ΔL/2 (the file's rail is mid-rail: −234.8 mm for 400 mm, −434.8 mm for
    800 mm). The mass stays the file's m_s: the paper gives no split of Table 2's 260 g into
    length-dependent rails and fixed motor, pulleys and platform.
    """
    x, z = af.slider.rail_cog_m
    return (float(x) - (float(slider_length_m) - af.slider.L_s_m) / 2.0, float(z))


def airframe_variant(af: Airframe, slider_length_m: float | None = None,
                     x_M_m: float | None = None, eps_m: float | None = None,
                     reference: str | None = None) -> Airframe:
    """A copy of ``af`` with another slider length L_s (m; the rail's CoG follows it,
    :func:`rail_cog_for_length`), base offset x_M (m), CoG bound ±ε (m) or CoG reference
    (``"x_M"`` / ``"initial-pose"``, :func:`mission.cog.cog_reference`)."""
    if slider_length_m is not None and not slider_length_m > af.slider.L_c_m:
        raise KinematicsError(f"slider length {slider_length_m * 1000:g} mm must exceed the "
                              f"counterweight length L_c = {af.slider.L_c_m * 1000:g} mm")
    if eps_m is not None and not eps_m > 0:
        raise KinematicsError(f"CoG bound eps must be positive, got {eps_m * 1000:g} mm")
    if x_M_m is not None and not math.isfinite(x_M_m):
        raise KinematicsError(f"x_M must be finite, got {x_M_m!r}")
    if reference is not None and reference not in ("x_M", "initial-pose"):
        raise KinematicsError(f"CoG reference must be 'x_M' or 'initial-pose', got {reference!r}")
    upd = {}
    if slider_length_m is not None:
        upd["slider"] = af.slider.model_copy(update={
            "L_s_m": float(slider_length_m),
            "rail_cog_m": rail_cog_for_length(af, slider_length_m)})
    if x_M_m is not None:
        upd["base"] = af.base.model_copy(update={"x_M_m": float(x_M_m)})
    cog_upd: dict = {}
    if eps_m is not None:
        cog_upd.update(eps_lower_m=-float(eps_m), eps_upper_m=float(eps_m))
    if reference is not None:
        cog_upd["reference"] = reference
    if cog_upd:
        upd["cog"] = af.cog.model_copy(update=cog_upd)
    return af.model_copy(update=upd) if upd else af


def servo_degrees(af: Airframe, q: np.ndarray) -> np.ndarray:
    """Link angles q (rad, any shape) as servo angles in degrees, 180° − q, wrapped to within
    ±180° of the middle of the servo range (so 190° reads 190°, not −170°)."""
    mid = math.degrees(float(np.mean(link_to_servo(af.q_min + af.q_r / 2))))
    s = np.degrees(link_to_servo(np.asarray(q, dtype=float)))
    return mid + 180.0 - np.mod(mid + 180.0 - s, 360.0)


def servo_range_mask(af: Airframe, q_a: np.ndarray) -> np.ndarray:
    """A1 (...) bool: q_i ∈ [q_0i,min, q_0i,min + q_r] (mod 2π), link angles rad (III-B1)."""
    q = np.asarray(q_a, dtype=float)
    rel = np.mod(q - af.q_min + 1e-12, _TWO_PI) - 1e-12
    return np.all(rel <= af.q_r + 1e-9, axis=-1)


def clearance_mask(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> np.ndarray:
    """A2 (...) bool, eq 3 corrected (MODEL-NOTES 5): both chains stay below the airframe."""
    fk = forward_kinematics(af, q_a, branch)
    return _clear(af, fk.q) & fk.ok


def joint_torques(af: Airframe, q_a: np.ndarray, force_F_M: np.ndarray | None = None,
                  branch: int = PAPER_BRANCH) -> np.ndarray:
    """Static servo torques τ = J_pᵀ F (..., 2), N·m, about the link angles q_a.

    ``force_F_M`` (2,) or (..., 2): the force the panel exerts on the brush point, N, in F_M
    (x forward, z down); default (0, −contact_force_n): the panel pushes the brush up. This is the
    torque the joints must resist (sign w.r.t. servo angles is opposite).
    """
    if force_F_M is None:
        force_F_M = np.array([0.0, -af.brush.contact_force_n])
    F = np.asarray(force_F_M, dtype=float)
    Jp = brush_jacobian(af, q_a, branch)[..., :2, :]
    return np.einsum("...ij,...i->...j", Jp, F)


def workspace_masks(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH,
                    slider: bool = True, force_F_M: np.ndarray | None = None,
                    torque_limit_nm: float | None = None, *,
                    compensation: str | None = None) -> WorkspaceMasks:
    """A1, A2, A3, W_c and the high-torque flag over q_a (..., 2) link angles rad.

    ``slider=False``: the machine without the compensation mechanism; ``compensation`` (one of
    :data:`COMPENSATIONS`) overrides ``slider``. The eps bounds, x_M and the CoG reference come
    from ``af`` (see :func:`airframe_variant`). ``torque_limit_nm`` defaults to the servo stall
    torque. ``d_c`` is NaN without a slider and the fixed position for ``"fixed-start"``.
    """
    comp = _compensation(slider, compensation)
    q_a = np.asarray(q_a, dtype=float)
    fk = forward_kinematics(af, q_a, branch)      # once: CoG, law and Jacobian reuse it
    ok = fk.ok
    a1 = servo_range_mask(af, q_a)
    a2 = _clear(af, fk.q) & ok
    d_c, shift = _law_and_shift(af, fk, comp)
    with np.errstate(invalid="ignore"):
        a3 = ok & (shift >= af.cog.eps_lower_m) & (shift <= af.cog.eps_upper_m)
    if force_F_M is None:
        force_F_M = np.array([0.0, -af.brush.contact_force_n])
    Jp = _brush_jacobian(af.link_lengths, fk.q, af.alpha_n, af.brush.d_n_m)[..., :2, :]
    tau = np.einsum("...ij,...i->...j", Jp, np.asarray(force_F_M, dtype=float))
    limit = af.servo.stall_torque_nm if torque_limit_nm is None else torque_limit_nm
    with np.errstate(invalid="ignore"):
        high = ok & ~np.all(np.abs(tau) <= limit, axis=-1)
    return WorkspaceMasks(assembles=ok, A1=a1, A2=a2, A3=a3, Wc=ok & a1 & a2 & a3,
                          high_torque=high, brush=fk.brush, d_c=d_c, cog_shift=shift,
                          torque=tau)


def config_grid(af: Airframe, n: int, full: bool = False) -> np.ndarray:
    """An n × n grid of q_a (n, n, 2) link angles rad over A1 (or over Q_a = [0, 2π)² if full)."""
    if n < 2:
        raise KinematicsError(f"grid size must be at least 2, got {n}")
    if full:
        g1 = g2 = np.linspace(0.0, _TWO_PI, n, endpoint=False)
    else:
        g1 = np.linspace(af.q_min[0], af.q_min[0] + af.q_r, n)
        g2 = np.linspace(af.q_min[1], af.q_min[1] + af.q_r, n)
    Q1, Q2 = np.meshgrid(g1, g2, indexing="ij")
    return np.stack([Q1, Q2], axis=-1)


def explain_infeasible(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH,
                       slider: bool = True) -> list[str]:
    """Why a single configuration q_a (2,) rad lies outside W_c: one line per failed constraint
    (empty list when it is inside). Angles are reported as servo angles in degrees."""
    q_a = np.asarray(q_a, dtype=float)
    m = workspace_masks(af, q_a, branch, slider)
    out: list[str] = []
    if not m.assembles:
        return ["the five-bar does not close for these angles"]
    if not m.A1:
        s = servo_degrees(af, q_a)
        lo = np.degrees(link_to_servo(af.q_min + af.q_r))
        hi = np.degrees(link_to_servo(af.q_min))
        out.append(f"A1: servo angles ({s[0]:.1f}, {s[1]:.1f})° outside the servo range "
                   f"[{lo[0]:.0f}, {hi[0]:.0f}]° x [{lo[1]:.0f}, {hi[1]:.0f}]°")
    if not m.A2:
        fk = forward_kinematics(af, q_a, branch)
        J = af.joint_positions
        L = af.link_lengths
        q = fk.q
        for i in range(2):
            h = (af.base.h1_m, af.base.h2_m)[i]
            z_el = L[i] * math.sin(q[i])
            z_tip = z_el + L[i + 2] * math.sin(q[i + 2])
            low = J[i, 1] - h
            if not (z_el > -h and z_tip > -h):
                top = (J[i, 1] + min(z_el, z_tip)) * 1000
                out.append(f"A2: chain {i + 1} rises to z = {top:.1f} mm, above the airframe's "
                           f"lowest point z = {low * 1000:.1f} mm (eq 3)")
    if not m.A3:
        sl = (f"slider at {float(m.d_c) * 100:.2f} cm" if slider
              else "without the compensation slider")
        out.append(f"A3: CoG offset {float(m.cog_shift) * 1000:.1f} mm outside "
                   f"[{af.cog.eps_lower_m * 1000:.0f}, {af.cog.eps_upper_m * 1000:.0f}] mm "
                   f"({sl})")
    return out


def region_margin(af: Airframe, p: np.ndarray, region: str = "Wc", branch: int = PAPER_BRANCH,
                  compensation: str = "slider") -> np.ndarray:
    """Signed margin (...) of brush points p (..., 2) m in F_M: > 0 inside ``region``, < 0
    outside, continuous, zero on the boundary (the field :func:`region_area` contours).

    For each of the four IK configurations of p (eqs 9-10 as corrected, MODEL-NOTES 3) the
    margin is the smallest slack of: both chains closing (1 − |cos| of (10)'s acos argument),
    the assembly branch (``branch`` · sin(q3 − q4), eq 8), and as ``region`` asks, A1 (q_r/2 −
    |q_i − mid-range|, rad), A2 (eq 3 corrected: L_i sin q_i + h_i and the same with
    L_{i+2} sin q_{i+2}, m), A3 (distance of p̄_x − x_ref inside [ε_l, ε_u], m, with the
    slider per ``compensation``). The point's margin is the largest over the configurations: p is
    in the region when one configuration satisfies every constraint. ``region`` is one of
    :data:`REGIONS`.
    """
    if region not in REGIONS:
        raise KinematicsError(f"region must be one of {', '.join(REGIONS)}, got {region!r}")
    comp = _compensation(True, compensation)
    p = np.asarray(p, dtype=float)
    L = af.link_lengths
    J = af.joint_positions
    L_e, delta = brush_effective_link(af)
    d_n, alpha = af.brush.d_n_m, af.alpha_n
    h = (af.base.h1_m, af.base.h2_m)
    mid = af.q_min + af.q_r / 2
    best = np.full(p.shape[:-1], -np.inf)
    for s2 in (1, -1):
        q2, g2 = _chain_ik(J[1], p, L[1], L_e, s2)
        el2 = J[1] + L[1] * _unit(q2)
        q4 = _angle(p - el2) - delta
        psi = q4 + alpha
        tip = p - d_n * _unit(psi)
        for s1 in (1, -1):
            q1, g1 = _chain_ik(J[0], tip, L[0], L[2], s1)
            el1 = J[0] + L[0] * _unit(q1)
            q3 = _angle(tip - el1)
            closes = np.where(g2 < 0, g2, np.minimum(g1, g2))
            parts = [branch * np.sin(q3 - q4)]
            if region != "W":
                for i, qi in enumerate((q1, q2)):
                    parts.append(af.q_r / 2 - np.abs(wrap_angle(qi - mid[i])))
            if region in ("A1A2", "Wc"):
                s = np.sin(np.stack([q1, q2, q3, q4], axis=-1))
                for i in range(2):
                    z_el = L[i] * s[..., i]
                    parts += [z_el + h[i], z_el + L[i + 2] * s[..., i + 2] + h[i]]
            if region == "Wc":
                q = np.stack([q1, q2, q3, q4], axis=-1)
                ok = (g1 >= 0) & (g2 >= 0)
                fk = FK(q=q, elbows=np.stack([el1, el2], axis=-2), tip=tip, brush=p,
                        brush_cog=tip + 0.5 * d_n * _unit(psi), psi_n=psi, ok=ok,
                        branch=branch)
                _, shift = _law_and_shift(af, fk, comp)
                parts += [shift - af.cog.eps_lower_m, af.cog.eps_upper_m - shift]
            with np.errstate(invalid="ignore"):
                inner = np.min(np.stack(parts), axis=0)
                m = np.where((g1 >= 0) & (g2 >= 0), np.minimum(closes, inner), closes)
            best = np.fmax(best, m)
    return np.where(np.isfinite(best), best, -1.0)


def region_area(af: Airframe, region: str = "Wc", grid_n: int = 600,
                branch: int = PAPER_BRANCH, compensation: str = "slider",
                bbox_m: tuple[float, float, float, float] | None = None) -> RegionArea:
    """Area (m²) and forward reach (mm) of a region of brush points (:data:`REGIONS`) from the
    zero contour of :func:`region_margin` on a ``grid_n`` × ``grid_n`` grid. The reach is then
    refined on three successively 8x finer local grids around the polygons' foremost point (the
    foremost point is often a thin spike's tip, which a coarse grid cuts short).

    The grid covers ``bbox_m`` (x0, x1, z0, z1), m in F_M, by default the region's samples
    from a 241 × 241 grid of configurations (over Q_a for W, A1 otherwise) padded by 30 mm
    (more than the brush moves between neighbouring samples), or the whole arm's samples when
    the region has none there. Marching squares (contourpy) then interpolates the boundary
    between grid points.
    """
    if grid_n < 8:
        raise KinematicsError(f"area grid must be at least 8 points a side, got {grid_n}")
    if bbox_m is None:
        bbox_m = _region_bbox(af, region, branch, compensation)
    x0, x1, z0, z1 = (float(v) for v in bbox_m)
    xs = np.linspace(x0, x1, grid_n)
    zs = np.linspace(z0, z1, grid_n)
    X, Z = np.meshgrid(xs, zs)                     # (z, x): contourpy's (y, x) layout
    field = region_margin(af, np.stack([X, Z], axis=-1), region, branch, compensation)
    area, reach, polys = _filled_area(xs, zs, field)
    if polys:
        reach = _refine_reach(af, region, branch, compensation, polys, xs[1] - xs[0],
                              zs[1] - zs[0])
    return RegionArea(area_m2=area, reach_mm=reach * 1000 if polys else float("nan"),
                      grid_n=grid_n, step_m=float(max(xs[1] - xs[0], zs[1] - zs[0])),
                      bbox_m=(x0, x1, z0, z1), polygons=tuple(polys))


def config_fraction(af: Airframe, n: int = 600, branch: int = PAPER_BRANCH,
                    compensation: str = "slider") -> float:
    """|A| / |A1|: the share of the servo-range square A1 (q1, q2) inside A = A1 ∩ A2 ∩ A3, from
    the zero contour of a margin over an n × n grid (the five-bar closing, A2 and A3 slacks
    as in :func:`region_margin`)."""
    comp = _compensation(True, compensation)
    q = config_grid(af, n)
    fk = forward_kinematics(af, q, branch)
    L = af.link_lengths
    D = fk.elbows[..., 1, :] - fk.elbows[..., 0, :]
    d = np.hypot(D[..., 0], D[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (L[2] ** 2 + d ** 2 - L[3] ** 2) / (2.0 * L[2] * d)
    closes = 1.0 - np.abs(c)
    s = np.sin(fk.q)
    h = (af.base.h1_m, af.base.h2_m)
    parts = []
    for i in range(2):
        z_el = L[i] * s[..., i]
        parts += [z_el + h[i], z_el + L[i + 2] * s[..., i + 2] + h[i]]
    _, shift = _law_and_shift(af, fk, comp)
    parts += [shift - af.cog.eps_lower_m, af.cog.eps_upper_m - shift]
    with np.errstate(invalid="ignore"):
        m = np.where(fk.ok, np.minimum(closes, np.min(np.stack(parts), axis=0)), closes)
    m = np.where(np.isfinite(m), m, -1.0)
    g1, g2 = q[:, 0, 0], q[0, :, 1]
    area, _, _ = _filled_area(g2, g1, m)       # m is (q1, q2): rows q1 = y, columns q2 = x
    return float(area / ((g1[-1] - g1[0]) * (g2[-1] - g2[0])))


def workspace_summary(af: Airframe, n: int = 600, slider_length: float | None = None,
                      x_M: float | None = None, eps: float | None = None, slider: bool = True,
                      branch: int = PAPER_BRANCH, label: str = "",
                      grid_n: int | None = None, w_area_m2: float | None = None,
                      compensation: str | None = None, reference: str | None = None,
                      full: bool = True, clear: RegionArea | None = None) -> WorkspaceSummary:
    """Areas (m²) and forward reach (mm) of one case.

    ``slider_length``, ``x_M``, ``eps`` (m) and ``reference`` override the airframe
    (:func:`airframe_variant`); ``slider=False`` removes the compensation mechanism,
    ``compensation`` (:data:`COMPENSATIONS`) overrides it. Areas and reach come from
    :func:`region_area` on ``grid_n`` × ``grid_n`` brush points (default ``n``); the
    configuration fraction and the high-torque share from an ``n`` × ``n`` grid of A1. W's area
    can be passed in (``w_area_m2``: it depends on neither L_s, x_M nor the masses);
    ``full=False`` computes only W_c and A1 ∩ A2 (the others are NaN); ``clear`` passes A1 ∩ A2
    in (it depends on the arm only).
    """
    comp = _compensation(slider, compensation)
    grid_n = n if grid_n is None else grid_n
    v = airframe_variant(af, slider_length, x_M, eps, reference)
    q = config_grid(v, n)
    m = workspace_masks(v, q, branch, compensation=comp)
    wc = region_area(v, "Wc", grid_n, branch, comp)
    if clear is None:
        clear = region_area(v, "A1A2", grid_n, branch, comp)
    if full:
        a1 = region_area(v, "A1", grid_n, branch, comp).area_m2
        w = (region_area(v, "W", grid_n, branch, comp).area_m2 if w_area_m2 is None
             else float(w_area_m2))
    else:
        a1 = float("nan")
        w = float("nan") if w_area_m2 is None else float(w_area_m2)
    has_slider = comp != "none"
    return WorkspaceSummary(
        label=label or (f"L_s = {v.slider.L_s_m * 1000:.0f} mm" if has_slider else "no slider"),
        slider_length_m=v.slider.L_s_m if has_slider else None, x_M_m=v.base.x_M_m,
        eps_m=(v.cog.eps_lower_m, v.cog.eps_upper_m), compensation=comp, area_m2=w,
        servo_range_area_m2=a1, clear_area_m2=clear.area_m2, constrained_area_m2=wc.area_m2,
        config_fraction=config_fraction(v, n, branch, comp),
        forward_reach_mm=wc.reach_mm, reach_without_A3_mm=clear.reach_mm,
        high_torque_fraction=float((m.high_torque & m.Wc).sum() / max(m.Wc.sum(), 1)),
        grid_n=grid_n, step_m=wc.step_m, n=n)


def fig8_comparison(af: Airframe, n: int = 400, eps: float | None = None,
                    grid_n: int | None = None,
                    progress: Callable[[], None] | None = None) -> list[WorkspaceSummary]:
    """The cases of Fig. 8 (:data:`FIG8_CASES`) for ``af``'s arm and masses, with the CoG
    reference at x_M as the paper defines the workspace (section III-B2) whatever ``af``'s
    reference. Each rail's CoG follows its length (:func:`rail_cog_for_length`).

    ``progress`` (optional) is called with no argument after each case; ``n`` / ``grid_n`` as
    in :func:`workspace_summary` (W_c and A1 ∩ A2 only: ``full=False``).
    """
    out = []
    clear = region_area(af, "A1A2", n if grid_n is None else grid_n)   # the arm's alone
    for label, L_s, x_M, comp in FIG8_CASES:
        out.append(workspace_summary(af, n, slider_length=L_s, x_M=x_M, eps=eps,
                                     compensation=comp, label=label, grid_n=grid_n,
                                     reference="x_M", full=False, clear=clear))
        if progress is not None:
            progress()
    return out


def fig8_gains(rows: list[WorkspaceSummary]) -> list[dict]:
    """Forward-reach gain of every slider case of :func:`fig8_comparison` against both
    baselines at the same x_M: the arm with no rail and no counterweight (``gain_vs_no_slider``)
    and the same rail with the counterweight fixed at its start (``gain_vs_fixed_start``, the
    paper's experiment). mm, with the grid the numbers come from."""
    bare = {r.x_M_m: r.forward_reach_mm for r in rows if r.compensation == "none"}
    fixed = {(r.x_M_m, r.slider_length_m): r.forward_reach_mm for r in rows
             if r.compensation == "fixed-start"}
    out = []
    for r in rows:
        if r.compensation != "slider":
            continue
        f = fixed.get((r.x_M_m, r.slider_length_m), float("nan"))
        out.append({"slider_length_mm": round(r.slider_length_m * 1000),
                    "x_M_mm": round(r.x_M_m * 1000), "reach_mm": r.forward_reach_mm,
                    "reach_no_slider_mm": bare[r.x_M_m], "reach_fixed_start_mm": f,
                    "gain_vs_no_slider_mm": r.forward_reach_mm - bare[r.x_M_m],
                    "gain_vs_fixed_start_mm": r.forward_reach_mm - f,
                    "grid_n": r.grid_n, "step_mm": float(r.step_m * 1000)})
    return out


# ---- pure numpy ---------------------------------------------------------------------------
def polygon_area(points: np.ndarray) -> float:
    """Unsigned area (m²) of a simple closed polygon (k, 2), m (shoelace formula)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def _filled_area(xs: np.ndarray, ys: np.ndarray, field: np.ndarray
                 ) -> tuple[float, float, list[np.ndarray]]:
    """Area and largest x of {field > 0} over the grid (ys rows, xs columns): the filled
    marching-squares polygons of contourpy, holes subtracted. Returns (area, max x, outers)."""
    import contourpy

    top = float(np.max(field))
    if not top > 0:
        return 0.0, float("nan"), []
    gen = contourpy.contour_generator(xs, ys, field, fill_type=contourpy.FillType.OuterOffset)
    polys, offsets = gen.filled(0.0, top + 1.0)
    area, reach, outers = 0.0, -math.inf, []
    for pts, off in zip(polys, offsets):
        rings = [pts[off[i]:off[i + 1]] for i in range(len(off) - 1)]
        area += polygon_area(rings[0]) - sum(polygon_area(r) for r in rings[1:])
        reach = max(reach, float(rings[0][:, 0].max()))
        outers.append(rings[0])
    return float(area), (reach if outers else float("nan")), outers


def _refine_reach(af: Airframe, region: str, branch: int, compensation: str,
                  polys: list[np.ndarray], dx: float, dz: float) -> float:
    """Largest x (m) of the region: the foremost contour vertex, re-contoured on 41 × 41 local
    grids of half-width 4 (dx, dz) shrinking 8x each time, centred on the last foremost point."""
    pts = np.concatenate(polys)
    x, z = pts[np.argmax(pts[:, 0])]
    best = float(x)
    for _ in range(3):
        xs = np.linspace(x - 4 * dx, x + 4 * dx, 41)
        zs = np.linspace(z - 4 * dz, z + 4 * dz, 41)
        X, Z = np.meshgrid(xs, zs)
        f = region_margin(af, np.stack([X, Z], axis=-1), region, branch, compensation)
        _, _, loc = _filled_area(xs, zs, f)
        if not loc:
            break
        p = np.concatenate(loc)
        x, z = p[np.argmax(p[:, 0])]
        best = max(best, float(x))
        dx, dz = dx / 8, dz / 8
    return best


def _compensation(slider: bool, compensation: str | None) -> str:
    comp = compensation if compensation is not None else ("slider" if slider else "none")
    if comp not in COMPENSATIONS:
        raise KinematicsError(f"compensation must be one of {', '.join(COMPENSATIONS)}, "
                              f"got {comp!r}")
    return comp


def _law_and_shift(af: Airframe, fk: FK, compensation: str) -> tuple[np.ndarray, np.ndarray]:
    """(d_c, p̄_x − x_ref) m for a computed FK: the static law, no compensator, or the
    counterweight fixed at the rail's start d_c = L_c/2."""
    if compensation != "fixed-start":
        return setpoint_and_shift(af, fk, compensator=compensation == "slider")
    from mission.cog import cog_reference, total_mass

    Mx = moment_without_counterweight(af, fk, True)[..., 0]
    d = slider_limits(af)[0]
    x_c = af.joint_positions[0, 0] - af.slider.d_x_m - d
    shift = (Mx + af.slider.m_c_kg * x_c) / total_mass(af, True) - cog_reference(af)
    return np.full(Mx.shape, d), shift


def _region_bbox(af: Airframe, region: str, branch: int, compensation: str
                 ) -> tuple[float, float, float, float]:
    q = config_grid(af, 241, full=region == "W")
    m = workspace_masks(af, q, branch, compensation=compensation)
    inside = {"W": m.assembles, "A1": m.assembles & m.A1,
              "A1A2": m.assembles & m.A1 & m.A2, "Wc": m.Wc}[region]
    pts = m.brush[inside] if inside.any() else m.brush[m.assembles]
    pad = 0.03
    return (float(pts[:, 0].min() - pad), float(pts[:, 0].max() + pad),
            float(pts[:, 1].min() - pad), float(pts[:, 1].max() + pad))


def _chain_ik(base: np.ndarray, target: np.ndarray, a: float, b: float, sign: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Two-link IK of eq 10 (robust form) without reasons: (q of link a, slack 1 − |cos|);
    the slack is < 0 where the target is out of the chain's reach (q then at the limit)."""
    r = target - base
    rho = np.hypot(r[..., 0], r[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (rho ** 2 + a ** 2 - b ** 2) / (2.0 * a * rho)
    c = np.where(np.isfinite(c), c, 2.0)
    return _angle(r) + sign * np.arccos(np.clip(c, -1.0, 1.0)), 1.0 - np.abs(c)


def _unit(a: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _angle(v: np.ndarray) -> np.ndarray:
    return np.arctan2(v[..., 1], v[..., 0])


def _clear(af: Airframe, q: np.ndarray) -> np.ndarray:
    L = af.link_lengths
    h = (af.base.h1_m, af.base.h2_m)
    s = np.sin(q)
    ok = np.ones(q.shape[:-1], dtype=bool)
    for i in range(2):
        z_el = L[i] * s[..., i]
        z_tip = z_el + L[i + 2] * s[..., i + 2]
        with np.errstate(invalid="ignore"):
            ok &= (z_el > -h[i]) & (z_tip > -h[i])
    return ok
