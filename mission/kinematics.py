"""Five-bar kinematics of the arm in the manipulator frame F_M (paper eqs 5-10).

Conventions (MODEL-NOTES.md, "Conventions that reproduce the experiment"):

* F_M: origin at the manipulator-base CoG, x forward (towards the brush), **z down**, angles from
  +x towards +z. Joint i sits at J_i = R_i (cos φ_i, sin φ_i).
* ``q_a = (q1, q2)`` are **link** angles, q_link = π − q_servo (servo angles only at the edges).
* Chain 1: J_1 → L1 at q1 → L3 at q3 → tip.  Chain 2: J_2 → L2 at q2 → L4 at q4 → tip.
* Assembly branch of (8): ``branch = +1`` is the paper's (tip on the forward side,
  sin(q3 − q4) > 0), ``branch = −1`` the other one.
* The brush is rigid on link 4: ψ_n = q4 + α_n, brush point p_n = tip + d_n (cos ψ_n, sin ψ_n),
  brush CoG at tip + d_n/2 (cos ψ_n, sin ψ_n).

Everything is vectorised: ``q_a`` may have any leading shape ``(..., 2)``. Points are ``(..., 2)``
arrays (x, z) in metres in F_M. FK entries whose pose does not assemble carry ``ok = False`` and
NaN values; inverse kinematics reports every one of its four configurations with an ``ok`` flag and
a reason, and only :func:`solve_ik` (the scalar convenience) raises :class:`UnreachableError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.airframe import Airframe
from mission.errors import KinematicsError, UnreachableError

__all__ = [
    "BRANCHES",
    "FK",
    "IK",
    "IK_CONFIGS",
    "IK_LABELS",
    "PAPER_BRANCH",
    "PAPER_CONFIG",
    "PoseIK",
    "brush_effective_link",
    "brush_position",
    "fk_floats",
    "forward_kinematics",
    "inverse_kinematics",
    "inverse_kinematics_pose",
    "joint_xz",
    "link_to_servo",
    "passive_angles",
    "servo_to_link",
    "solve_ik",
    "stroke_direction",
    "wrap_angle",
]

PAPER_BRANCH = 1
"""Assembly branch of the paper (sin(q3 − q4) > 0; the '−' root for q3 in (8))."""
BRANCHES = (1, -1)

# The four IK configurations: the elbow sign of chain 2 (root of (10) for q2) and of chain 1
# (root of (10) for q1). q = atan2(b', a') + sign·acos(L'/√(a'²+b'²)) for each chain.
IK_CONFIGS: tuple[tuple[int, int], ...] = ((1, 1), (1, -1), (-1, 1), (-1, -1))
IK_LABELS: tuple[str, ...] = tuple(
    f"q1{'+' if s1 > 0 else '-'} q2{'+' if s2 > 0 else '-'}" for s1, s2 in IK_CONFIGS)
PAPER_CONFIG = 0
"""Index into :data:`IK_CONFIGS` of the configuration every pose of the paper uses
(checked by tests/mission/test_kinematics.py on the section VI poses)."""

_TWO_PI = 2.0 * math.pi
_SMALL_BATCH = 8   # up to this many poses FK goes point by point (numpy's per-call cost dominates)


# ---- thin result types --------------------------------------------------------------------
@dataclass(frozen=True)
class FK:
    """Forward kinematics of a batch of configurations (eqs 5-8), all in F_M, SI.

    ``q`` (..., 4) link angles (q1, q2, q3, q4) rad; ``elbows`` (..., 2, 2) the ends of L1 and L2;
    ``tip`` (..., 2) the five-bar tip; ``brush`` (..., 2) the brush point p_n; ``brush_cog``
    (..., 2); ``psi_n`` (...) rad; ``ok`` (...) bool (False where the chains cannot close: NaN).
    """

    q: np.ndarray
    elbows: np.ndarray
    tip: np.ndarray
    brush: np.ndarray
    brush_cog: np.ndarray
    psi_n: np.ndarray
    ok: np.ndarray
    branch: int


@dataclass(frozen=True)
class IK:
    """All four inverse-kinematics configurations of a batch of brush points (eqs 9-10).

    ``q`` (..., 4, 4): per configuration (axis -2, order :data:`IK_CONFIGS`) the link angles
    (q1..q4), rad, wrapped to (−π, π]; ``ok`` (..., 4) bool; ``branch`` (..., 4) the assembly
    branch (+1 paper, −1 other, 0 if not ok) each configuration lies on; ``reason`` (..., 4)
    object array, '' where ok (None when solved with ``reasons=False``); ``labels`` the
    configuration names.
    """

    q: np.ndarray
    ok: np.ndarray
    branch: np.ndarray
    reason: np.ndarray | None
    labels: tuple[str, ...] = IK_LABELS


@dataclass(frozen=True)
class PoseIK:
    """IK realising both p_n and ψ_n with α_n as an extra DoF (section IV-A1, after (10)).

    ``q`` (..., 4, 4) as in :class:`IK` for the five-bar tip p_n − d_n e^{jψ_n};
    ``alpha_n`` (..., 4) = ψ_n − q4 wrapped to (−π, π], rad; ``ok``, ``branch``, ``reason`` as IK.
    """

    q: np.ndarray
    alpha_n: np.ndarray
    ok: np.ndarray
    branch: np.ndarray
    reason: np.ndarray
    labels: tuple[str, ...] = IK_LABELS


# ---- public functions ---------------------------------------------------------------------
def servo_to_link(q_servo: np.ndarray | float) -> np.ndarray:
    """Servo angle → link angle of the equations: q = π − q_servo (rad, elementwise)."""
    return math.pi - np.asarray(q_servo, dtype=float)


def link_to_servo(q: np.ndarray | float) -> np.ndarray:
    """Link angle of the equations → servo angle: q_servo = π − q (rad, elementwise)."""
    return math.pi - np.asarray(q, dtype=float)


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (−π, π], rad."""
    a = np.asarray(a, dtype=float)
    return math.pi - np.mod(math.pi - a, _TWO_PI)


def passive_angles(af: Airframe, q_a: np.ndarray,
                   branch: int = PAPER_BRANCH) -> tuple[np.ndarray, np.ndarray]:
    """Passive angles q_p = (q3, q4) of the five-bar for active link angles q_a (eqs 6-8).

    ``q_a`` (..., 2) rad. Returns ``(q_p (..., 2) rad, ok (...) bool)``; where the two chains
    cannot close (|elbow₂ − elbow₁| > L3 + L4 or < |L3 − L4|) ``ok`` is False and q_p is NaN.
    Solved in the robust form of (8): q3 = ∠D − branch·acos((L3² + |D|² − L4²)/(2 L3 |D|)),
    D = elbow₂ − elbow₁, so that sin(q3 − q4) has the sign of ``branch``.
    """
    q = _check_qa(q_a)
    _check_branch(branch)
    return _passive(af, q, branch)[:2]


def forward_kinematics(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> FK:
    """Forward kinematics (eqs 5-8): passive angles, tip, brush point and ψ_n = q4 + α_n in F_M.

    ``q_a`` (..., 2) link angles, rad. See :class:`FK` for the fields (m, rad).
    """
    q = _check_qa(q_a)
    _check_branch(branch)
    if q.shape == (2,):
        return _fk_point(af, float(q[0]), float(q[1]), branch)
    if q.ndim == 2 and len(q) <= _SMALL_BATCH:
        # a handful of poses (the dynamic law's finite differences): point by point is cheaper
        pts = [_fk_point(af, a, b, branch) for a, b in q.tolist()]
        return FK(**{f: np.array([getattr(p, f) for p in pts]) for f in
                     ("q", "elbows", "tip", "brush", "brush_cog", "psi_n", "ok")}, branch=branch)
    qp, ok, elbows, tip = _passive(af, q, branch)
    psi = qp[..., 1] + af.alpha_n
    e_psi = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    d_n = af.brush.d_n_m
    return FK(q=np.concatenate([q, qp], axis=-1), elbows=elbows, tip=tip,
              brush=tip + d_n * e_psi, brush_cog=tip + 0.5 * d_n * e_psi, psi_n=psi, ok=ok,
              branch=branch)


_JOINTS: dict[int, tuple[Airframe, tuple[float, float, float, float]]] = {}


def joint_xz(af: Airframe) -> tuple[float, float, float, float]:
    """(x1, z1, x2, z2) of ``af.joint_positions`` (m, F_M) as floats, kept per airframe object
    (airframes are frozen; the property costs more than a single-pose FK)."""
    hit = _JOINTS.get(id(af))
    if hit is not None and hit[0] is af:
        return hit[1]
    if len(_JOINTS) >= 64:
        _JOINTS.clear()
    (a, b), (c, d) = af.joint_positions.tolist()
    _JOINTS[id(af)] = (af, (a, b, c, d))
    return a, b, c, d


def _fk_point(af: Airframe, q1: float, q2: float, branch: int) -> FK:
    """:func:`forward_kinematics` of one configuration in plain floats: the same equations as
    :func:`_passive` (5-8) without a dozen tiny numpy temporaries (the companion's control loop
    and the simulator ask for single poses at 50 Hz). Agrees with the batch path to rounding
    (tests/mission/test_kinematics.py)."""
    q3, q4, e1x, e1z, e2x, e2z, tx, tz, psi, ok = fk_floats(af, q1, q2, branch)
    cp, sp = math.cos(psi), math.sin(psi)
    d_n = af.brush.d_n_m
    return FK(q=np.array([q1, q2, q3, q4]), elbows=np.array([[e1x, e1z], [e2x, e2z]]),
              tip=np.array([tx, tz]), brush=np.array([tx + d_n * cp, tz + d_n * sp]),
              brush_cog=np.array([tx + 0.5 * d_n * cp, tz + 0.5 * d_n * sp]),
              psi_n=np.float64(psi), ok=np.bool_(ok), branch=branch)


def fk_floats(af: Airframe, q1: float, q2: float, branch: int = PAPER_BRANCH
              ) -> tuple[float, float, float, float, float, float, float, float, float, bool]:
    """The single-pose FK (eqs 5-8) as plain floats, for hot paths that need only some of
    :class:`FK`'s fields: ``(q3, q4, e1x, e1z, e2x, e2z, tip_x, tip_z, psi_n, ok)`` (rad, m in
    F_M; q3 wrapped to (−π, π]). ``q1``, ``q2`` rad must be finite (no check here); NaN where the
    five-bar does not assemble. :func:`forward_kinematics` of one pose is built from it."""
    L1, L2, L3, L4 = af.arm.L1_m, af.arm.L2_m, af.arm.L3_m, af.arm.L4_m
    j1x, j1z, j2x, j2z = joint_xz(af)
    e1x, e1z = j1x + L1 * math.cos(q1), j1z + L1 * math.sin(q1)
    e2x, e2z = j2x + L2 * math.cos(q2), j2z + L2 * math.sin(q2)
    dx, dz = e2x - e1x, e2z - e1z
    d = math.hypot(dx, dz)
    c = (L3 ** 2 + d ** 2 - L4 ** 2) / (2.0 * L3 * d) if d > 0 else math.nan
    ok = d > 0 and abs(c) <= 1.0
    q3 = math.atan2(dz, dx) - branch * (math.acos(c) if ok else math.nan)
    tx, tz = e1x + L3 * math.cos(q3), e1z + L3 * math.sin(q3)
    q4 = math.atan2(tz - e2z, tx - e2x)
    q3 = math.pi - (math.pi - q3) % _TWO_PI   # wrap_angle
    return q3, q4, e1x, e1z, e2x, e2z, tx, tz, q4 + af.alpha_n, ok


def brush_position(af: Airframe, q_a: np.ndarray, branch: int = PAPER_BRANCH) -> np.ndarray:
    """Brush point p_n (..., 2) = (x, z) in F_M, m, for link angles q_a (..., 2) rad (eq 5)."""
    return forward_kinematics(af, q_a, branch).brush


def stroke_direction(af: Airframe, q_start: np.ndarray, q_end: np.ndarray,
                     min_travel_m: float = 0.01) -> int:
    """+1 when the brush point p_n (eq 5) moves forward (+x of F_M, the body's forward axis)
    from link angles ``q_start`` to ``q_end`` (2,) rad, −1 backwards, 0 when its x travel is
    under ``min_travel_m`` (m) or either pose does not assemble. Used per stroke: the brush's
    drag along the panel and the counterweight's lag behind the plan follow the direction."""
    x0 = float(brush_position(af, _check_qa(q_start), branch=PAPER_BRANCH)[0])
    x1 = float(brush_position(af, _check_qa(q_end), branch=PAPER_BRANCH)[0])
    dx = x1 - x0
    if not math.isfinite(dx) or abs(dx) < min_travel_m:
        return 0
    return 1 if dx > 0 else -1


def brush_effective_link(af: Airframe) -> tuple[float, float]:
    """Effective link from the end of L2 to the brush point: L4 + d_n e^{jα_n} = L_e e^{jδ}.

    Returns ``(L_e m, δ rad)``: the brush point is J2 + L2 e^{jq2} + L_e e^{j(q4 + δ)}
    (MODEL-NOTES typo 3: IK of the brush point uses this link on chain 2).
    """
    z = af.arm.L4_m + af.brush.d_n_m * complex(math.cos(af.alpha_n), math.sin(af.alpha_n))
    return abs(z), math.atan2(z.imag, z.real)


def inverse_kinematics(af: Airframe, p_brush: np.ndarray, *, reasons: bool = True) -> IK:
    """Every IK configuration of brush points p_n (..., 2) in F_M, m (eqs 9-10 corrected).

    Chain 2 carries the brush: p_n = J2 + L2 e^{jq2} + L_e e^{j(q4+δ)}
    (:func:`brush_effective_link`) gives q2 by the robust form of (10),
    q2 = atan2(b', a') ± acos(L'/√(a'²+b'²)), and q4; the tip
    p_n − d_n e^{jψ_n} then gives q1 (± root) and q3 on chain 1. Four configurations, not eight
    (MODEL-NOTES typo 4): q3, q4 follow once the tip and q_a are fixed.

    ``reasons=False`` leaves ``reason`` None: the why-not strings are most of a big batch's
    cost (the planner's W_c grid), and a caller that reads only q, ok and branch needs none.
    """
    p = _check_points(p_brush)
    if p.shape == (2,):
        return _ik_point(af, float(p[0]), float(p[1]))
    L = af.link_lengths
    J = af.joint_positions
    L_e, delta = brush_effective_link(af)
    d_n, alpha = af.brush.d_n_m, af.alpha_n
    shape = p.shape[:-1]
    q_out = np.full((*shape, 4, 4), np.nan)
    ok_out = np.zeros((*shape, 4), dtype=bool)
    reason = np.full((*shape, 4), "", dtype=object) if reasons else None
    for s2 in (1, -1):
        q2, ok2, why2 = _two_link_ik(J[1], p, L[1], L_e, s2, "chain 2 (L2, L4 + brush)",
                                     reasons)
        el2 = J[1] + L[1] * _unit(q2)
        phi = _angle(p - el2)                    # = q4 + δ
        q4 = phi - delta
        psi = q4 + alpha
        tip = p - d_n * _unit(psi)
        _close_chain1(J, L, tip, s2, q2, q4, ok2, why2, q_out, ok_out, reason)
    return IK(q=q_out, ok=ok_out, branch=_branch_labels(q_out, ok_out), reason=reason)


def _wrap(a: float) -> float:
    return math.pi - (math.pi - a) % _TWO_PI


def _two_link_point(bx: float, bz: float, tx: float, tz: float, a: float, b: float,
                    sign: int) -> float:
    """:func:`_two_link_ik` for one target in plain floats: the angle q (rad), NaN out of reach."""
    rx, rz = tx - bx, tz - bz
    rho = math.hypot(rx, rz)
    if not rho > 0:
        return math.nan
    c = (rho ** 2 + a ** 2 - b ** 2) / (2.0 * a * rho)
    if not abs(c) <= 1.0:
        return math.nan
    return math.atan2(rz, rx) + sign * math.acos(c)


def _ik_point(af: Airframe, px: float, pz: float) -> IK:
    """:func:`inverse_kinematics` of one brush point in plain floats (the companion's pose
    correction solves one per control tick); the same equations and configuration order, the
    batch path's reason strings where a chain does not reach. Agrees with the batch path to
    rounding (tests/mission/test_kinematics.py)."""
    L1, L2, L3 = af.arm.L1_m, af.arm.L2_m, af.arm.L3_m
    j1x, j1z, j2x, j2z = joint_xz(af)
    L_e, delta = brush_effective_link(af)
    d_n, alpha = af.brush.d_n_m, af.alpha_n
    q_out = np.full((4, 4), np.nan)
    ok_out = [False] * 4
    branch = [0] * 4
    reason: list[str] = [""] * 4
    p = np.array([px, pz])
    for s2 in (1, -1):
        q2 = _two_link_point(j2x, j2z, px, pz, L2, L_e, s2)
        why2 = "" if q2 == q2 else str(_two_link_ik(
            np.array([j2x, j2z]), p, L2, L_e, s2, "chain 2 (L2, L4 + brush)")[2])
        e2x, e2z = j2x + L2 * math.cos(q2), j2z + L2 * math.sin(q2)
        q4 = math.atan2(pz - e2z, px - e2x) - delta
        psi = q4 + alpha
        tx, tz = px - d_n * math.cos(psi), pz - d_n * math.sin(psi)
        for s1 in (1, -1):
            k = IK_CONFIGS.index((s1, s2))
            q1 = _two_link_point(j1x, j1z, tx, tz, L1, L3, s1)
            if q1 == q1 and q2 == q2:
                e1x, e1z = j1x + L1 * math.cos(q1), j1z + L1 * math.sin(q1)
                q3 = math.atan2(tz - e1z, tx - e1x)
                row = (_wrap(q1), _wrap(q2), _wrap(q3), _wrap(q4))
                q_out[k] = row
                ok_out[k] = True
                branch[k] = 1 if math.sin(row[2] - row[3]) >= 0 else -1
            elif why2:
                reason[k] = why2
            else:
                reason[k] = str(_two_link_ik(np.array([j1x, j1z]), np.array([tx, tz]), L1, L3,
                                             s1, "chain 1 (L1, L3) to the tip")[2])
    return IK(q=q_out, ok=np.array(ok_out), branch=np.array(branch),
              reason=np.array(reason, dtype=object))


def inverse_kinematics_pose(af: Airframe, p_brush: np.ndarray, psi_n: np.ndarray) -> PoseIK:
    """IK realising the brush point p_n (..., 2) m and orientation ψ_n (...) rad in F_M.

    α_n becomes a joint (section IV-A1): the five-bar tip is p_n − d_n e^{jψ_n}, solved by (10)
    on both chains (4 configurations), and α_n = ψ_n − q4.
    """
    p = _check_points(p_brush)
    psi = np.asarray(psi_n, dtype=float)
    if not np.all(np.isfinite(psi)):
        raise KinematicsError(f"psi_n must be finite, got {psi!r}")
    psi = np.broadcast_to(psi, p.shape[:-1])
    L = af.link_lengths
    J = af.joint_positions
    tip = p - af.brush.d_n_m * _unit(psi)
    shape = p.shape[:-1]
    q_out = np.full((*shape, 4, 4), np.nan)
    ok_out = np.zeros((*shape, 4), dtype=bool)
    reason = np.full((*shape, 4), "", dtype=object)
    for s2 in (1, -1):
        q2, ok2, why2 = _two_link_ik(J[1], tip, L[1], L[3], s2, "chain 2 (L2, L4) to the tip")
        q4 = _angle(tip - (J[1] + L[1] * _unit(q2)))
        _close_chain1(J, L, tip, s2, q2, q4, ok2, why2, q_out, ok_out, reason)
    branch = _branch_labels(q_out, ok_out)
    alpha = wrap_angle(psi[..., None] - q_out[..., 3])
    return PoseIK(q=q_out, alpha_n=alpha, ok=ok_out, branch=branch, reason=reason)


def _close_chain1(J: np.ndarray, L: np.ndarray, tip: np.ndarray, s2: int, q2: np.ndarray,
                  q4: np.ndarray, ok2: np.ndarray, why2: np.ndarray | None, q_out: np.ndarray,
                  ok_out: np.ndarray, reason: np.ndarray | None) -> None:
    """Close the five-bar with both elbows s1 of chain 1 (L1, L3) to the tip (..., 2) m, given
    chain 2's solution (q2, q4 rad, ok2, why2) for elbow s2 (eq 10): writes configurations
    (q1, q2, q3, q4), ok and the first failing chain's reason into slot (s1, s2) of the IK arrays
    (no reason when ``reason`` is None).
    """
    for s1 in (1, -1):
        k = IK_CONFIGS.index((s1, s2))
        q1, ok1, why1 = _two_link_ik(J[0], tip, L[0], L[2], s1, "chain 1 (L1, L3) to the tip",
                                     reason is not None)
        q3 = _angle(tip - (J[0] + L[0] * _unit(q1)))
        ok = ok1 & ok2
        q_out[..., k, :] = wrap_angle(np.stack([q1, q2, q3, q4], axis=-1))
        q_out[..., k, :][~ok] = np.nan
        ok_out[..., k] = ok
        if reason is not None:
            reason[..., k] = np.where(ok2, why1, why2)


def _branch_labels(q: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Assembly branch of each configuration (eq 8's sign of sin(q3 − q4)): +1, −1, or 0 where
    the configuration does not exist."""
    s34 = np.sin(q[..., 2] - q[..., 3])
    return np.where(ok, np.where(s34 >= 0, 1, -1), 0)


def solve_ik(af: Airframe, p: np.ndarray, branch: int = PAPER_BRANCH,
             config: int | None = None) -> np.ndarray:
    """One IK solution q (4,) rad for a single brush point p = (x, z) m in F_M.

    With ``config`` (index into :data:`IK_CONFIGS`) that configuration is returned; otherwise
    :data:`PAPER_CONFIG` if it lies on ``branch``, else the first configuration on ``branch``
    whose active angles are inside the servo range A1, else the first on ``branch``.
    Raises :class:`UnreachableError` with the reason when there is none.
    """
    p = np.asarray(p, dtype=float)
    if p.shape != (2,):
        raise KinematicsError(f"solve_ik takes one point (x, z), got shape {p.shape}")
    _check_branch(branch)
    ik = inverse_kinematics(af, p)
    if config is not None:
        if config not in range(4):
            raise KinematicsError(f"config must be 0..3 (IK_CONFIGS), got {config!r}")
        if not ik.ok[config]:
            raise UnreachableError(f"brush point ({p[0]:.4f}, {p[1]:.4f}) m, configuration "
                                   f"{IK_LABELS[config]}: {ik.reason[config]}")
        return ik.q[config].copy()
    on_branch = [k for k in range(4) if ik.ok[k] and ik.branch[k] == branch]
    if not on_branch:
        why = "; ".join(f"{IK_LABELS[k]}: {ik.reason[k] or 'on the other assembly branch'}"
                        for k in range(4))
        raise UnreachableError(f"brush point ({p[0]:.4f}, {p[1]:.4f}) m has no solution on "
                               f"assembly branch {branch:+d}: {why}")
    if PAPER_CONFIG in on_branch:
        return ik.q[PAPER_CONFIG].copy()
    in_a1 = [k for k in on_branch if _in_servo_range(af, ik.q[k, :2])]
    return ik.q[(in_a1 or on_branch)[0]].copy()


# ---- pure numpy helpers -------------------------------------------------------------------
def _check_qa(q_a: np.ndarray) -> np.ndarray:
    q = np.asarray(q_a, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 2:
        raise KinematicsError(f"q_a must have shape (..., 2) (q1, q2 in rad), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise KinematicsError("q_a must be finite")
    return q


def _check_points(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise KinematicsError(f"points must have shape (..., 2) ((x, z) in m), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise KinematicsError("points must be finite")
    return p


def _check_branch(branch: int) -> None:
    if branch not in BRANCHES:
        raise KinematicsError(f"branch must be +1 (paper) or -1, got {branch!r}")


def _unit(a: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _angle(v: np.ndarray) -> np.ndarray:
    return np.arctan2(v[..., 1], v[..., 0])


def _passive(af: Airframe, q: np.ndarray, branch: int):
    """Shared core of FK: returns (q_p, ok, elbows, tip); NaN where the chains cannot close."""
    L = af.link_lengths
    J = af.joint_positions
    el1 = J[0] + L[0] * _unit(q[..., 0])
    el2 = J[1] + L[1] * _unit(q[..., 1])
    D = el2 - el1
    d = np.hypot(D[..., 0], D[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (L[2] ** 2 + d ** 2 - L[3] ** 2) / (2.0 * L[2] * d)
    ok = (d > 0) & (np.abs(c) <= 1.0)
    beta = np.arccos(np.where(ok, c, np.nan))
    q3 = _angle(D) - branch * beta
    tip = el1 + L[2] * _unit(q3)
    q4 = _angle(tip - el2)
    qp = np.stack([wrap_angle(q3), q4], axis=-1)
    return qp, ok, np.stack([el1, el2], axis=-2), tip


def _two_link_ik(base: np.ndarray, target: np.ndarray, a: float, b: float, sign: int,
                 what: str, reasons: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Angle q of link a (from ``base``) with target = base + a e^{jq} + b e^{jφ} (eq 10 robust).

    q = atan2(b', a') + sign·acos(L'/ρ), L' = (ρ² + a² − b²)/(2a), ρ = |target − base|.
    Returns (q, ok, reason) where reason says why a point is out of the chain's reach (None
    with ``reasons=False``).
    """
    r = target - base
    rho = np.hypot(r[..., 0], r[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (rho ** 2 + a ** 2 - b ** 2) / (2.0 * a * rho)
    ok = (rho > 0) & (np.abs(c) <= 1.0)
    q = _angle(r) + sign * np.arccos(np.where(ok, c, np.nan))
    if not reasons:
        return q, ok, None
    if bool(np.all(ok)):
        # every point reached: no reason strings to build (the common case, and the costly part)
        return q, ok, np.full(np.shape(ok), "", dtype=object)
    # the strings only where a point is out of reach: formatting a float per point is most of
    # the cost of a batch (the planner's W_c grid is ~90 000 points, most of them unreachable)
    lo, hi = abs(a - b), a + b
    reason = np.full(np.shape(ok), "", dtype=object)
    bad = ~ok
    rho_mm = np.round(rho[bad] * 1000, 1).astype(str)
    reason[bad] = np.where(
        rho[bad] > hi,
        np.char.add(np.char.add(f"out of reach of {what}: distance ", rho_mm),
                    f" mm > {hi * 1000:.1f} mm"),
        np.char.add(np.char.add(f"too close for {what}: distance ", rho_mm),
                    f" mm < {lo * 1000:.1f} mm"))
    return q, ok, reason


def _in_servo_range(af: Airframe, q_a: np.ndarray) -> bool:
    rel = np.mod(np.asarray(q_a) - af.q_min + 1e-12, _TWO_PI) - 1e-12
    return bool(np.all(rel <= af.q_r + 1e-9))
