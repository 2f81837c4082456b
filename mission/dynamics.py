"""Reduced-order pitch / slider dynamics (22)-(24), the dynamic law (25) and its outer loop (26).

The model of section IV-B for the hovering (or hook-hung) machine: the body pitches about a pivot
(the hexacopter centre in flight, the hook on the bench), the arm follows a prescribed q_a(t)
(its servos are stiff position controllers), the counterweight slides on a belt driven by the DC
motor of section II-F. Generalised coordinates θ (pitch, nose-up positive: a rotation about +y of
F_B, x forward, z down) and d_c (counterweight position from the slider start, eq 1).

With p_k the component CoGs relative to the pivot in body axes (x, z down), the Lagrangian gives

* pitch (22): J θ̈ + b d̈_c + Q1 + (Q2 − 2 m_c x_c ḋ_c) θ̇ + g Σ_K m_k (x_k cθ + z_k sθ)
  = τ_ext, with J = J_fix + I_pc + Σ_K (m_k |p_k|² + I_k), b = I_pc/r_p − m_c z_c,
  Q1 = Σ_{K*} m_k (R0 p_k)ᵀ p̈_k − Σ I_k q̈_k = Σ m_k (z_k ẍ_k − x_k z̈_k) − Σ I_k q̈_k and
  Q2 = 2 Σ_{K*} m_k p_kᵀ ṗ_k (the paper's Q1, Q2 of section V; its (R0 J q̇)ᵀ J q̇ term is
  identically zero; I_k are the links' and the brush's own inertias, rods about their centres);
* slider (23), divided by r_p: b θ̈ + (m_c + I_p/r_p²) d̈_c + m_c x_c θ̇² − m_c g sθ + b_c ḋ_c
  = τ_m/r_p − F_f. The Lagrangian gives the gravity term m_c g r_p sθ (times r_p) where the paper
  prints m_c g h_c sθ: with the rail tilted by θ the counterweight slides along it;
* motor (MODEL-NOTES typo 10): L_m di/dt = −R_m i − K_e ḋ_c/r_p + V_m, τ_m = K_t i.

As in section IV-B the belt is taken as rigid (d_c = r_p φ_p1 = r_p φ_p2, so the stiffnesses
k1..k3 of (20) drop out; two 60 kN/m GT2 spans on a 100 g platform resonate near 170 Hz, far above
everything here). The slider sees the pulley inertia I_p (pulley plus rotor reflected at the
output shaft); the pitch coupling uses ``I_pc`` (see :class:`ReducedModel`), which is the paper's
single I_py unless the airframe gives ``slider.I_p_body_kgm2``. Everything is SI; positions m,
angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.airframe import Airframe
from mission.cog import component_cogs, hexacopter_centre
from mission.errors import KinematicsError
from mission.kinematics import (
    BRANCHES,
    PAPER_BRANCH,
    fk_floats,
    forward_kinematics,
    joint_xz,
    wrap_angle,
)

_TWO_PI = 2.0 * math.pi

__all__ = [
    "GRAVITY",
    "ArmTerms",
    "ReducedModel",
    "accelerations",
    "accelerations_scalar",
    "arm_terms",
    "closed_loop_matrix",
    "dynamic_law",
    "equilibrium_pitch",
    "gravity_torque",
    "motor_current_step",
    "outer_loop_gains",
    "pitch_acceleration_24",
    "rod_inertias",
]

GRAVITY = 9.81
"""g, m/s² (section II-F)."""

_ROD_NAMES = ("link1", "link2", "link3", "link4", "brush")


@dataclass(frozen=True)
class ReducedModel:
    """Constants of the reduced-order model (22)-(23) for one airframe and pivot (SI).

    ``pivot`` is the pitch axis in F_B (x, z down) relative to the hexacopter centre, m.
    ``X0``, ``z_c``: the counterweight CoG at d_c = 0 relative to the pivot (x_c = X0 − d_c).
    ``J_fix``: pitch inertia of what (22) does not list (hexacopter, bench structure), kg·m².
    ``I_pc``: the pulley inertia in the pitch-slider coupling b = I_pc/r_p − m_c z_c. The paper
    uses its I_py in both places, right for a bare pulley; behind a gearbox of ratio N the
    slider sees the reflected N² I_rotor (``I_p``) but the body only N I_rotor (the rotor's own
    angular momentum), so a geared build may pass a smaller ``coupling_inertia``.
    """

    m_c: float
    I_p: float
    r_p: float
    b_c: float
    mu_f: float
    J_fix: float
    b_pivot: float
    X0: float
    z_c: float
    K_t: float
    K_e: float
    R_m: float
    L_m: float
    V_supply: float
    d_min: float
    d_max: float
    pivot: tuple[float, float]
    I_pc: float

    @classmethod
    def from_airframe(cls, af: Airframe, *, pivot: tuple[float, float] = (0.0, 0.0),
                      fixed_inertia: float | None = None,
                      pivot_damping: float | None = None,
                      coupling_inertia: float | None = None) -> ReducedModel:
        """Model constants from the airframe; ``fixed_inertia`` defaults to the hexacopter's
        I_yy (flight), ``pivot_damping`` (N·m·s) to 0, ``coupling_inertia`` to the airframe's
        ``slider.I_p_body_kgm2`` (or I_p when the file leaves it out: the paper's model)."""
        s = af.slider
        J = af.joint_positions[0]
        pc = np.array([J[0] - s.d_x_m, J[1] + s.h_c_m]) - hexacopter_centre(af) - np.asarray(pivot)
        return cls(
            m_c=s.m_c_kg, I_p=s.I_p_kgm2, r_p=s.r_p_m, b_c=s.b_c_ns_m, mu_f=s.mu_f,
            J_fix=float(af.hexacopter.Iyy_kgm2 if fixed_inertia is None else fixed_inertia),
            b_pivot=float(0.0 if pivot_damping is None else pivot_damping),
            X0=float(pc[0]), z_c=float(pc[1]), K_t=s.K_t, K_e=s.K_e, R_m=s.R_m_ohm,
            L_m=s.L_m_h, V_supply=s.supply_voltage_v, d_min=s.d_c_min_m, d_max=s.d_c_max_m,
            pivot=(float(pivot[0]), float(pivot[1])),
            I_pc=float(coupling_inertia if coupling_inertia is not None
                       else s.I_p_kgm2 if s.I_p_body_kgm2 is None else s.I_p_body_kgm2))


@dataclass(frozen=True)
class ArmTerms:
    """The arm's share of (22)/(24) at given q_a, q̇_a, q̈_a: sums over K* = K \\ {c}.

    Arrays of the leading shape of q_a. ``Mx``, ``Mz``: Σ m_k x_k, Σ m_k z_k (kg·m);
    ``S2``: Σ (m_k |p_k|² + I_k) (kg·m²); ``Q1`` (N·m) and ``Q2`` (kg·m²/s) as in section V.
    Positions relative to the pivot, body axes (x forward, z down).
    """

    Mx: np.ndarray
    Mz: np.ndarray
    S2: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray


def rod_inertias(af: Airframe) -> np.ndarray:
    """Own pitch inertias I_k (kg·m²) of links 1-4 and the brush, slender rods about their
    centres: m L²/12 (the brush as a rod of length d_n). Order: link1..link4, brush."""
    a, L = af.arm, af.link_lengths
    m = np.array([a.m1_kg, a.m2_kg, a.m3_kg, a.m4_kg, af.brush.m_n_kg])
    ln = np.array([*L, af.brush.d_n_m])
    return m * ln ** 2 / 12.0


def arm_terms(af: Airframe, q_a: np.ndarray, q_a_dot: np.ndarray | None = None,
              q_a_ddot: np.ndarray | None = None, *, pivot: tuple[float, float] = (0.0, 0.0),
              branch: int = PAPER_BRANCH, h: float = 1e-3) -> ArmTerms:
    """Arm terms of (22)/(24) for link angles ``q_a`` (..., 2) rad, rates ``q_a_dot`` (rad/s)
    and accelerations ``q_a_ddot`` (rad/s²) (zero when ``None``), pivot in F_B (m).

    Component velocities and accelerations come from the arm model itself (eq 1 through
    :func:`mission.cog.component_cogs`) along the quadratic path q(±h) = q ± q̇h + q̈h²/2, by
    central differences (exact for the path to O(h²)); so do the passive joint rates (eqs 6-8).
    """
    q = np.asarray(q_a, dtype=float)
    qd = np.zeros_like(q) if q_a_dot is None else np.broadcast_to(q_a_dot, q.shape)
    qdd = np.zeros_like(q) if q_a_ddot is None else np.broadcast_to(q_a_ddot, q.shape)
    path = np.stack([q - qd * h + 0.5 * qdd * h * h, q, q + qd * h + 0.5 * qdd * h * h])
    if q.shape == (2,):
        return _arm_terms_point(af, path, pivot, branch, h)
    m, p, names = component_cogs(af, path, 0.0, branch, True)
    keep = np.array([n != "counterweight" for n in names])
    m, p = m[keep], p[..., keep, :] - hexacopter_centre(af) - np.asarray(pivot)
    if not np.all(np.isfinite(p)):
        raise KinematicsError("arm_terms: the five-bar does not assemble at these q_a")
    p0 = p[1]
    v = (p[2] - p[0]) / (2 * h)
    acc = (p[2] - 2 * p[1] + p[0]) / (h * h)
    x, z = p0[..., 0], p0[..., 1]
    Mx = np.einsum("k,...k->...", m, x)
    Mz = np.einsum("k,...k->...", m, z)
    I = rod_inertias(af)
    S2 = np.einsum("k,...k->...", m, x * x + z * z) + I.sum()
    # own rotation of the rods: link angles q1..q4, the brush turns with q4 (ψ_n = q4 + α_n)
    qa = forward_kinematics(af, path, branch).q
    ang = np.concatenate([qa, qa[..., 3:4]], axis=-1)
    dm, dp = wrap_angle(ang[1] - ang[0]), wrap_angle(ang[2] - ang[1])
    ang_dd = (dp - dm) / (h * h)
    Q1 = (np.einsum("k,...k->...", m, z * acc[..., 0] - x * acc[..., 1])
          - np.einsum("k,...k->...", I, ang_dd))
    Q2 = 2.0 * np.einsum("k,...k->...", m, x * v[..., 0] + z * v[..., 1])
    return ArmTerms(Mx=Mx, Mz=Mz, S2=S2, Q1=Q1, Q2=Q2)


_POINT_CONSTS: dict[int, tuple[Airframe, tuple]] = {}


def _point_consts(af: Airframe) -> tuple:
    """Per-airframe constants of :func:`_arm_terms_point` as floats, kept per (frozen) airframe
    object: (names of K* in component order, their masses kg, rod inertias kg·m² (link1..4,
    brush), hexacopter centre x, z m, rail CoG x, z m)."""
    hit = _POINT_CONSTS.get(id(af))
    if hit is not None and hit[0] is af:
        return hit[1]
    if len(_POINT_CONSTS) >= 64:
        _POINT_CONSTS.clear()
    m, _p, names = component_cogs(af, np.zeros(2), 0.0, PAPER_BRANCH, True)
    keep = [(n, mk) for n, mk in zip(names, m.tolist()) if n != "counterweight"]
    hc = hexacopter_centre(af)
    rail = af.slider.rail_cog_m
    c = (tuple(n for n, _ in keep), tuple(mk for _, mk in keep), tuple(rod_inertias(af).tolist()),
         float(hc[0]), float(hc[1]), float(rail[0]), float(rail[1]))
    _POINT_CONSTS[id(af)] = (af, c)
    return c


def _pose_cogs(af: Airframe, q1: float, q2: float, branch: int, names: tuple[str, ...],
               rail: tuple[float, float]) -> tuple[list[tuple[float, float]], tuple[float, ...]]:
    """CoGs of K* (F_M, m; in ``names`` order) and the link angles (q1, q2, q3, q4) rad of one
    pose: :func:`mission.cog.component_cogs`'s single-pose terms, the same float operations."""
    q3, q4, e1x, e1z, e2x, e2z, tx, tz, psi, _ok = fk_floats(af, q1, q2, branch)
    a = af.arm
    j1x, j1z, j2x, j2z = joint_xz(af)
    d_n = af.brush.d_n_m
    pos = {
        "base": (0.0, 0.0), "servo1": (j1x, j1z), "servo2": (j2x, j2z), "rail": rail,
        "link1": (j1x + 0.5 * a.L1_m * math.cos(q1), j1z + 0.5 * a.L1_m * math.sin(q1)),
        "link2": (j2x + 0.5 * a.L2_m * math.cos(q2), j2z + 0.5 * a.L2_m * math.sin(q2)),
        "link3": (e1x + 0.5 * a.L3_m * math.cos(q3), e1z + 0.5 * a.L3_m * math.sin(q3)),
        "link4": (e2x + 0.5 * a.L4_m * math.cos(q4), e2z + 0.5 * a.L4_m * math.sin(q4)),
        "brush": (tx + 0.5 * d_n * math.cos(psi), tz + 0.5 * d_n * math.sin(psi)),
    }
    return [pos[n] for n in names], (q1, q2, q3, q4)


def _arm_terms_point(af: Airframe, path: np.ndarray, pivot: tuple[float, float], branch: int,
                     h: float) -> ArmTerms:
    """:func:`arm_terms` of one pose (the dynamic law asks at every control tick): the same sums
    over K* with plain floats, one FK per pose of the path (tests/mission/test_dynamics.py holds
    it to the batch path)."""
    if branch not in BRANCHES:
        raise KinematicsError(f"branch must be +1 (paper) or -1, got {branch!r}")
    (a1, a2), (b1, b2), (c1, c2) = path.tolist()
    if not all(map(math.isfinite, (a1, a2, b1, b2, c1, c2))):
        raise KinematicsError("q_a must be finite")
    names, masses, inertias, hcx, hcz, r0, r1 = _point_consts(af)
    rail = (r0, r1)
    pm, qm = _pose_cogs(af, a1, a2, branch, names, rail)
    p0, q0 = _pose_cogs(af, b1, b2, branch, names, rail)
    pp, qp = _pose_cogs(af, c1, c2, branch, names, rail)
    if not all(math.isfinite(v) for pts in (pm, p0, pp) for xz in pts for v in xz):
        raise KinematicsError("arm_terms: the five-bar does not assemble at these q_a")
    ox, oz = hcx + float(pivot[0]), hcz + float(pivot[1])
    Mx = Mz = S2 = Q1 = Q2 = 0.0
    for k, mk in enumerate(masses):
        x, z = p0[k][0] - ox, p0[k][1] - oz
        xm, zm = pm[k][0] - ox, pm[k][1] - oz
        xp, zp = pp[k][0] - ox, pp[k][1] - oz
        vx, vz = (xp - xm) / (2 * h), (zp - zm) / (2 * h)
        ax, az = (xp - 2 * x + xm) / (h * h), (zp - 2 * z + zm) / (h * h)
        Mx += mk * x
        Mz += mk * z
        S2 += mk * (x * x + z * z)
        Q1 += mk * (z * ax - x * az)
        Q2 += mk * (x * vx + z * vz)
    S2 += sum(inertias)
    for i, Ik in enumerate(inertias):   # link angles q1..q4; the brush turns with q4
        j = min(i, 3)
        dm = math.pi - (math.pi - (q0[j] - qm[j])) % _TWO_PI   # wrap_angle
        dp = math.pi - (math.pi - (qp[j] - q0[j])) % _TWO_PI
        Q1 -= Ik * (dp - dm) / (h * h)
    f = np.float64
    return ArmTerms(Mx=f(Mx), Mz=f(Mz), S2=f(S2), Q1=f(Q1), Q2=f(2.0 * Q2))


def accelerations(model: ReducedModel, arm: ArmTerms, theta: np.ndarray, theta_dot: np.ndarray,
                  d_c: np.ndarray, d_c_dot: np.ndarray, tau_m: np.ndarray,
                  tau_ext: np.ndarray | float = 0.0, friction_v_eps: float = 1e-3
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(θ̈ rad/s², d̈_c m/s²) of the coupled pitch (22) and slider (23) equations.

    ``tau_m``: motor torque at the pulley (N·m); ``tau_ext``: other pitch torques on the body
    (N·m, e.g. the brush). Pivot damping ``b_pivot`` θ̇ and the rail friction μ_f m_c g (smoothed
    over ``friction_v_eps`` m/s, section II-F) are included. Vectorised over all arguments.
    """
    M = model
    g = GRAVITY
    st, ct = np.sin(theta), np.cos(theta)
    xc = M.X0 - d_c
    J = M.J_fix + M.I_pc + arm.S2 + M.m_c * (xc * xc + M.z_c * M.z_c)
    b = M.I_pc / M.r_p - M.m_c * M.z_c
    m_eff = M.m_c + M.I_p / M.r_p ** 2
    grav = g * ((arm.Mx + M.m_c * xc) * ct + (arm.Mz + M.m_c * M.z_c) * st)
    f1 = (-arm.Q1 - (arm.Q2 - 2.0 * M.m_c * xc * d_c_dot) * theta_dot - grav
          - M.b_pivot * theta_dot + tau_ext)
    friction = M.mu_f * M.m_c * g * np.tanh(d_c_dot / friction_v_eps)
    f2 = (tau_m / M.r_p - M.b_c * d_c_dot - M.m_c * xc * theta_dot ** 2
          + M.m_c * g * st - friction)
    det = J * m_eff - b * b
    return (m_eff * f1 - b * f2) / det, (J * f2 - b * f1) / det


def accelerations_scalar(model: ReducedModel, Mx: float, Mz: float, S2: float, Q1: float,
                         Q2: float, theta: float, theta_dot: float, d_c: float, d_c_dot: float,
                         tau_m: float, tau_ext: float = 0.0, friction_v_eps: float = 1e-3
                         ) -> tuple[float, float]:
    """:func:`accelerations` for one state in plain floats (the same equations (22)-(23)): the
    integrator's inner loop calls it four times per step, where numpy scalars would cost ten
    times more. ``Mx`` .. ``Q2`` are the fields of :class:`ArmTerms` at this instant."""
    M = model
    g = GRAVITY
    st, ct = math.sin(theta), math.cos(theta)
    xc = M.X0 - d_c
    mc = M.m_c
    J = M.J_fix + M.I_pc + S2 + mc * (xc * xc + M.z_c * M.z_c)
    b = M.I_pc / M.r_p - mc * M.z_c
    m_eff = mc + M.I_p / (M.r_p * M.r_p)
    grav = g * ((Mx + mc * xc) * ct + (Mz + mc * M.z_c) * st)
    f1 = -Q1 - (Q2 - 2.0 * mc * xc * d_c_dot) * theta_dot - grav - M.b_pivot * theta_dot + tau_ext
    f2 = (tau_m / M.r_p - M.b_c * d_c_dot - mc * xc * theta_dot * theta_dot + mc * g * st
          - M.mu_f * mc * g * math.tanh(d_c_dot / friction_v_eps))
    det = J * m_eff - b * b
    return (m_eff * f1 - b * f2) / det, (J * f2 - b * f1) / det


def pitch_acceleration_24(model: ReducedModel, arm: ArmTerms, theta: np.ndarray,
                          theta_dot: np.ndarray, d_c: np.ndarray, v_c: np.ndarray
                          ) -> np.ndarray:
    """θ̈ (rad/s²) of (24): the pitch equation (22) with the slider at constant speed
    (d̈_c = 0, ḋ_c = v_c m/s), pivot damping included. This is the plant the dynamic law (25)
    linearises."""
    M = model
    xc = M.X0 - d_c
    J = M.J_fix + M.I_pc + arm.S2 + M.m_c * (xc * xc + M.z_c * M.z_c)
    grav = GRAVITY * ((arm.Mx + M.m_c * xc) * np.cos(theta)
                      + (arm.Mz + M.m_c * M.z_c) * np.sin(theta))
    return (-arm.Q1 - (arm.Q2 - 2.0 * M.m_c * xc * v_c) * theta_dot - grav
            - M.b_pivot * theta_dot) / J


def motor_current_step(model: ReducedModel, i_m: float, V_m: float, d_c_dot: float,
                       dt: float) -> float:
    """Motor current after ``dt`` s of L_m di/dt = −R_m i − K_e ḋ_c/r_p + V_m (section IV-B,
    back-emf as MODEL-NOTES typo 10), ḋ_c held: exact exponential step (A). The electrical time
    constant L_m/R_m (0.25 ms for the paper-bench motor) is shorter than a 1 ms mechanical
    step, so an explicit integrator would be unstable there; this one is exact for any ``dt``."""
    i_inf = (V_m - model.K_e * d_c_dot / model.r_p) / model.R_m
    return i_inf + (i_m - i_inf) * math.exp(-dt * model.R_m / model.L_m)


def gravity_torque(model: ReducedModel, arm: ArmTerms, theta: np.ndarray,
                   d_c: np.ndarray) -> np.ndarray:
    """Gravitational torque about the pivot, −g Σ_K m_k (x_k cθ + z_k sθ), N·m (the term of
    (22)/(24), = −m_T g (p̄_x cθ + p̄_z sθ); Fig. 22). Nose-up positive."""
    xc = model.X0 - d_c
    return -GRAVITY * ((arm.Mx + model.m_c * xc) * np.cos(theta)
                       + (arm.Mz + model.m_c * model.z_c) * np.sin(theta))


def equilibrium_pitch(model: ReducedModel, arm: ArmTerms, d_c: np.ndarray | float) -> np.ndarray:
    """Pitch (rad) where the gravity torque vanishes with the CoG below the pivot (the stable
    hanging equilibrium of the bench): θ = atan2(−M_x, M_z) over all of K."""
    Mx = arm.Mx + model.m_c * (model.X0 - np.asarray(d_c, dtype=float))
    Mz = arm.Mz + model.m_c * model.z_c
    return np.arctan2(-Mx, Mz)


def dynamic_law(af: Airframe, q_a: np.ndarray, theta: float, theta_dot: float, v: float, *,
                v_c: float = 0.0, q_a_dot: np.ndarray | None = None,
                q_a_ddot: np.ndarray | None = None, fixed_inertia: float | None = None,
                pivot: tuple[float, float] = (0.0, 0.0), d_c_inertia: float | None = None,
                arm: ArmTerms | None = None, model: ReducedModel | None = None) -> float:
    """Dynamic control law (25), corrected as MODEL-NOTES.md typo 11: the unsaturated slider
    set-point d_c,d (m) that makes (24) read θ̈ = v (rad/s²).

    u = X0 + z_c g sθ/(g cθ − 2 v_c θ̇)
          + [J_yy v + g Σ_{K*} m_k p_kᵀ(cθ, 0, sθ) + Q1 + Q2 θ̇] / (m_c (g cθ − 2 v_c θ̇)),

    with X0 = p_Mx^B + R1 cφ1 − d_x the counterweight x at d_c = 0 (pivot-relative) and z_c its
    height; θ (rad) and θ̇ (rad/s) measured; v_c the slider speed (m/s, constant-velocity
    assumption of section V). ``J_yy`` is evaluated with the counterweight at ``d_c_inertia``
    (default: the airframe's initial d_c; it enters only through J_yy v). At θ = θ̇ = v = 0
    and the arm at rest it is the static law (2) with the CoG reference over the pivot.
    Returns NaN where g cθ − 2 v_c θ̇ ≤ 0 (|θ| beyond 90°: the law is singular there).
    """
    if model is None:
        model = ReducedModel.from_airframe(af, pivot=pivot, fixed_inertia=fixed_inertia)
    if arm is None:
        arm = arm_terms(af, q_a, q_a_dot, q_a_ddot, pivot=model.pivot)
    g = GRAVITY
    den = g * math.cos(theta) - 2.0 * v_c * theta_dot
    if den <= 0:
        return math.nan
    dci = float(af.slider.d_c_initial_m if d_c_inertia is None else d_c_inertia)
    xc = model.X0 - dci
    J = model.J_fix + model.I_pc + float(arm.S2) + model.m_c * (xc * xc + model.z_c ** 2)
    bracket = (J * v + g * (float(arm.Mx) * math.cos(theta) + float(arm.Mz) * math.sin(theta))
               + float(arm.Q1) + float(arm.Q2) * theta_dot)
    return model.X0 + model.z_c * g * math.sin(theta) / den + bracket / (model.m_c * den)


def outer_loop_gains(omega: float) -> tuple[float, float, float]:
    """Gains (k1, k2, k3) of v = −(k1 θ + k2 θ̇ + k3 x3), x3 = ∫ −θ dt, placing the closed loop
    s³ + k2 s² + k1 s − k3 = 0 ((26) as corrected by MODEL-NOTES.md typo 12) at a triple pole
    −ω (rad/s): k2 = 3ω, k1 = 3ω², k3 = −ω³."""
    if not (math.isfinite(omega) and omega > 0):
        raise KinematicsError(f"outer_loop_gains: omega = {omega!r}: must be > 0 rad/s")
    return 3.0 * omega ** 2, 3.0 * omega, -omega ** 3


def closed_loop_matrix(k1: float, k2: float, k3: float) -> np.ndarray:
    """State matrix of the double integrator θ̈ = v under the outer loop, state (θ, θ̇, x3),
    ẋ3 = −θ: its eigenvalues are the roots of s³ + k2 s² + k1 s − k3 (section V)."""
    return np.array([[0.0, 1.0, 0.0],
                     [-k1, -k2, -k3],
                     [-1.0, 0.0, 0.0]])
