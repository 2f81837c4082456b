"""The hexacopter's per-physics-step core as one function over flat float arrays: the attitude P
and rate PID loops, the mixer, the rotor lag, the rigid body (forces, torques, Euler's equation,
Rodrigues attitude update, ground contact) and the rotors' power, compiled by numba when it is
installed (``cache=True``: compiled once per machine, not per process) and run as plain Python
otherwise. ``sim_bridge.vehicle.Hexacopter`` owns the state and calls the kernel once per
physics step, the plain one first and the compiled one after :data:`COMPILE_AFTER_S` of flight;
the position/velocity loops (100 Hz), the wind and the battery stay in Python.

The function is the same source either way and does the same floating-point operations in the
same order as the Python it replaced (``tests/sim_bridge/test_sim_vehicle_kernel.py`` holds the
compiled and the plain path to the same bits over a flight segment), so compiling changes the
cost, not the flight. ``PANELSWEEP_NUMBA=0`` in the environment, or :data:`ENABLED` set to False
before a vehicle is made, keeps the plain path.

Layouts (indices into the three arrays; ``X_*``/``P_*``/``U_*`` name the first of each group):

- state ``x`` (:data:`X_LEN`): R_B^E row-major 0-8, ω (FRD, rad/s) 9-11, composite CoG position
  (NED, m) 12-14 and velocity 15-17, rotor thrusts (N) 18-23, rotor commands 24-29, rate
  integrators 30-32, previous rate errors 33-35, CoG acceleration (NED) 36-38, on-ground flag 39,
  steps since the last re-orthonormalisation 40; outputs: Σ f^1.5 of the rotors 41, "reset the
  velocity integrators" flag 42 (set by the land detector, applied by the caller).
- parameters ``p`` (:data:`P_LEN`): gains 0-10 (``ang_rp_p``, ``ang_y_p``, ``rate_max_y``,
  ``rate_max_rp``, ``rate_integrators``, ``rate_imax``, ``rate_rp_i``, ``rate_y_i``,
  ``rate_rp_p``, ``rate_rp_d``, ``rate_y_p``), the controller's nominal inertia diagonal 11-13,
  torque authority roll/pitch 14 and yaw 15, mass 16, roll/pitch allocation 17-28 (pairs per
  rotor), yaw allocation 29-34, drag 35, rotor x 36-41, rotor y 42-47, yaw moment per thrust
  48-53, composite CoG in F_B 54-56, inertia J 57-65 and its inverse 66-74 (row-major).
- inputs ``u`` (:data:`U_LEN`): attitude target (roll, pitch, yaw) 0-2, required upward specific
  force 3, climb flag 4, mode 5 (0 motors off, 1 the built-in controller, 2 external rotor
  commands already in ``x[24:30]``), armed 6, thrust ceiling 7, dt 8, wind 9-11, external force
  (NED) 12-14 and its point (F_B) 15-17, payload reaction torque 18-20, rotor lag factor 21.
"""

from __future__ import annotations

import math
import os
import types
from collections.abc import Callable
from typing import Any

__all__ = ["COMPILE_AFTER_S", "ENABLED", "P_LEN", "U_LEN", "X_LEN", "compiled_core",
           "plain_core"]

G = 9.80665
X_LEN, P_LEN, U_LEN = 43, 75, 22


def plain_core(x: Any, p: Any, u: Any) -> None:
    """One physics step of the vehicle's fast part, in place on ``x`` (see the module doc)."""
    mode = u[5]
    dt = u[8]
    fmax = u[7]
    on_ground = x[39] != 0.0
    x[42] = 0.0
    if mode == 1.0:
        # ---- attitude P -> rate PID -> mixer (AP_MotorsMatrix-style allocation: roll/pitch
        # first, scaled down as a whole if its span exceeds fmax, then throttle, then yaw) ----
        roll_t, pitch_t, yaw_t = u[0], u[1], u[2]
        r8 = x[6]
        roll = math.atan2(x[7], x[8])
        pitch = -math.asin(-1.0 if r8 < -1.0 else (1.0 if r8 > 1.0 else r8))
        yaw = math.atan2(x[3], x[0])
        sphi, cphi = math.sin(roll), math.cos(roll)
        sth, cth = math.sin(pitch), math.cos(pitch)
        tilt_c = cphi * cth
        if tilt_c < 0.5:
            tilt_c = 0.5
        mass = p[16]
        if on_ground and u[4] == 0.0:
            # not asked to climb: motors at spin-arm idle, the vehicle stays on its skids
            thrust = 0.1 * mass * G
        else:
            thrust = mass * u[3] / tilt_c
        kap = p[0]
        dphi = kap * (roll_t - roll)
        dth = kap * (pitch_t - pitch)
        ey = (yaw_t - yaw + math.pi) % (2 * math.pi) - math.pi
        rmy = p[2]
        dpsi = p[1] * ey
        dpsi = -rmy if dpsi < -rmy else (rmy if dpsi > rmy else dpsi)
        rmax = p[3]
        wt0 = dphi - sth * dpsi
        wt0 = -rmax if wt0 < -rmax else (rmax if wt0 > rmax else wt0)
        wt1 = cphi * dth + sphi * cth * dpsi
        wt1 = -rmax if wt1 < -rmax else (rmax if wt1 > rmax else wt1)
        wt2 = -sphi * dth + cphi * cth * dpsi
        # ---- rate PID -> torques (nominal inertia) ----
        e0, e1, e2 = wt0 - x[9], wt1 - x[10], wt2 - x[11]
        Jc0, Jc1, Jc2 = p[11], p[12], p[13]
        if p[4] != 0.0 and not on_ground:
            l0 = p[5] * p[14] / Jc0
            l1 = p[5] * p[14] / Jc1
            l2 = p[5] * p[15] / Jc2
            a = x[30] + p[6] * e0 * dt
            x[30] = -l0 if a < -l0 else (l0 if a > l0 else a)
            a = x[31] + p[6] * e1 * dt
            x[31] = -l1 if a < -l1 else (l1 if a > l1 else a)
            a = x[32] + p[7] * e2 * dt
            x[32] = -l2 if a < -l2 else (l2 if a > l2 else a)
        kp, kd = p[8], p[9] / dt
        tx = Jc0 * (kp * e0 + x[30] + kd * (e0 - x[33]))
        ty = Jc1 * (kp * e1 + x[31] + kd * (e1 - x[34]))
        tz = Jc2 * (p[10] * e2 + x[32])
        x[33], x[34], x[35] = e0, e1, e2
        if on_ground:
            # ArduCopter's land detector relaxes the loops on the ground
            x[30] = x[31] = x[32] = 0.0
            if thrust < mass * G:
                x[42] = 1.0
        # ---- mixer ----
        rp = [p[17] * tx + p[18] * ty, p[19] * tx + p[20] * ty, p[21] * tx + p[22] * ty,
              p[23] * tx + p[24] * ty, p[25] * tx + p[26] * ty, p[27] * tx + p[28] * ty]
        yw = [p[29] * tz, p[30] * tz, p[31] * tz, p[32] * tz, p[33] * tz, p[34] * tz]
        lo, hi = min(rp), max(rp)
        span = hi - lo
        if span > fmax:
            s = fmax / span
            rp = [v * s for v in rp]
            lo, hi = lo * s, hi * s
        base = thrust / 6.0
        if base < -lo:
            base = -lo
        if base > fmax - hi:
            base = fmax - hi
        sy = 1.0
        for i in range(6):
            y = yw[i]
            if y > 1e-12:
                room = fmax - base - rp[i]
                if room < y:
                    sy = min(sy, room / y if room > 0 else 0.0)
            elif y < -1e-12:
                room = base + rp[i]
                if room < -y:
                    sy = min(sy, room / -y if room > 0 else 0.0)
        for i in range(6):
            v = base + rp[i] + sy * yw[i]
            x[24 + i] = 0.0 if v < 0.0 else (fmax if v > fmax else v)
    elif mode == 0.0:
        for i in range(6):
            x[24 + i] = 0.0
    # ---- rotor lag (first order, exact for a constant command over the step) ----
    a = u[21]
    for i in range(6):
        fi = x[18 + i]
        fi = fi + (x[24 + i] - fi) * a
        if fi > fmax:
            fi = fmax
        x[18 + i] = fi
    _rigid_body(x, p, u, dt, on_ground)
    p_rot = 0.0
    for i in range(6):
        fi = x[18 + i]
        if fi > 0:
            p_rot += fi * math.sqrt(fi)
    x[41] = p_rot


def _rigid_body(x: Any, p: Any, u: Any, dt: float, on_ground: bool) -> None:
    R0, R1, R2, R3, R4, R5, R6, R7, R8 = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]
    r0, r1, r2 = p[54], p[55], p[56]
    f0, f1, f2, f3, f4, f5 = x[18], x[19], x[20], x[21], x[22], x[23]
    T = f0 + f1 + f2 + f3 + f4 + f5
    # forces (NED): thrust along −z_B, gravity, linear drag on the airspeed, external
    c = p[35]
    ef0, ef1, ef2 = u[12], u[13], u[14]
    m = p[16]
    Fx = -R2 * T - c * (x[15] - u[9]) + ef0
    Fy = -R5 * T - c * (x[16] - u[10]) + ef1
    Fz = -R8 * T + m * G - c * (x[17] - u[11]) + ef2
    # torques about the composite CoG (FRD): rotors at (x_i, y_i, 0) − r
    tx = r1 * T - (p[42] * f0 + p[43] * f1 + p[44] * f2 + p[45] * f3 + p[46] * f4
                   + p[47] * f5) + u[18]
    ty = (p[36] * f0 + p[37] * f1 + p[38] * f2 + p[39] * f3 + p[40] * f4
          + p[41] * f5) - r0 * T + u[19]
    tz = (p[48] * f0 + p[49] * f1 + p[50] * f2 + p[51] * f3 + p[52] * f4 + p[53] * f5
          + u[20])
    if ef0 or ef1 or ef2:
        # external force at a body point: (p − r) × R^T F
        fbx = R0 * ef0 + R3 * ef1 + R6 * ef2
        fby = R1 * ef0 + R4 * ef1 + R7 * ef2
        fbz = R2 * ef0 + R5 * ef1 + R8 * ef2
        dx, dy, dz = u[15] - r0, u[16] - r1, u[17] - r2
        tx += dy * fbz - dz * fby
        ty += dz * fbx - dx * fbz
        tz += dx * fby - dy * fbx
    if on_ground:
        # resting on the skids until the thrust lifts the weight
        if -Fz > 0.0 and u[6] != 0.0:
            x[39] = 0.0
        else:
            for k in range(9, 12):
                x[k] = 0.0
            for k in range(15, 18):
                x[k] = 0.0
            for k in range(36, 39):
                x[k] = 0.0
            return
    ax, ay, az = Fx / m, Fy / m, Fz / m
    x[36], x[37], x[38] = ax, ay, az
    v0 = x[15] + ax * dt
    v1 = x[16] + ay * dt
    v2 = x[17] + az * dt
    x[15], x[16], x[17] = v0, v1, v2
    p0 = x[12] + v0 * dt
    p1 = x[13] + v1 * dt
    p2 = x[14] + v2 * dt
    x[12], x[13], x[14] = p0, p1, p2
    # Euler's equation: J ω̇ = τ − ω × J ω
    w0, w1, w2 = x[9], x[10], x[11]
    hx = p[57] * w0 + p[58] * w1 + p[59] * w2
    hy = p[60] * w0 + p[61] * w1 + p[62] * w2
    hz = p[63] * w0 + p[64] * w1 + p[65] * w2
    bx = tx - (w1 * hz - w2 * hy)
    by = ty - (w2 * hx - w0 * hz)
    bz = tz - (w0 * hy - w1 * hx)
    w0 += (p[66] * bx + p[67] * by + p[68] * bz) * dt
    w1 += (p[69] * bx + p[70] * by + p[71] * bz) * dt
    w2 += (p[72] * bx + p[73] * by + p[74] * bz) * dt
    x[9], x[10], x[11] = w0, w1, w2
    # attitude: R ← R · exp([ω dt]×) (Rodrigues), re-orthonormalised now and then
    ox, oy, oz = w0 * dt, w1 * dt, w2 * dt
    th2 = ox * ox + oy * oy + oz * oz
    if th2 > 0:
        th = math.sqrt(th2)
        s = math.sin(th) / th
        c1 = (1 - math.cos(th)) / th2
        E0, E1, E2 = (1 - c1 * (oy * oy + oz * oz), -s * oz + c1 * ox * oy,
                      s * oy + c1 * ox * oz)
        E3, E4, E5 = (s * oz + c1 * ox * oy, 1 - c1 * (ox * ox + oz * oz),
                      -s * ox + c1 * oy * oz)
        E6, E7, E8 = (-s * oy + c1 * ox * oz, s * ox + c1 * oy * oz,
                      1 - c1 * (ox * ox + oy * oy))
        R0, R1, R2, R3, R4, R5, R6, R7, R8 = (
            R0 * E0 + R1 * E3 + R2 * E6, R0 * E1 + R1 * E4 + R2 * E7,
            R0 * E2 + R1 * E5 + R2 * E8,
            R3 * E0 + R4 * E3 + R5 * E6, R3 * E1 + R4 * E4 + R5 * E7,
            R3 * E2 + R4 * E5 + R5 * E8,
            R6 * E0 + R7 * E3 + R8 * E6, R6 * E1 + R7 * E4 + R8 * E7,
            R6 * E2 + R7 * E5 + R8 * E8)
        x[40] += 1.0
        if x[40] >= 50.0:
            x[40] = 0.0
            # Gram-Schmidt on the columns (sim_bridge.rigid.orthonormalise, the same steps)
            n = math.sqrt(R0 ** 2 + R3 ** 2 + R6 ** 2)
            a0, a1, a2 = R0 / n, R3 / n, R6 / n
            d = a0 * R1 + a1 * R4 + a2 * R7
            b0, b1, b2 = R1 - d * a0, R4 - d * a1, R7 - d * a2
            n = math.sqrt(b0 ** 2 + b1 ** 2 + b2 ** 2)
            b0, b1, b2 = b0 / n, b1 / n, b2 / n
            R0, R1, R2 = a0, b0, a1 * b2 - a2 * b1
            R3, R4, R5 = a1, b1, a2 * b0 - a0 * b2
            R6, R7, R8 = a2, b2, a0 * b1 - a1 * b0
        x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8] = R0, R1, R2, R3, R4, R5, R6, R7, R8
    # ground: the body origin cannot go below z = 0 (home on the ground)
    if v2 >= 0.0 and p2 - (R6 * r0 + R7 * r1 + R8 * r2) >= 0.0:
        yaw = math.atan2(R3, R0)
        cy, sy = math.cos(yaw), math.sin(yaw)
        R0, R1, R2, R3, R4, R5, R6, R7, R8 = cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0
        x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8] = R0, R1, R2, R3, R4, R5, R6, R7, R8
        p2 = r2
        x[14] = p2
        bp0 = p0 - (R0 * r0 + R1 * r1 + R2 * r2)
        bp1 = p1 - (R3 * r0 + R4 * r1 + R5 * r2)
        # keep the horizontal body position where it touched down
        x[12] = p0 + (p0 - (bp0 + (R0 * r0 + R1 * r1)))
        x[13] = p1 + (p1 - (bp1 + (R3 * r0 + R4 * r1)))
        for k in range(9, 12):
            x[k] = 0.0
        for k in range(15, 18):
            x[k] = 0.0
        x[39] = 1.0


ENABLED = os.environ.get("PANELSWEEP_NUMBA", "1") != "0"
"""Whether vehicles switch to the compiled kernel (tests switch it off to stay plain)."""
COMPILE_AFTER_S = 30.0
"""Plant time (s) after which a vehicle switches to the compiled kernel. Importing numba and
loading the cached machine code costs ~1.1 s CPU per process (0.45 s + 0.65 s measured at load 5
in a process that has numpy and the world imported; compiling it the first time on a machine,
~10 s), and the kernel saves ~40 µs per physics step at that load (bench/sim_speed.py), so it
pays back after ~3·10^4 steps (~70 s of flight): a short test never imports numba, a flight
switches once it has flown this long (the same bits, so the switch is invisible in the flight),
and a process that flies many flights (a pytest-xdist worker) pays the import once."""

_compiled: list[Callable[[Any, Any, Any], None] | None] = []


def compiled_core() -> Callable[[Any, Any, Any], None] | None:
    """:func:`plain_core` compiled by numba (once per process; the machine code is cached on
    disk, ``cache=True``), or None when numba is not installed or ``PANELSWEEP_NUMBA=0``."""
    if not _compiled:
        _compiled.append(_compile() if ENABLED else None)
    return _compiled[0]


def _compile() -> Callable[[Any, Any, Any], None] | None:
    try:
        import numba
    except ImportError:
        return None
    # plain_core's own globals, with the rigid body compiled: numba resolves the callee from
    # the function's globals when it compiles it
    glb = dict(plain_core.__globals__)
    glb["_rigid_body"] = numba.njit(cache=True)(_rigid_body)
    fn = types.FunctionType(plain_core.__code__, glb, "plain_core")
    fn.__qualname__ = "plain_core"
    return numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
