"""Closed-loop brush placement: the arm corrects the body's measured pose error in its plane.

A real aerial manipulator does not replay the planned joint angles open loop while it brushes:
the hexacopter drifts a few centimetres (pushed down-slope by the bristle friction) and leans a
few degrees to resist the push, and with q_a(t) replayed the brush moves with the body (a 5° lean
moves a brush 0.5 m away by ~4 cm, deeper into the panel: the contact-force runaway). Here, each
control tick, the planned brush point (local NED, m) is moved into F_M with the vehicle's
*measured* pose (position, roll, pitch, yaw), and the five-bar IK (eqs 9-10,
``mission.kinematics.inverse_kinematics``) gives the q_a that puts p_n there. The lateral
(cross-track, y_B) part of the error cannot be corrected by the planar arm and is dropped.

Frames: NED local (the autopilot's), body F_B (x forward, y right, z down; R = Rz(ψ) Ry(θ) Rx(φ)
maps F_B into NED), F_M with the same axes as F_B and the hexacopter centre at p_B^M
(``mission.cog.hexacopter_centre``): p^M = p^B + p_B^M (MODEL-NOTES 13).

Pure numpy functions; no state (the caller filters and rate-limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.cog import hexacopter_centre
from mission.errors import KinematicsError
from mission.frames import body_to_ned as body_rotation
from mission.frames import cross_track, panel_inward_normal
from mission.kinematics import BRANCHES, PAPER_BRANCH, fk_floats, inverse_kinematics

__all__ = [
    "PoseCorrection",
    "body_rotation",
    "brush_point_ned",
    "corrected_qa",
    "cross_track_error",
    "panel_inward_normal",
    "penetration_force",
]


@dataclass(frozen=True)
class PoseCorrection:
    """Result of :func:`corrected_qa`: ``q_a`` (2,) rad to command, ``ok`` (False: ``q_a`` is
    the fallback, the planned q_a), ``shift_m`` the in-plane brush correction in F_M (2,) m,
    ``lateral_m`` the cross-track error the planar arm cannot correct (m), ``reason``."""

    q_a: np.ndarray
    ok: bool
    shift_m: np.ndarray
    lateral_m: float
    reason: str = ""


def _check_branch(branch: int) -> None:
    if branch not in BRANCHES:
        raise KinematicsError(f"branch must be +1 (paper) or -1, got {branch!r}")


def _rotation(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """R_B^E = Rz(yaw) Ry(pitch) Rx(roll) row by row (9 floats): ``mission.frames.body_to_ned``
    of one attitude in plain floats (the control loop asks twice per tick)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


def _brush_m(af, q1: float, q2: float, branch: int) -> tuple[float, float]:
    """The brush point p_n (x, z) in F_M, m (FK, eqs 5-8) of one pose, NaN where the five-bar
    does not assemble."""
    _q3, _q4, _e1x, _e1z, _e2x, _e2z, tx, tz, psi, _ok = fk_floats(af, q1, q2, branch)
    d_n = af.brush.d_n_m
    return tx + d_n * math.cos(psi), tz + d_n * math.sin(psi)


def _qa_floats(q_a: np.ndarray) -> tuple[float, float]:
    q = np.asarray(q_a, float)
    if q.shape != (2,) or not (math.isfinite(q[0]) and math.isfinite(q[1])):
        raise KinematicsError(f"q_a must be 2 finite link angles (rad), got {q!r}")
    return float(q[0]), float(q[1])


def _centre(af) -> tuple[float, float]:
    hc = hexacopter_centre(af)
    return float(hc[0]), float(hc[1])


def _wrap(a: float) -> float:
    """Angle wrapped to (−π, π] as atan2(sin, cos) (numpy's angle(exp(ja)))."""
    return math.atan2(math.sin(a), math.cos(a))


def brush_point_ned(af, q_a: np.ndarray, pos_ned: np.ndarray, rpy: tuple[float, float, float],
                    branch: int = PAPER_BRANCH) -> np.ndarray:
    """Where the brush point p_n (FK, eqs 5-8) is in NED (3,), m, for link angles ``q_a`` (2,)
    rad and the vehicle at ``pos_ned`` (3,) m with attitude ``rpy`` (roll, pitch, yaw) rad."""
    _check_branch(branch)
    px, pz = _brush_m(af, *_qa_floats(q_a), branch)
    hx, hz = _centre(af)
    bx, bz = px - hx, pz - hz
    r = _rotation(*(float(v) for v in rpy))
    n, e, d = (float(v) for v in np.asarray(pos_ned, float))
    return np.array([n + (r[0] * bx + r[2] * bz), e + (r[3] * bx + r[5] * bz),
                     d + (r[6] * bx + r[8] * bz)])


def corrected_qa(af, p_target_ned: np.ndarray, pos_ned: np.ndarray,
                 rpy: tuple[float, float, float], q_ref: np.ndarray, *,
                 max_shift_m: float = 0.08, branch: int = PAPER_BRANCH) -> PoseCorrection:
    """The q_a (2,) rad that puts the brush point on ``p_target_ned`` (3,) m (local NED) with the
    vehicle at its measured pose (``pos_ned`` (3,) m, ``rpy`` rad), eqs 9-10.

    ``q_ref`` (2,) rad is the planned q_a at this instant: the reference brush point is its FK,
    the IK configuration on ``branch`` nearest to it is taken (continuity along the stroke), and
    it is the fallback when the point is unreachable or the in-plane correction exceeds
    ``max_shift_m`` (an implausible pose error: a bad estimate must not swing the arm).

    One pose per control tick: plain floats (the rotation, its transpose applied to the error,
    FK and IK of one point) rather than numpy on 2- and 3-vectors.
    """
    _check_branch(branch)
    r1, r2 = _qa_floats(q_ref)
    q_ref = np.array([r1, r2])
    hx, hz = _centre(af)
    r = _rotation(*(float(v) for v in rpy))
    tn, te, td = (float(v) for v in np.asarray(p_target_ned, float))
    n, e, d = (float(v) for v in np.asarray(pos_ned, float))
    dn, de, dd = tn - n, te - e, td - d
    # b_B = R^T (p_target − pos)
    b0 = r[0] * dn + r[3] * de + r[6] * dd
    b1 = r[1] * dn + r[4] * de + r[7] * dd
    b2 = r[2] * dn + r[5] * de + r[8] * dd
    pmx, pmz = b0 + hx, b2 + hz
    fx, fz = _brush_m(af, r1, r2, branch)
    sx, sz = pmx - fx, pmz - fz
    shift = np.array([sx, sz])
    lateral = b1
    if not (math.isfinite(sx) and math.isfinite(sz)):
        return PoseCorrection(q_ref.copy(), False, np.zeros(2), lateral, "no pose / no FK")
    dist = math.hypot(sx, sz)
    if dist > max_shift_m:
        return PoseCorrection(q_ref.copy(), False, shift, lateral,
                              f"correction {dist * 100:.1f} cm > {max_shift_m * 100:.1f} cm")
    ik = inverse_kinematics(af, np.array([pmx, pmz]))
    best: tuple[float, float, float] | None = None
    for k in range(4):
        if ik.ok[k] and ik.branch[k] == branch:
            w1, w2 = _wrap(float(ik.q[k, 0]) - r1), _wrap(float(ik.q[k, 1]) - r2)
            far = max(abs(w1), abs(w2))
            if best is None or far < best[0]:   # the first of equals, as argmin
                best = (far, w1, w2)
    if best is None:
        return PoseCorrection(q_ref.copy(), False, shift, lateral, "unreachable")
    # same winding as the plan
    return PoseCorrection(np.array([r1 + best[1], r2 + best[2]]), True, shift, lateral)


def penetration_force(depth_m: float, stiffness_n_m: float) -> float:
    """Bristle normal force k·δ (N) of a penetration δ = ``depth_m`` (m, along the panel normal,
    > 0 into the panel) with bristle stiffness k (N/m); 0 out of contact."""
    return max(0.0, float(depth_m)) * float(stiffness_n_m)


def cross_track_error(err_ned: np.ndarray, yaw: float) -> float:
    """Horizontal component (m) of a position error ``err_ned`` (3,) along the body's y axis
    at heading ``yaw`` (rad): across the arm plane, the part the planar arm cannot correct."""
    return float(cross_track(err_ned, yaw))

