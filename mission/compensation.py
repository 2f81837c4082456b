"""Contact-moment feed-forward for the static law: eq (2) extended by the brush's contact force.

The static law (2) puts the manipulator CoG p̄ over the hexacopter centre, p̄_d,x = x_M, so the
arm's weight makes no pitch moment about the thrust centre. While brushing, the panel pushes on
the brush too, at the brush point p_n about half a metre ahead of the CoG: a nose-up moment the
rotors must then hold with a front-rear thrust differential. Measured in the simulator (rooftop-3,
see bench/compensation.py), the plain static law therefore leaves a *larger* rotor pitch
differential while brushing than no compensation at all: without the slider the arm's forward
weight happens to cancel part of the contact moment.

Derivation (F_B = F_M axes, x forward, z down, origin at the hexacopter centre; pitch moments
positive nose-up; level hover). Let r be the composite CoG of the vehicle (mass M = m_hex + m_T),
r_x = m_T c_x / M with c = p̄ − p_B^M the manipulator CoG in F_B (eq 1), T the total thrust
(acting along −z_B through the rotor plane z_B = 0) and F the panel's force on the brush at p
(brush point in F_B). Vertical balance: T = M g + F_z. Pitch moments about r:

    τ_rotors − r_x T + (p_z − r_z) F_x − (p_x − r_x) F_z = 0

with τ_rotors = Σ x_i f_i the rotors' differential. τ_rotors = 0 requires

    m_T g c_x = (p_z − r_z) F_x − p_x F_z,                                    (2c)

i.e. the CoG reference of (2) becomes p̄_d,x = x_M + [(p_z − r_z) F_x − p_x F_z] / (m_T g),
r_z = m_T c_z / M (c_z does not depend on d_c: the counterweight runs along x). The force is the
nominal bristle load along the panel's outward normal: the vehicle faces the panel up-slope
(the planner's yaw), the surface rises along (cos β, −sin β) in F_M (β the panel tilt), so the
outward normal is n = (−sin β, −cos β) and F = F_n n. The friction μ F_n along the stroke is
left out: it alternates sign between up- and down-strokes and averages out over a pass.
"""

from __future__ import annotations

import numpy as np

from mission.airframe import Airframe

__all__ = ["G", "brush_normal_force", "contact_cog_offset_x", "contact_force_body",
           "contact_reference_x", "press_depth"]

G = 9.80665


def contact_force_body(force_n: np.ndarray | float, tilt_rad: np.ndarray | float) -> np.ndarray:
    """The panel's normal force on the brush in F_B (x forward, z down), (..., 2) N:
    F_n (−sin β, −cos β) for normal force ``force_n`` (N, ≥ 0) on a panel tilted ``tilt_rad``
    (β, rad) that the vehicle faces up-slope (eq (2c) of this module)."""
    f = np.asarray(force_n, dtype=float)
    b = np.asarray(tilt_rad, dtype=float)
    return np.stack(np.broadcast_arrays(-f * np.sin(b), -f * np.cos(b)), axis=-1)


def contact_cog_offset_x(af: Airframe, q_a: np.ndarray, force_n: np.ndarray | float,
                         tilt_rad: np.ndarray | float) -> np.ndarray:
    """c_x* of (2c): the manipulator CoG offset ahead of the hexacopter centre (m, F_B x) at
    which the weight cancels the pitch moment of the nominal contact force about the composite
    CoG. ``q_a`` (..., 2) active link angles (rad); ``force_n`` normal force (N);
    ``tilt_rad`` panel tilt β (rad). Zero force gives 0 (the plain static law (2))."""
    from mission.cog import cog_in_body, hexacopter_centre
    from mission.kinematics import forward_kinematics

    q = np.asarray(q_a, dtype=float)
    fk = forward_kinematics(af, q)
    p = fk.brush - hexacopter_centre(af)                 # brush point in F_B, (..., 2)
    m_T = af.m_T
    M = af.hexacopter.mass_kg + m_T
    c_z = cog_in_body(af, q, af.slider.d_c_initial_m)[..., 1]  # independent of d_c
    r_z = m_T * c_z / M
    F = contact_force_body(force_n, tilt_rad)
    moment = (p[..., 1] - r_z) * F[..., 0] - p[..., 0] * F[..., 1]
    return moment / (m_T * G)


def contact_reference_x(af: Airframe, q_a: np.ndarray, force_n: np.ndarray | float,
                        tilt_rad: np.ndarray | float) -> np.ndarray:
    """p̄_d,x of (2c) in F_M (m): x_M + c_x*, the CoG reference the static law (2) needs so that
    neither the arm's weight nor the nominal brush contact force leaves a rotor pitch
    differential. Arguments as :func:`contact_cog_offset_x`."""
    from mission.cog import cog_reference

    return cog_reference(af) + contact_cog_offset_x(af, q_a, force_n, tilt_rad)


def brush_normal_force(af: Airframe, depth_m: np.ndarray | float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Static normal force (N) of the panel on the brush, and the holder's deflection (m), for
    the brush point ``depth_m`` (m, any shape) below the panel surface along its normal.

    The bristles (``contact_stiffness_n_m`` k_b) sit in series with the spring-loaded holder
    (travel T, preload F_0, rate k_m; airframe ``brush.mount_*``). Below the preload only the
    bristles give (F = k_b δ); then the holder moves, s = (δ − F_0/k_b) / (1 + k_m/k_b),
    F = F_0 + k_m s; past its travel (s = T, on its stop) the bristles carry the rest,
    F = k_b (δ − T). Continuous in δ; a rigid brush (T = 0) is F = k_b δ. Not above the surface
    (δ ≤ 0): no force.
    """
    b = af.brush
    d = np.asarray(depth_m, dtype=float)
    kb = b.contact_stiffness_n_m
    if not b.compliant:
        return kb * np.maximum(d, 0.0), np.zeros_like(d)
    f0, km, T = b.mount_preload_n, b.mount_stiffness_n_m, b.mount_travel_m
    s = np.clip((d - f0 / kb) / (1.0 + km / kb), 0.0, T)
    f = np.where(s <= 0.0, kb * np.maximum(d, 0.0),
                 np.where(s >= T, kb * (d - T), f0 + km * s))
    return f, s



def press_depth(af: Airframe, force_n: np.ndarray | float) -> np.ndarray:
    """The brush point's depth (m) below the panel surface along its normal at which the
    static normal force is ``force_n`` (N, any shape): the inverse of
    :func:`brush_normal_force`. Bristles k_b in series with the holder (preload F_0, rate k_m,
    travel T): δ = F/k_b below the preload, δ = F/k_b + (F − F_0)/k_m on the holder's travel,
    and past it (F > F_0 + k_m T) δ = T + F/k_b; a rigid brush δ = F/k_b. A force ≤ 0 is the
    surface (0)."""
    b = af.brush
    f = np.maximum(np.asarray(force_n, dtype=float), 0.0)
    kb = b.contact_stiffness_n_m
    if not b.compliant:
        return f / kb
    f0, km, T = b.mount_preload_n, b.mount_stiffness_n_m, b.mount_travel_m
    f_stop = f0 + km * T
    on_travel = f / kb + (np.maximum(f - f0, 0.0) / km if km > 0 else 0.0)
    return np.where(f > f_stop, T + f / kb, np.where(f <= f0, f / kb, on_travel))
