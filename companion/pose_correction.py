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

from dataclasses import dataclass

import numpy as np

from mission.cog import hexacopter_centre
from mission.frames import body_to_ned as body_rotation
from mission.frames import cross_track, panel_inward_normal
from mission.kinematics import PAPER_BRANCH, forward_kinematics, inverse_kinematics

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


def brush_point_ned(af, q_a: np.ndarray, pos_ned: np.ndarray, rpy: tuple[float, float, float],
                    branch: int = PAPER_BRANCH) -> np.ndarray:
    """Where the brush point p_n (FK, eqs 5-8) is in NED (3,), m, for link angles ``q_a`` (2,)
    rad and the vehicle at ``pos_ned`` (3,) m with attitude ``rpy`` (roll, pitch, yaw) rad."""
    p_M = np.asarray(forward_kinematics(af, np.asarray(q_a, float), branch).brush, float)
    hc = hexacopter_centre(af)
    b_B = np.array([p_M[0] - hc[0], 0.0, p_M[1] - hc[1]])
    return np.asarray(pos_ned, float) + body_rotation(*rpy) @ b_B


def corrected_qa(af, p_target_ned: np.ndarray, pos_ned: np.ndarray,
                 rpy: tuple[float, float, float], q_ref: np.ndarray, *,
                 max_shift_m: float = 0.08, branch: int = PAPER_BRANCH) -> PoseCorrection:
    """The q_a (2,) rad that puts the brush point on ``p_target_ned`` (3,) m (local NED) with the
    vehicle at its measured pose (``pos_ned`` (3,) m, ``rpy`` rad), eqs 9-10.

    ``q_ref`` (2,) rad is the planned q_a at this instant: the reference brush point is its FK,
    the IK configuration on ``branch`` nearest to it is taken (continuity along the stroke), and
    it is the fallback when the point is unreachable or the in-plane correction exceeds
    ``max_shift_m`` (an implausible pose error: a bad estimate must not swing the arm).
    """
    q_ref = np.asarray(q_ref, float)
    hc = hexacopter_centre(af)
    R = body_rotation(*rpy)
    b_B = R.T @ (np.asarray(p_target_ned, float) - np.asarray(pos_ned, float))
    p_M = np.array([b_B[0] + hc[0], b_B[2] + hc[1]])
    p_ref = np.asarray(forward_kinematics(af, q_ref, branch).brush, float)
    shift = p_M - p_ref
    lateral = float(b_B[1])
    if not np.all(np.isfinite(shift)):
        return PoseCorrection(q_ref.copy(), False, np.zeros(2), lateral, "no pose / no FK")
    n = float(np.hypot(*shift))
    if n > max_shift_m:
        return PoseCorrection(q_ref.copy(), False, shift, lateral,
                              f"correction {n * 100:.1f} cm > {max_shift_m * 100:.1f} cm")
    ik = inverse_kinematics(af, p_M)
    cand = [k for k in range(4) if ik.ok[k] and ik.branch[k] == branch]
    if not cand:
        return PoseCorrection(q_ref.copy(), False, shift, lateral, "unreachable")
    qs = np.array([ik.q[k, :2] for k in cand])
    d = np.abs(np.angle(np.exp(1j * (qs - q_ref)))).max(axis=1)
    k = int(np.argmin(d))
    q = q_ref + np.angle(np.exp(1j * (qs[k] - q_ref)))  # same winding as the plan
    return PoseCorrection(q, True, shift, lateral)


def penetration_force(depth_m: float, stiffness_n_m: float) -> float:
    """Bristle normal force k·δ (N) of a penetration δ = ``depth_m`` (m, along the panel normal,
    > 0 into the panel) with bristle stiffness k (N/m); 0 out of contact."""
    return max(0.0, float(depth_m)) * float(stiffness_n_m)


def cross_track_error(err_ned: np.ndarray, yaw: float) -> float:
    """Horizontal component (m) of a position error ``err_ned`` (3,) along the body's y axis
    at heading ``yaw`` (rad): across the arm plane, the part the planar arm cannot correct."""
    return float(cross_track(err_ned, yaw))

