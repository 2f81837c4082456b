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

Areas are measured by rasterising the brush points of a dense grid of q_a onto square cells;
**forward reach** is the largest brush x (F_M, forward) over W_c, in mm.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from mission.airframe import Airframe
from mission.cog import setpoint_and_shift
from mission.errors import KinematicsError
from mission.jacobians import _brush_jacobian, brush_jacobian
from mission.kinematics import PAPER_BRANCH, forward_kinematics, link_to_servo

__all__ = [
    "FIG8_CASES",
    "WorkspaceMasks",
    "WorkspaceSummary",
    "airframe_variant",
    "clearance_mask",
    "config_grid",
    "explain_infeasible",
    "fig8_comparison",
    "joint_torques",
    "raster_area",
    "servo_degrees",
    "servo_range_mask",
    "workspace_masks",
    "workspace_summary",
]

_TWO_PI = 2.0 * math.pi

FIG8_CASES: tuple[tuple[str, float | None, float], ...] = (
    ("no slider", None, 0.0), ("no slider", None, -0.050),
    ("L_s = 800 mm", 0.800, 0.0), ("L_s = 800 mm", 0.800, -0.050),
    ("L_s = 400 mm", 0.400, 0.0), ("L_s = 400 mm", 0.400, -0.050),
)
"""Fig. 8's six cases: (label, slider length m or None for no slider, x_M m)."""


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
class WorkspaceSummary:
    """Areas and reach of one workspace case (SI; ``forward_reach_mm`` in mm as named)."""

    label: str
    slider_length_m: float | None
    x_M_m: float
    eps_m: tuple[float, float]
    area_m2: float                 # W: brush points over Q_a = [0, 2π]² (paper's definition)
    servo_range_area_m2: float     # brush points over A1
    clear_area_m2: float           # A1 ∩ A2
    constrained_area_m2: float     # W_c
    config_fraction: float         # |A| / |A1| on the grid
    forward_reach_mm: float        # max brush x over W_c (NaN if W_c is empty)
    reach_without_A3_mm: float     # max brush x over A1 ∩ A2
    high_torque_fraction: float    # of the W_c configurations
    cell_m: float
    n: int

    def to_dict(self) -> dict:
        """JSON-ready dict (floats, NaN -> None)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and math.isnan(v):
                out[k] = None
        return out


# ---- thin layer ------------------------------------------------------------------------
def airframe_variant(af: Airframe, slider_length_m: float | None = None,
                     x_M_m: float | None = None, eps_m: float | None = None) -> Airframe:
    """A copy of ``af`` with another slider length L_s, base offset x_M or CoG bound ±ε (m)."""
    if slider_length_m is not None and not slider_length_m > af.slider.L_c_m:
        raise KinematicsError(f"slider length {slider_length_m * 1000:g} mm must exceed the "
                              f"counterweight length L_c = {af.slider.L_c_m * 1000:g} mm")
    if eps_m is not None and not eps_m > 0:
        raise KinematicsError(f"CoG bound eps must be positive, got {eps_m * 1000:g} mm")
    if x_M_m is not None and not math.isfinite(x_M_m):
        raise KinematicsError(f"x_M must be finite, got {x_M_m!r}")
    upd = {}
    if slider_length_m is not None:
        upd["slider"] = af.slider.model_copy(update={"L_s_m": float(slider_length_m)})
    if x_M_m is not None:
        upd["base"] = af.base.model_copy(update={"x_M_m": float(x_M_m)})
    if eps_m is not None:
        upd["cog"] = af.cog.model_copy(update={"eps_lower_m": -float(eps_m),
                                               "eps_upper_m": float(eps_m)})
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
                    torque_limit_nm: float | None = None) -> WorkspaceMasks:
    """A1, A2, A3, W_c and the high-torque flag over q_a (..., 2) link angles rad.

    ``slider=False``: the machine without the compensation mechanism. The eps bounds and x_M come
    from ``af`` (see :func:`airframe_variant`). ``torque_limit_nm`` defaults to the servo stall
    torque.
    """
    q_a = np.asarray(q_a, dtype=float)
    fk = forward_kinematics(af, q_a, branch)      # once: CoG, law and Jacobian reuse it
    ok = fk.ok
    a1 = servo_range_mask(af, q_a)
    a2 = _clear(af, fk.q) & ok
    d_c, shift = setpoint_and_shift(af, fk, compensator=slider)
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


def workspace_summary(af: Airframe, n: int = 600, slider_length: float | None = None,
                      x_M: float | None = None, eps: float | None = None, slider: bool = True,
                      branch: int = PAPER_BRANCH, cell_m: float | None = None,
                      label: str = "", n_full: int | None = None,
                      w_area_m2: float | None = None) -> WorkspaceSummary:
    """Areas (m²) and forward reach (mm) of one case over an n × n grid of A1.

    ``slider_length``, ``x_M``, ``eps`` (m) override the airframe; ``slider=False`` removes the
    compensation mechanism. W's area (``area_m2``) uses an ``n_full`` × ``n_full`` grid of
    Q_a = [0, 2π)² (default 2n, the same angular step) unless ``w_area_m2`` passes it in.
    ``cell_m`` (raster cell) defaults to max(5 mm, π/(n−1) m): the brush moves up to about
    1 m/rad, so each cell then holds at least one grid point and the area has no holes.
    """
    if cell_m is None:
        cell_m = max(0.005, math.pi / (n - 1))
    v = airframe_variant(af, slider_length, x_M, eps)
    q = config_grid(v, n)
    m = workspace_masks(v, q, branch, slider)
    full_area = (_full_area(v, n_full or 2 * n, branch, cell_m) if w_area_m2 is None
                 else float(w_area_m2))
    base = m.assembles & m.A1
    clear = base & m.A2
    wc = m.Wc
    reach = float(m.brush[wc][:, 0].max() * 1000) if wc.any() else float("nan")
    reach12 = float(m.brush[clear][:, 0].max() * 1000) if clear.any() else float("nan")
    return WorkspaceSummary(
        label=label or (f"L_s = {v.slider.L_s_m * 1000:.0f} mm" if slider else "no slider"),
        slider_length_m=v.slider.L_s_m if slider else None, x_M_m=v.base.x_M_m,
        eps_m=(v.cog.eps_lower_m, v.cog.eps_upper_m), area_m2=full_area,
        servo_range_area_m2=raster_area(m.brush[base], cell_m),
        clear_area_m2=raster_area(m.brush[clear], cell_m),
        constrained_area_m2=raster_area(m.brush[wc], cell_m),
        config_fraction=float(wc.sum() / max(base.sum(), 1)),
        forward_reach_mm=reach, reach_without_A3_mm=reach12,
        high_torque_fraction=float((m.high_torque & wc).sum() / max(wc.sum(), 1)),
        cell_m=cell_m, n=n)


def fig8_comparison(af: Airframe, n: int = 600, eps: float | None = None,
                    cell_m: float | None = None,
                    progress: Callable[[], None] | None = None) -> list[WorkspaceSummary]:
    """The six cases of Fig. 8 (:data:`FIG8_CASES`) for ``af``'s arm and masses.

    ``progress`` (optional) is called with no argument after each case; ``cell_m`` as in
    :func:`workspace_summary`.
    """
    if cell_m is None:
        cell_m = max(0.005, math.pi / (n - 1))
    w_area = _full_area(af, 2 * n, PAPER_BRANCH, cell_m)   # W depends on neither L_s nor x_M
    out = []
    for label, L_s, x_M in FIG8_CASES:
        out.append(workspace_summary(af, n, slider_length=L_s, x_M=x_M, eps=eps,
                                     slider=L_s is not None, cell_m=cell_m, label=label,
                                     w_area_m2=w_area))
        if progress is not None:
            progress()
    return out


# ---- pure numpy ---------------------------------------------------------------------------
def raster_area(points: np.ndarray, cell_m: float) -> float:
    """Area (m²) covered by points (N, 2), m: the number of distinct square cells of side
    ``cell_m`` they fall in, times the cell area (accurate when the points are denser than
    the cells)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.size == 0:
        return 0.0
    idx = np.floor(p / cell_m).astype(np.int64)
    idx -= idx.min(axis=0)
    keys = idx[:, 0] * (idx[:, 1].max() + 1) + idx[:, 1]
    return float(np.unique(keys).size * cell_m * cell_m)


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


def _full_area(af: Airframe, n: int, branch: int, cell_m: float) -> float:
    """Area of W over Q_a = [0, 2π)², in row chunks to bound memory."""
    g = np.linspace(0.0, _TWO_PI, n, endpoint=False)
    cells = np.empty(0, dtype=np.int64)
    off = 4.0   # m: shifts cell indices positive (the arm reaches < 1.5 m)
    stride = 1 << 20
    step = max(1, 400_000 // n)
    for i in range(0, n, step):
        Q1, Q2 = np.meshgrid(g[i:i + step], g, indexing="ij")
        fk = forward_kinematics(af, np.stack([Q1, Q2], axis=-1), branch)
        p = fk.brush[fk.ok]
        idx = np.floor((p + off) / cell_m).astype(np.int64)
        cells = np.union1d(cells, idx[:, 0] * stride + idx[:, 1])
    return float(cells.size * cell_m * cell_m)
