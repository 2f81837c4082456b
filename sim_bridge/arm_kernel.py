"""The arm plant's per-physics-step core as plain functions over floats and flat arrays: the two
joint servos, the slider's motor and counterweight, the brush point in the world and its contact
with the panels (bristle and holder force, damping, regularised Coulomb friction), and the
panel's load on the joints. Compiled by numba when it is installed (``cache=True``) and run as
plain Python otherwise, with the same rules as ``sim_bridge.vehicle_kernel`` (whose
:data:`~sim_bridge.vehicle_kernel.ENABLED` it shares): ``sim_bridge.arm_plant.ArmPlant`` calls
:func:`plain_core` first and the compiled one after :data:`COMPILE_AFTER_S` of plant time
(coupled, not before its vehicle's kernel is compiled); the kinematic samples
(``mission.cog.component_cogs``, 50 Hz), the contact path's recording, the limit-switch guard
and the faults stay in Python.

One source: :class:`~sim_bridge.arm_plant.ServoPlant` and
:class:`~sim_bridge.arm_plant.SliderPlant` step through :func:`servo_step` and
:func:`slider_step` too, so a standalone servo or slider and the arm plant's kernel are the same
arithmetic. Every function does the floating-point operations, in the same order, of the Python
it replaced (``min``/``max`` written as the comparisons they make), so compiling changes the
cost, not the flight (``tests/sim_bridge/test_sim_arm_kernel.py``).

Layouts (indices):

- state ``a`` (:data:`A_LEN`), in place: part 0 (0 the whole step, 1 only the servos, 2 all
  but the servos: the kinematic sample runs between the two), dt 1; servo 0 at 2 and servo 1
  at 7, each (q, cmd, qd, stalled, load torque); slider 12-16 (d, v, i, duty, jammed); the
  brush Jacobian J_b of the last kinematic sample 17-20 (∂x/∂q1, ∂x/∂q2, ∂z/∂q1, ∂z/∂q2), its
  joint angles 21-22 and brush point (F_B x, z) 23-24 (2-24 written by the caller before each
  step); the brush point (has one 25, NED 26-28: the previous one on entry) and "the joints
  are loaded" 29, kept by the kernel; outputs: in contact 30, normal force 31, contact force
  NED 32-34 and its spring part 35-37, the index of the last panel the brush is over (−1:
  none) 38, number of hits 39, the brush point in F_B (x, z) 40-41.
- servo and contact parameters ``c`` (:data:`C_LEN`): per servo (stall torque, τ, v_max) 0-2
  and 3-5; brush half width 6, contact damping 7, friction 8, then :func:`press_force`'s
  spring 9-15.
- slider parameters ``s`` (:data:`S_LEN`, ``SliderPlant.kernel_params``): the step's
  discretisation 0-8 (Φ row-major, Γ row-major, e^{−R dt/L}), r_p 9, m_c 10, μ_f 11,
  V_supply 12, R_m 13, η 14, K_t 15, the end stops 16-17.
- panels: one row per panel (:data:`PANEL_LEN`), corner (NED) 0-2, X_S 3-5, up the slope
  6-8, outward normal 9-11, max depth 12, width 13, length 14.
- ``hits``: a row per panel the brush presses on this step (x_S, y_S, normal force, panel
  index), the first ``a[39]`` rows written.
- the vehicle: ``vx`` R_B^E 0-8, composite CoG position 12-14, its acceleration 36-38;
  ``vp`` the composite CoG in F_B 54-56 (``sim_bridge.vehicle_kernel``'s layouts).
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable
from typing import Any

from sim_bridge import vehicle_kernel as _vk

__all__ = ["A_LEN", "COMPILE_AFTER_S", "C_LEN", "PANEL_LEN", "S_LEN", "compiled_core",
           "plain_core", "press_force", "servo_step", "slider_step"]

G = 9.80665
A_LEN, C_LEN, S_LEN, PANEL_LEN = 42, 16, 18, 15


def servo_step(q: float, cmd: float, stalled: float, lt: float, stall_torque: float,
               tau: float, vm: float, dt: float) -> tuple[float, float]:
    """One servo step (``ServoPlant.step``): the new (q, qd)."""
    if stalled != 0.0:
        return q, 0.0
    e = cmd - q
    if abs(lt) > stall_torque and e * lt < 0:
        # moving against a load the servo cannot overcome: it holds
        return q, 0.0
    v = e / (dt if dt > tau else tau)
    if -vm > v:
        v = -vm
    if vm < v:
        v = vm
    q_new = q + v * dt
    if (cmd - q_new) * e < 0:
        q_new = cmd
    return q_new, (q_new - q) / dt


def slider_step(s: Any, d: float, v: float, i: float, duty: float, jammed: float, dt: float,
                g_along: float, g_normal: float) -> tuple[float, float, float]:
    """One slider step (``SliderPlant._step``) with its parameters ``s``: the new (d, v, i)."""
    V = duty
    if -1.0 > V:
        V = -1.0
    if 1.0 < V:
        V = 1.0
    V = V * s[12]
    r_p, m_c, R = s[9], s[10], s[13]
    w = v / r_p
    tau_g = m_c * g_along * r_p
    tau_f = s[11] * m_c * abs(g_normal) * r_p
    if jammed != 0.0:
        i_ss = V / R
        return d, 0.0, i_ss + (i - i_ss) * s[8]
    if not abs(w) > 1e-9:
        # stuck: does the drive (stall torque at this voltage) plus gravity beat stiction?
        drive = s[14] * s[15] * V / R + tau_g
        if abs(drive) <= tau_f:
            i_ss = V / R
            return d, 0.0, i_ss + (i - i_ss) * s[8]
        sgn = 1.0 if drive > 0 else -1.0
    else:
        sgn = 1.0 if w > 0 else -1.0
    tau_ext = tau_g - sgn * tau_f
    i_new = s[0] * i + s[1] * w + s[4] * V + s[5] * tau_ext
    w_new = s[2] * i + s[3] * w + s[6] * V + s[7] * tau_ext
    if w_new * sgn < 0:
        w_new = 0.0  # friction stops it within the step
    d_new = d + 0.5 * (w + w_new) * r_p * dt
    if d_new <= s[16]:
        d_new = s[16]
        if 0.0 > w_new:
            w_new = 0.0
    elif d_new >= s[17]:
        d_new = s[17]
        if 0.0 < w_new:
            w_new = 0.0
    return d_new, w_new * r_p, i_new


def press_force(dep: float, c: Any) -> float:
    """The panel's static push on the brush (N) at penetration ``dep`` (m) along the normal:
    the bristles' k_b δ, or with a spring-loaded holder (flag ``c[9]``)
    ``mission.compensation.brush_normal_force`` for one δ, the same operations in the same
    order (``tests/sim_bridge/test_sim_arm_plant.py`` holds the two equal)."""
    if c[9] != 0.0:
        kb, f0, km, T = c[10], c[11], c[12], c[13]
        sh = (dep - c[14]) / c[15]
        sh = T if sh > T else sh
        if sh <= 0.0:
            return kb * (dep if dep > 0.0 else 0.0)
        if sh >= T:
            return kb * (dep - T)
        return f0 + km * sh
    return c[10] * dep


def plain_core(a: Any, c: Any, s: Any, pans: Any, hits: Any, vx: Any, vp: Any) -> None:
    """One physics step of the arm plant's fast part, in place on ``a`` (see the module doc
    for the layouts; ``vx``/``vp``: the vehicle kernel's state and parameters)."""
    part = a[0]
    dt = a[1]
    if part != 2.0:
        a[2], a[4] = servo_step(a[2], a[3], a[5], a[6], c[0], c[1], c[2], dt)
        a[7], a[9] = servo_step(a[7], a[8], a[10], a[11], c[3], c[4], c[5], dt)
        if part == 1.0:
            return
    # the body's pose: R_B^E, and its origin from the composite CoG (Hexacopter._body_pos)
    R0, R1, R2, R3, R4, R5, R6, R7, R8 = (vx[0], vx[1], vx[2], vx[3], vx[4], vx[5], vx[6],
                                          vx[7], vx[8])
    r0, r1, r2 = vp[54], vp[55], vp[56]
    p0 = vx[12] - (R0 * r0 + R1 * r1 + R2 * r2)
    p1 = vx[13] - (R3 * r0 + R4 * r1 + R5 * r2)
    p2 = vx[14] - (R6 * r0 + R7 * r1 + R8 * r2)
    # effective gravity (g − a) in the body frame; the rail runs along −x_B as d_c grows
    gx, gy, gz = -vx[36], -vx[37], G - vx[38]
    gbx = R0 * gx + R3 * gy + R6 * gz
    gbz = R2 * gx + R5 * gy + R8 * gz
    a[12], a[13], a[14] = slider_step(s, a[12], a[13], a[14], a[15], a[16], dt, -gbx, gbz)
    # brush point: the kinematic sample moved on by the joints since (J_b Δq, first order)
    J0, J1, J2, J3 = a[17], a[18], a[19], a[20]
    dq0 = a[2] - a[21]
    dq1 = a[7] - a[22]
    bx = a[23] + J0 * dq0 + J1 * dq1
    bz = a[24] + J2 * dq0 + J3 * dq1
    b0 = p0 + R0 * bx + R2 * bz
    b1 = p1 + R3 * bx + R5 * bz
    b2 = p2 + R6 * bx + R8 * bz
    if a[25] != 0.0:
        v0, v1, v2 = (b0 - a[26]) / dt, (b1 - a[27]) / dt, (b2 - a[28]) / dt
    else:
        v0 = v1 = v2 = 0.0
    a[25], a[26], a[27], a[28] = 1.0, b0, b1, b2
    # contact: sums on scalars from 0.0, height first (most panels are far from the brush)
    fn_total = 0.0
    F0 = F1 = F2 = 0.0
    S0 = S1 = S2 = 0.0
    hit = -1.0
    nh = 0
    half_w, c_c, mu_c = c[6], c[7], c[8]
    for k in range(len(pans)):
        pan = pans[k]
        d0, d1, d2 = b0 - pan[0], b1 - pan[1], b2 - pan[2]
        n0, n1, n2 = pan[9], pan[10], pan[11]   # the outward normal (Panel.normal_ned)
        h = d0 * n0 + d1 * n1 + d2 * n2
        if h >= 0.0 or h < -pan[12]:
            continue
        x = d0 * pan[3] + d1 * pan[4] + d2 * pan[5]
        y = d0 * pan[6] + d1 * pan[7] + d2 * pan[8]
        if not (-half_w <= x <= pan[13] + half_w and 0.0 <= y <= pan[14]):
            continue
        vn = v0 * n0 + v1 * n1 + v2 * n2
        f_static = press_force(-h, c)
        fn = f_static - c_c * vn
        if fn < 0.0:
            fn = 0.0
        S0 += f_static * n0
        S1 += f_static * n1
        S2 += f_static * n2
        vt0, vt1, vt2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
        vtn = math.sqrt(vt0 ** 2 + vt1 ** 2 + vt2 ** 2)
        ff = mu_c * fn / (0.02 if 0.02 > vtn else vtn)  # regularised Coulomb friction
        F0 += fn * n0 - ff * vt0
        F1 += fn * n1 - ff * vt1
        F2 += fn * n2 - ff * vt2
        fn_total += fn
        hit = float(k)
        if fn > 0:
            row = hits[nh]
            row[0] = x
            row[1] = y
            row[2] = fn
            row[3] = float(k)
            nh += 1
    in_contact = fn_total > 0
    if in_contact or a[29] != 0.0:
        # the panel's load on the joints, J_bᵀ F (F in F_B = F_M axes): the bristles' spring
        # force only (the damping would make a velocity-driven servo chatter)
        fbx = R0 * S0 + R3 * S1 + R6 * S2
        fbz = R2 * S0 + R5 * S1 + R8 * S2
        a[6] = J0 * fbx + J2 * fbz
        a[11] = J1 * fbx + J3 * fbz
        a[29] = 1.0 if in_contact else 0.0
    a[30] = 1.0 if in_contact else 0.0
    a[31] = fn_total
    a[32], a[33], a[34] = F0, F1, F2
    a[35], a[36], a[37] = S0, S1, S2
    a[38] = hit
    a[39] = float(nh)
    a[40], a[41] = bx, bz


COMPILE_AFTER_S = 240.0
"""Plant time (s) after which an arm plant switches to the compiled kernel (coupled: not before
its vehicle has switched). Loading the arm kernel's cached machine code costs 0.9-1.2 s CPU in a
process at load 10 (the first compile on a machine ~7 s), and the compiled kernel saves ~10 µs
a physics step (bench/sim_speed.py's ``advance`` row: 1.11x on a world step), so it pays back
after ~10^5 steps (~250 s of flight): a flight's arm switches later than its vehicle (30 s),
the test suite's one-panel flights (~220 s) never load it, and long flights (the demo's 28
simulated minutes) gain ~0.4 s CPU per 100 s flown beyond the break-even."""

_compiled: list[Callable[..., None] | None] = []


def compiled_core() -> Callable[..., None] | None:
    """:func:`plain_core` compiled by numba (once per process, the machine code cached on
    disk), or None when numba is not installed or ``PANELSWEEP_NUMBA=0``."""
    if not _compiled:
        _compiled.append(_compile() if _vk.ENABLED else None)
    return _compiled[0]


def _compile() -> Callable[..., None] | None:
    try:
        import numba
    except ImportError:
        return None
    # plain_core's own globals with its callees compiled (numba resolves them from there)
    glb = dict(plain_core.__globals__)
    glb["servo_step"] = numba.njit(cache=True)(servo_step)
    glb["slider_step"] = numba.njit(cache=True)(slider_step)
    glb["press_force"] = numba.njit(cache=True)(press_force)
    fn = types.FunctionType(plain_core.__code__, glb, "plain_core")
    fn.__qualname__ = "plain_core"
    return numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
