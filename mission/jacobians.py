"""Differential kinematics of the arm (section IV-A3, eq 12, Appendix), with MODEL-NOTES fixes.

All Jacobians are with respect to the **link** angles q_a = (q1, q2) of the equations, in F_M
(x forward, z down), SI. With respect to servo angles (q_servo = π − q) every q_a column changes
sign. s_ij = sin(q_i − q_j), s_i = sin q_i, c_i = cos q_i. Near q3 = q4 (s34 → 0) the five-bar is
singular and the entries grow without bound (inf/NaN exactly on it).
"""

from __future__ import annotations

import numpy as np

from mission.airframe import Airframe
from mission.cog import component_masses
from mission.kinematics import PAPER_BRANCH, forward_kinematics

__all__ = [
    "brush_jacobian",
    "cog_jacobian",
    "cog_jacobian_eq12",
    "passive_jacobian",
    "slider_cog_jacobian",
    "task_jacobian",
    "tip_jacobian",
]


def passive_jacobian(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> np.ndarray:
    """J_{q_a}^{q_p} (..., 2, 2): q̇_p = J q̇_a (Appendix; correct as printed, MODEL-NOTES 9).

    J = 1/(L3 L4 s34) [[−L1 L4 s14, L2 L4 s24], [−L1 L3 s13, L2 L3 s23]], rad/rad.
    """
    q = forward_kinematics(af, q_a, branch).q
    return _passive_jacobian(af.link_lengths, q)


def tip_jacobian(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> np.ndarray:
    """Jacobian of the five-bar tip (x, z) w.r.t. q_a, (..., 2, 2), m/rad.

    Rows 1 and 3 of the paper's J_{q_a}^{x_n}: (1/s34) [[L1 s4 s13, −L2 s3 s24],
    [−L1 c4 s13, L2 c3 s24]] (MODEL-NOTES 7: right for the tip).
    """
    q = forward_kinematics(af, q_a, branch).q
    return _tip_jacobian(af.link_lengths, q)


def brush_jacobian(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> np.ndarray:
    """End-effector Jacobian J_{q_a}^{x_n} (..., 3, 2): rows d(x_n, z_n, ψ_n)/dq_a in F_M.

    Corrected per MODEL-NOTES 7: ψ̇_n = q̇4 = (−L1 s13, L2 s23)/(L4 s34) q̇_a (the paper prints
    the q̇3 row), and the brush point adds d_n (−sin ψ_n, cos ψ_n) q̇4 to the tip rows. Units:
    m/rad (rows 1-2), rad/rad (row 3). The paper's y row (always 0) is left out.
    """
    fk = forward_kinematics(af, q_a, branch)
    return _brush_jacobian(af.link_lengths, fk.q, af.alpha_n, af.brush.d_n_m)


def cog_jacobian(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH,
                 compensator: bool = True) -> np.ndarray:
    """CoG Jacobian J_{q_a}^{p̄} (..., 2, 2) m/rad: d(p̄_x, p̄_z)/dq_a in F_M.

    Computed from the component sum of (1): (1/m_T) Σ_{links, brush} m_k ∂p̄_k/∂q (via the
    passive Jacobian); equal to (12) with the MODEL-NOTES 8 fixes (:func:`cog_jacobian_eq12`).
    """
    fk = forward_kinematics(af, q_a, branch)
    q = fk.q
    L = af.link_lengths
    m, names = component_masses(af, compensator)
    mk = dict(zip(names, m))
    m_T = m.sum()
    Jp = _passive_jacobian(L, q)
    perp = np.stack([-np.sin(q), np.cos(q)], axis=-1)          # (..., 4, 2): d e_i / dq_i
    z = np.zeros((*q.shape[:-1], 2))
    col1 = np.stack([perp[..., 0, :], z], axis=-1)             # d(L·e1)/dq_a per unit length
    col2 = np.stack([z, perp[..., 1, :]], axis=-1)
    d_e3 = perp[..., 2, :, None] * Jp[..., 0, None, :]         # d e3/dq_a (..., 2, 2)
    d_e4 = perp[..., 3, :, None] * Jp[..., 1, None, :]
    J_tip = L[0] * col1 + L[2] * d_e3
    psi = q[..., 3] + af.alpha_n
    d_epsi = np.stack([-np.sin(psi), np.cos(psi)], axis=-1)[..., :, None] * Jp[..., 1, None, :]
    total = (mk["link1"] * 0.5 * L[0] * col1
             + mk["link2"] * 0.5 * L[1] * col2
             + mk["link3"] * (L[0] * col1 + 0.5 * L[2] * d_e3)
             + mk["link4"] * (L[1] * col2 + 0.5 * L[3] * d_e4)
             + mk["brush"] * (J_tip + 0.5 * af.brush.d_n_m * d_epsi))
    return total / m_T


def cog_jacobian_eq12(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH,
                      with_brush_rotation: bool = True) -> np.ndarray:
    """The closed form (12), corrected (MODEL-NOTES 8), (..., 2, 2) m/rad.

    (1/(2 m_T s34)) [[L1(−m'_1 s1 s34 + m'_E s4 s13), −L2(m'_2 s2 s34 + m'_E s3 s24)],
                     [L1( m'_1 c1 s34 − m'_E c4 s13),  L2(m'_2 c2 s34 + m'_E c3 s24)]]
    with m'_E = m3 + m4 + 2 m_n, m'_1 = m1 + m3, m'_2 = m2 + m4; the (x, q2) entry carries the
    leading minus the paper drops, and ``with_brush_rotation`` adds the dropped term
    (m_n d_n / (2 m_T)) (−sin ψ_n, cos ψ_n) ⊗ ∂q4/∂q_a.
    """
    fk = forward_kinematics(af, q_a, branch)
    q = fk.q
    L = af.link_lengths
    m, names = component_masses(af, True)
    mk = dict(zip(names, m))
    m_T = m.sum()
    m1p = mk["link1"] + mk["link3"]
    m2p = mk["link2"] + mk["link4"]
    mEp = mk["link3"] + mk["link4"] + 2 * mk["brush"]
    s, c = np.sin(q), np.cos(q)
    s34 = np.sin(q[..., 2] - q[..., 3])
    s13 = np.sin(q[..., 0] - q[..., 2])
    s24 = np.sin(q[..., 1] - q[..., 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 1.0 / (2 * m_T * s34)
        J = np.empty((*q.shape[:-1], 2, 2))
        J[..., 0, 0] = k * L[0] * (-m1p * s[..., 0] * s34 + mEp * s[..., 3] * s13)
        J[..., 0, 1] = -k * L[1] * (m2p * s[..., 1] * s34 + mEp * s[..., 2] * s24)
        J[..., 1, 0] = k * L[0] * (m1p * c[..., 0] * s34 - mEp * c[..., 3] * s13)
        J[..., 1, 1] = k * L[1] * (m2p * c[..., 1] * s34 + mEp * c[..., 2] * s24)
    if with_brush_rotation:
        Jp = _passive_jacobian(L, q)
        psi = q[..., 3] + af.alpha_n
        r = np.stack([-np.sin(psi), np.cos(psi)], axis=-1)
        J = J + (mk["brush"] * af.brush.d_n_m / (2 * m_T)) * r[..., :, None] * Jp[..., 1, None, :]
    return J


def slider_cog_jacobian(af: Airframe) -> np.ndarray:
    """J_{d_c}^{p̄} = (m_c/m_T)(−1, 0), (2,) dimensionless (correct as printed, MODEL-NOTES 8)."""
    m, _ = component_masses(af, True)
    return np.array([-af.slider.m_c_kg / m.sum(), 0.0])


def task_jacobian(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> np.ndarray:
    """J_{η_a}^{x_M} (..., 5, 3): rows (x_n, z_n, ψ_n, p̄_x, p̄_z), columns (q1, q2, d_c).

    The block matrix of section IV-A3: [[J^{x_n}, 0], [J^{p̄}_{q_a}, J^{p̄}_{d_c}]].
    """
    Jn = brush_jacobian(af, q_a, branch)
    Jc = cog_jacobian(af, q_a, branch)
    shape = Jn.shape[:-2]
    out = np.zeros((*shape, 5, 3))
    out[..., :3, :2] = Jn
    out[..., 3:, :2] = Jc
    out[..., 3:, 2] = slider_cog_jacobian(af)
    return out


# ---- pure numpy -------------------------------------------------------------------------
def _passive_jacobian(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    q1, q2, q3, q4 = (q[..., i] for i in range(4))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 1.0 / (L[2] * L[3] * np.sin(q3 - q4))
        J = np.empty((*q.shape[:-1], 2, 2))
        J[..., 0, 0] = -k * L[0] * L[3] * np.sin(q1 - q4)
        J[..., 0, 1] = k * L[1] * L[3] * np.sin(q2 - q4)
        J[..., 1, 0] = -k * L[0] * L[2] * np.sin(q1 - q3)
        J[..., 1, 1] = k * L[1] * L[2] * np.sin(q2 - q3)
    return J


def _tip_jacobian(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    q1, q2, q3, q4 = (q[..., i] for i in range(4))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 1.0 / np.sin(q3 - q4)
        s13, s24 = np.sin(q1 - q3), np.sin(q2 - q4)
        J = np.empty((*q.shape[:-1], 2, 2))
        J[..., 0, 0] = k * L[0] * np.sin(q4) * s13
        J[..., 0, 1] = -k * L[1] * np.sin(q3) * s24
        J[..., 1, 0] = -k * L[0] * np.cos(q4) * s13
        J[..., 1, 1] = k * L[1] * np.cos(q3) * s24
    return J


def _brush_jacobian(L: np.ndarray, q: np.ndarray, alpha_n: float, d_n: float) -> np.ndarray:
    Jp = _passive_jacobian(L, q)
    Jt = _tip_jacobian(L, q)
    psi = q[..., 3] + alpha_n
    r = np.stack([-np.sin(psi), np.cos(psi)], axis=-1)
    J = np.empty((*q.shape[:-1], 3, 2))
    J[..., :2, :] = Jt + d_n * r[..., :, None] * Jp[..., 1, None, :]
    J[..., 2, :] = Jp[..., 1, :]
    return J
