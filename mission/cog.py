"""Centre of gravity of the manipulator system (eq 1) and the static slider law (eqs 2 and 4).

The set K of components (Table 2) splits into the static set K_S (base, the two joint servos, the
slider rail with its motor and platform) and the dynamic set K_D (links 1-4, the brush, the
counterweight). Component CoGs p̄_k are in F_M (x forward, z down), m:

* p̄_1 = J1 + L1/2 e1, p̄_3 = J1 + L1 e1 + L3/2 e3; p̄_2 = J2 + L2/2 e2, p̄_4 = J2 + L2 e2 + L4/2 e4
* brush p̄_n = tip + d_n/2 (cos ψ_n, sin ψ_n), ψ_n = q4 + α_n (MODEL-NOTES typo 6)
* counterweight p̄_c = p̄_{M1} + (−d_x − d_c, h_c), p̄_{M1} = J1 (the joint-1 servo)

The CoG *reference* of the workspace and the static law (:func:`cog_reference`) is by default
the hexacopter centre, which lies at x = x_M in F_M (section III-B2: "the horizontal position of
the CoG reference is chosen to be p̄_x = x_M"; MODEL-NOTES: the hexacopter centre is 50 mm behind
the base, p_B^M,x = −50 mm); an airframe may instead hold the CoG of its initial pose
(``cog.reference = "initial-pose"``, section III-A's p̄_d at t = 0: the hook bench). The
hexacopter centre in F_M is p_B^M = (x_M, −h_M) and the body-frame CoG of (1) is
p̄_BM^B = p̄ − p_B^M.

``compensator=False`` everywhere means the machine without the CoG compensation mechanism (the
rail and the counterweight removed, Fig. 8 left).
"""

from __future__ import annotations

import math

import numpy as np

from mission.airframe import Airframe
from mission.errors import KinematicsError
from mission.kinematics import (
    BRANCHES,
    FK,
    PAPER_BRANCH,
    fk_floats,
    forward_kinematics,
    joint_xz,
    servo_to_link,
)

__all__ = [
    "COMPONENTS",
    "DYNAMIC_COMPONENTS",
    "STATIC_COMPONENTS",
    "cog_in_body",
    "cog_reference",
    "cog_shift_x",
    "cog_split",
    "component_cogs",
    "component_masses",
    "composite_inertia",
    "hexacopter_centre",
    "moment_without_counterweight",
    "saturate_slider",
    "setpoint_and_shift",
    "slider_limits",
    "static_law",
    "static_slider_setpoint",
    "system_cog",
    "total_mass",
]

STATIC_COMPONENTS = ("base", "servo1", "servo2", "rail")
DYNAMIC_COMPONENTS = ("link1", "link2", "link3", "link4", "brush", "counterweight")
COMPONENTS = STATIC_COMPONENTS + DYNAMIC_COMPONENTS
_COMPENSATOR = ("rail", "counterweight")


def component_masses(af: Airframe, compensator: bool = True) -> tuple[np.ndarray, tuple[str, ...]]:
    """Masses m_k (K,) kg of the components of K, in the order of the returned names (Table 2)."""
    b, a, s = af.base, af.arm, af.slider
    m = {"base": b.m_M_kg, "servo1": b.m_M1_kg, "servo2": b.m_M2_kg, "rail": s.m_s_kg,
         "link1": a.m1_kg, "link2": a.m2_kg, "link3": a.m3_kg, "link4": a.m4_kg,
         "brush": af.brush.m_n_kg, "counterweight": s.m_c_kg}
    names = tuple(n for n in COMPONENTS if compensator or n not in _COMPENSATOR)
    return np.array([m[n] for n in names]), names


def total_mass(af: Airframe, compensator: bool = True) -> float:
    """m_T = Σ_K m_k, kg (eq 1; 1285.3 g for Table 2)."""
    return float(component_masses(af, compensator)[0].sum())


def component_cogs(af: Airframe, q_a: np.ndarray, d_c: np.ndarray | float,
                   branch: int = PAPER_BRANCH, compensator: bool = True
                   ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """CoG of every component of K in F_M (eq 1): ``(masses (K,) kg, positions (..., K, 2) m,
    names)``. ``q_a`` (..., 2) link angles rad; ``d_c`` (...) counterweight position, m."""
    if np.shape(q_a) == (2,) and np.ndim(d_c) == 0:
        return _component_cogs_point(af, q_a, float(d_c), branch, compensator)
    if np.ndim(q_a) == 2 and len(q_a) <= 8 and np.ndim(d_c) == 0:
        # a handful of poses (the dynamic law's finite differences): pose by pose is cheaper
        rows = [_component_cogs_point(af, q, float(d_c), branch, compensator)
                for q in np.asarray(q_a, dtype=float)]
        return rows[0][0], np.stack([r[1] for r in rows]), rows[0][2]
    fk = forward_kinematics(af, q_a, branch)
    q = fk.q
    L = af.link_lengths
    J = af.joint_positions
    shape = q.shape[:-1]
    e = np.stack([np.cos(q), np.sin(q)], axis=-1)           # (..., 4, 2)
    el1, el2 = fk.elbows[..., 0, :], fk.elbows[..., 1, :]
    pos = {
        "base": np.zeros((*shape, 2)),
        "servo1": np.broadcast_to(J[0], (*shape, 2)),
        "servo2": np.broadcast_to(J[1], (*shape, 2)),
        "rail": np.broadcast_to(np.asarray(af.slider.rail_cog_m, dtype=float), (*shape, 2)),
        "link1": J[0] + 0.5 * L[0] * e[..., 0, :],
        "link2": J[1] + 0.5 * L[1] * e[..., 1, :],
        "link3": el1 + 0.5 * L[2] * e[..., 2, :],
        "link4": el2 + 0.5 * L[3] * e[..., 3, :],
        "brush": fk.brush_cog,
    }
    if compensator:
        d = np.broadcast_to(np.asarray(d_c, dtype=float), shape)
        pos["counterweight"] = np.stack(
            [J[0, 0] - af.slider.d_x_m - d, np.full(shape, J[0, 1] + af.slider.h_c_m)], axis=-1)
    masses, names = component_masses(af, compensator)
    return masses, np.stack([pos[n] for n in names], axis=-2), names


def _component_cogs_point(af: Airframe, q_a: np.ndarray, d_c: float, branch: int,
                          compensator: bool) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """:func:`component_cogs` of one configuration with plain floats (the supervisor and the
    static law ask at every tick); the same terms in the same order as the batch path."""
    q1, q2 = np.asarray(q_a, dtype=float).tolist()
    if not (math.isfinite(q1) and math.isfinite(q2)):
        raise KinematicsError("q_a must be finite")
    if branch not in BRANCHES:
        raise KinematicsError(f"branch must be +1 (paper) or -1, got {branch!r}")
    # FK (eqs 5-8) as floats: forward_kinematics' single-pose numbers without its arrays
    q3, q4, e1x, e1z, e2x, e2z, tx, tz, psi, _ok = fk_floats(af, q1, q2, branch)
    d_n = af.brush.d_n_m
    a = af.arm
    j1x, j1z, j2x, j2z = joint_xz(af)
    rail = af.slider.rail_cog_m
    pos = {
        "base": (0.0, 0.0), "servo1": (j1x, j1z), "servo2": (j2x, j2z),
        "rail": (float(rail[0]), float(rail[1])),
        "link1": (j1x + 0.5 * a.L1_m * math.cos(q1), j1z + 0.5 * a.L1_m * math.sin(q1)),
        "link2": (j2x + 0.5 * a.L2_m * math.cos(q2), j2z + 0.5 * a.L2_m * math.sin(q2)),
        "link3": (e1x + 0.5 * a.L3_m * math.cos(q3), e1z + 0.5 * a.L3_m * math.sin(q3)),
        "link4": (e2x + 0.5 * a.L4_m * math.cos(q4), e2z + 0.5 * a.L4_m * math.sin(q4)),
        "brush": (tx + 0.5 * d_n * math.cos(psi), tz + 0.5 * d_n * math.sin(psi)),
        "counterweight": (j1x - af.slider.d_x_m - d_c, j1z + af.slider.h_c_m),
    }
    masses, names = component_masses(af, compensator)
    return masses, np.array([pos[n] for n in names]), names


def system_cog(af: Airframe, q_a: np.ndarray, d_c: np.ndarray | float,
               branch: int = PAPER_BRANCH, compensator: bool = True) -> np.ndarray:
    """p̄ = Σ_K m_k p̄_k / m_T, the manipulator-system CoG (..., 2) in F_M, m (eq 1)."""
    m, p, _ = component_cogs(af, q_a, d_c, branch, compensator)
    return np.einsum("k,...kd->...d", m, p) / m.sum()


def composite_inertia(af: Airframe, q_a: np.ndarray, d_c: float,
                      branch: int = PAPER_BRANCH) -> np.ndarray:
    """Principal moments (Ixx, Iyy, Izz) of the whole flying machine about its composite CoG,
    kg·m², axes of F_B (x forward, y right, z down): the hexacopter's own inertia
    (``hexacopter.I*_kgm2``, about its centre, mass ``hexacopter.mass_kg`` there) plus every
    component of K as a point mass at its CoG of (1) (pose ``q_a`` (2,) rad, counterweight
    ``d_c`` m), moved to the composite CoG by the parallel-axis theorem. The arm lies in the
    x-z plane, so it adds to Iyy (and Izz) far more than to Ixx: the ratio Iyy/Ixx is what an
    autopilot tuned on the bare frame gets wrong in pitch (companion.tuning)."""
    m, p, _ = _component_cogs_point(af, np.asarray(q_a, dtype=float), float(d_c), branch, True)
    hx = af.hexacopter
    pts = np.vstack([p - hexacopter_centre(af), np.zeros((1, 2))])   # F_B x, z; hexa at 0
    mass = np.append(m, hx.mass_kg)
    c = mass @ pts / mass.sum()
    dx, dz = (pts - c).T
    return np.array([hx.Ixx_kgm2 + float(mass @ dz ** 2),
                     hx.Iyy_kgm2 + float(mass @ (dx ** 2 + dz ** 2)),
                     hx.Izz_kgm2 + float(mass @ dx ** 2)])


def hexacopter_centre(af: Airframe) -> np.ndarray:
    """p_B^M: the hexacopter centre in F_M, (x_M, −h_M), m (see the module docstring)."""
    return np.array([af.base.x_M_m, -af.base.h_M_m])


def cog_in_body(af: Airframe, q_a: np.ndarray, d_c: np.ndarray | float,
                branch: int = PAPER_BRANCH, compensator: bool = True) -> np.ndarray:
    """p̄_BM^B = p_M^B + p̄ (eq 1): the system CoG relative to the hexacopter centre, (..., 2) m,
    axes of F_M (F_B has the same orientation: identity rotation T_M^B)."""
    return system_cog(af, q_a, d_c, branch, compensator) - hexacopter_centre(af)


def cog_split(af: Airframe, q_a: np.ndarray, d_c: np.ndarray | float,
              branch: int = PAPER_BRANCH, compensator: bool = True
              ) -> tuple[np.ndarray, np.ndarray]:
    """The static/dynamic split of (1): ``(p̄_S, p̄_D)`` with p̄_S = p_M^B + Σ_{K_S} m_k p̄_k/m_T
    (constant, (2,)) and p̄_D = Σ_{K_D} m_k p̄_k(t)/m_T ((..., 2)); p̄_S + p̄_D = p̄_BM^B, m."""
    m, p, names = component_cogs(af, q_a, d_c, branch, compensator)
    m_T = m.sum()
    static = np.array([n in STATIC_COMPONENTS for n in names])
    p_S = -hexacopter_centre(af) + np.einsum("k,kd->d", m[static],
                                             p.reshape(-1, len(names), 2)[0][static]) / m_T
    p_D = np.einsum("k,...kd->...d", m[~static], p[..., ~static, :]) / m_T
    return p_S, p_D


def cog_reference(af: Airframe) -> float:
    """x of the CoG reference p̄_d in F_M, m, that the static law (2) and A3 use.

    ``af.cog.reference = "x_M"``: the hexacopter centre (section III-B2: "we set the reference as
    p̄_d = −p_M^B"), the flight choice. ``"initial-pose"``: the CoG of the unperturbed system at
    t = 0 (section III-A), i.e. of ``af.cog.reference_pose_servo_deg`` with the counterweight at
    ``af.slider.d_c_initial_m`` — the hook bench, which hangs level in that pose (section VI-A).
    """
    if af.cog.reference == "x_M":
        return float(af.base.x_M_m)
    q0 = servo_to_link(np.radians(np.asarray(af.cog.reference_pose_servo_deg, dtype=float)))
    return float(system_cog(af, q0, af.slider.d_c_initial_m)[0])


def cog_shift_x(af: Airframe, q_a: np.ndarray, d_c: np.ndarray | float,
                branch: int = PAPER_BRANCH, compensator: bool = True) -> np.ndarray:
    """Horizontal CoG offset p̄_x − x_M (...), m: what A3 bounds by [ε_l, ε_u] (section III-B1)."""
    return system_cog(af, q_a, d_c, branch, compensator)[..., 0] - cog_reference(af)


def moment_without_counterweight(af: Airframe, fk: FK, compensator: bool = True) -> np.ndarray:
    """Σ_{K*} m_k p̄_k (..., 2), kg·m in F_M, from a computed FK (K* = K minus the counterweight;
    the rail is included when ``compensator``). The fast path of (1)/(2) for grids: no (…, K, 2)
    stack is built."""
    L = af.link_lengths
    J = af.joint_positions
    q = fk.q
    a, b = af.arm, af.base
    c = np.cos(q)
    s_ = np.sin(q)
    e = [np.stack([c[..., i], s_[..., i]], axis=-1) for i in range(4)]
    el1, el2 = fk.elbows[..., 0, :], fk.elbows[..., 1, :]
    M = (b.m_M1_kg * J[0] + b.m_M2_kg * J[1]
         + a.m1_kg * (J[0] + 0.5 * L[0] * e[0]) + a.m2_kg * (J[1] + 0.5 * L[1] * e[1])
         + a.m3_kg * (el1 + 0.5 * L[2] * e[2]) + a.m4_kg * (el2 + 0.5 * L[3] * e[3])
         + af.brush.m_n_kg * fk.brush_cog)
    if compensator:
        M = M + af.slider.m_s_kg * np.asarray(af.slider.rail_cog_m, dtype=float)
    return M


def setpoint_and_shift(af: Airframe, fk: FK, compensator: bool = True,
                       reference_x: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """From a computed FK: (d_c, p̄_x − x_ref), m — the saturated static law (2)+(4) and the CoG
    offset it leaves (with ``compensator=False``: NaN and the bare arm's offset)."""
    ref = cog_reference(af) if reference_x is None else float(reference_x)
    Mx = moment_without_counterweight(af, fk, compensator)[..., 0]
    m_T = total_mass(af, compensator)
    if not compensator:
        return np.full(Mx.shape, np.nan), Mx / m_T - ref
    m_c = af.slider.m_c_kg
    x0 = af.joint_positions[0, 0] - af.slider.d_x_m        # p̄_c,x at d_c = 0
    d_star = x0 - (m_T * ref - Mx) / m_c
    lo, hi = slider_limits(af)
    d_c = np.clip(d_star, lo, hi)
    return d_c, (Mx + m_c * (x0 - d_c)) / m_T - ref


def static_slider_setpoint(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH,
                           reference_x: float | None = None) -> np.ndarray:
    """Unsaturated static law d_c* (...), m (eq 2, x component).

    p̄_{c,d} = −(1/m_c)[Σ_{K*} m_k p̄_k − m_T p̄_d] and p̄_c,x = J1_x − d_x − d_c give
    d_c* = J1_x − d_x − p̄_{c,d,x}. The reference p̄_d,x (m, F_M) defaults to x_M (the hexacopter
    centre, section III-B2); the bench experiment holds the CoG of its initial pose instead
    (section III-A: "p̄_d is the CoG of the unperturbed system at t = 0").
    """
    ref = cog_reference(af) if reference_x is None else float(reference_x)
    if np.shape(q_a) == (2,):
        # one pose (the static law at every control tick): the same arrays into the same
        # numpy operations, the per-airframe ones kept
        m_o, m_T, m_c, others, x0 = _static_consts(af)
        _m, p, _names = _component_cogs_point(af, q_a, 0.0, branch, True)
        moment = np.einsum("k,...k->...", m_o, p[others, 0])
        return x0 - (-(moment - m_T * ref) / m_c)
    m, p, names = component_cogs(af, q_a, 0.0, branch, True)
    k_c = names.index("counterweight")
    others = np.arange(len(names)) != k_c
    moment = np.einsum("k,...k->...", m[others], p[..., others, 0])
    p_cd_x = -(moment - m.sum() * ref) / m[k_c]
    return af.joint_positions[0, 0] - af.slider.d_x_m - p_cd_x


_STATIC: dict[int, tuple[Airframe, tuple]] = {}


def _static_consts(af: Airframe) -> tuple:
    """(m of K*, m_T, m_c, K* mask, J1_x − d_x) of :func:`static_slider_setpoint`, numpy
    values as it computes them, kept per (frozen) airframe object."""
    hit = _STATIC.get(id(af))
    if hit is not None and hit[0] is af:
        return hit[1]
    if len(_STATIC) >= 64:
        _STATIC.clear()
    m, names = component_masses(af, True)
    k_c = names.index("counterweight")
    others = np.arange(len(names)) != k_c
    c = (m[others], m.sum(), m[k_c], others, af.joint_positions[0, 0] - af.slider.d_x_m)
    _STATIC[id(af)] = (af, c)
    return c


def slider_limits(af: Airframe) -> tuple[float, float]:
    """Counterweight travel [L_c/2, L_s − L_c/2], m (eq 4, MODEL-NOTES typo 2)."""
    return af.slider.L_c_m / 2, af.slider.L_s_m - af.slider.L_c_m / 2


def saturate_slider(af: Airframe, d: np.ndarray | float) -> np.ndarray:
    """d_c = f(d_c*) (eq 4 as corrected: the third interval is [L_s − L_c/2, ∞)), m."""
    d = np.asarray(d, dtype=float)
    if np.any(np.isnan(d)):
        raise KinematicsError("slider set-point is NaN (pose does not assemble)")
    lo, hi = slider_limits(af)
    return np.clip(d, lo, hi)


def static_law(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH,
               reference_x: float | None = None) -> np.ndarray:
    """Static control law d_c = f(d_c*(q_a)) (eqs 2 and 4), m; NaN where FK does not assemble.

    ``reference_x`` as in :func:`static_slider_setpoint` (default x_M)."""
    d = static_slider_setpoint(af, q_a, branch, reference_x)
    lo, hi = slider_limits(af)
    return np.clip(d, lo, hi)
