"""The hexacopter plant: a 3-D rigid body with six lagged rotors, drag, wind, a LiPo battery and an
ArduCopter-style cascaded controller (position -> velocity -> attitude -> rate -> mixer).

Frames: local NED (m) with the origin at home on the ground; body FRD with its origin at the
hexacopter's own CoG (frame F_B of the paper, rotor plane at z_B = 0). The manipulator system
(the arm, brush, slider and counterweight: mass m_T of eq 1) is a payload whose CoG
``p̄_BM^B`` (eq 1) moves with the arm; the rigid body is integrated about the **composite** CoG,
so a payload CoG offset makes the rotors' thrust produce a moment about it (the static moment
m_T g x̄ a real copter feels), which the controller only sees as a disturbance: a transient
attitude error, then a steady motor imbalance once the rate integrators have taken it up. Internal
motion of the payload conserves momentum (moving the arm forward moves the body back) and its
angular-momentum change (the five-bar's reaction, the terms Q1, Q2 of (22)) acts on the body as
the torque :meth:`Hexacopter.set_payload_reaction` receives.

The controller follows ArduCopter's structure and default gains (AC_PosControl, AC_AttitudeControl,
AP_MotorsMatrix hexa-X with its motor order and yaw factors) in physical units: it uses the
estimated position from the navigation source (the EKF of ``sim_bridge.sensors``), so GPS error
moves the true vehicle, and the true attitude and rates (the IMU is good enough for that).

The per-step part (attitude and rate loops, mixer, rotor lag, rigid body) is
``sim_bridge.vehicle_kernel``: one function over flat float arrays, compiled by numba when it is
installed and plain Python on floats otherwise (the same bits either way); the 100 Hz position
and velocity loops, the wind and the battery are scalar Python here. ``bench/sim_speed.py``
prints what a physics step costs. The battery and the wind are in
``sim_bridge.battery`` and ``sim_bridge.wind``, the gains, sqrt controller and motor layout in
``sim_bridge.copter_control`` (all importable from here too).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from mission.airframe import Airframe
from sim_bridge import vehicle_kernel as _vk
from sim_bridge.battery import Battery, lipo_ocv
from sim_bridge.contracts import PositionTarget, VehicleState
from sim_bridge.copter_control import (
    HEXA_X_MOTORS,
    ControllerGains,
    mixer_matrix,
    shape_pos_vel_accel,
    shape_pos_vel_accel_xy,
    shape_vel_accel_xy,
    sqrt_controller,
    update_pos_vel_accel_xy,
)
from sim_bridge.rigid import inv_sym3
from sim_bridge.wind import Wind

__all__ = [
    "HEXA_X_MOTORS",
    "Battery",
    "ControllerGains",
    "Hexacopter",
    "Wind",
    "lipo_ocv",
    "mixer_matrix",
    "sqrt_controller",
]

G = 9.80665


class Hexacopter:
    """The multicopter with its cascaded controller; implements ``VehicleModel``.

    ``af``: the airframe (``hexacopter`` and ``battery`` sections; the manipulator system's
    mass m_T rides as payload). ``wind``: a :class:`Wind` (default calm). ``nav``: a callable
    returning the navigation error (estimated − true position, m, NED) used by the position
    loop; ``None`` = perfect navigation. ``avionics_power_w``: flight controller, GPS, radio
    and companion computer (W). ``gains``: :class:`ControllerGains`.
    """

    def __init__(self, af: Airframe, *, wind: Wind | None = None,
                 gains: ControllerGains | None = None,
                 nav: Callable[[], tuple[float, float, float]] | None = None,
                 avionics_power_w: float = 8.0, battery_soc: float = 1.0) -> None:
        hx = af.hexacopter
        if hx.rotors != len(HEXA_X_MOTORS):
            raise ValueError(f"hexacopter.rotors = {hx.rotors}: only the 6-rotor hexa-X mixer "
                             "is implemented")
        self.af = af
        self.gains = gains or ControllerGains()
        self.wind = wind or Wind()
        self.nav = nav
        self.avionics_power_w = float(avionics_power_w)
        self.battery = Battery(af, battery_soc)
        self._v_thrust_ref = af.battery.cells * af.battery.cell_empty_v
        self.m_hex = hx.mass_kg
        self.m_pay = af.m_T
        self.mass = self.m_hex + self.m_pay
        self.f_max = hx.max_thrust_per_rotor_n
        self.tau_motor = hx.motor_time_constant_s
        self.drag = hx.drag_coefficient_n_s_m
        self.I_hex = (hx.Ixx_kgm2, hx.Iyy_kgm2, hx.Izz_kgm2)
        A = mixer_matrix(hx.arm_length_m, hx.yaw_moment_per_thrust_m)
        self._rx = tuple(float(v) for v in A[2])       # rotor x (m)
        self._ry = tuple(float(-v) for v in A[1])      # rotor y (m)
        self._kyaw = tuple(float(v) for v in A[3])     # yaw moment per N of thrust (m)
        P = np.linalg.pinv(A)                          # (6, 4) minimum-norm allocation
        self._mix = tuple(tuple(float(v) for v in row) for row in P)
        self._mix_rp = tuple((row[1], row[2]) for row in self._mix)
        self._mix_y = tuple(row[3] for row in self._mix)
        self._mix_rp_flat = tuple(v for row in self._mix_rp for v in row)
        # torque authority (N·m) for the rate integrator limits
        self._tau_max_rp = self.f_max * sum(abs(v) for v in self._rx) / 2
        self._tau_max_y = self.f_max * sum(abs(v) for v in self._kyaw) / 2
        # hover power constant: P_rotor = c Σ f^1.5 with c Σ (m g / 6)^1.5 = P_hover (momentum
        # theory), P_hover = hover_power_w_per_kg · m
        self._pw_c = hx.hover_power_w_per_kg * self.mass / (6 * (self.mass * G / 6) ** 1.5)
        self.aux_power_w = 0.0
        self._lag_dt = self._lag_a = 0.0
        self._t = 0.0
        self._armed = False
        self._ext_cmd: list[float] | None = None
        self._target: PositionTarget | None = None
        self._hold: tuple[float, float, float] | None = None
        self._yaw_hold: float | None = None
        # payload (manipulator system) and external loads
        # until an arm plant says otherwise: the payload CoG at the manipulator base, which is
        # at −p_B^M = (−x_M, h_M) from the hexacopter centre (mission.cog.hexacopter_centre)
        self._pay_cog = (-af.base.x_M_m, 0.0, af.base.h_M_m)
        self._pay_I = (0.0, 0.0, 0.0, 0.0)
        self._reaction = (0.0, 0.0, 0.0)
        self._ext_f = (0.0, 0.0, 0.0)
        self._ext_tau_b = (0.0, 0.0, 0.0)
        self._ext_point_b = (0.0, 0.0, 0.0)
        self._hex_cog = (0.0, 0.0, 0.0)   # the carrier's own CoG in F_B (machine error)
        # the kernel's arrays (layouts in sim_bridge.vehicle_kernel): lists for the plain
        # kernel, numpy arrays once switched to the compiled one; ``_xl`` is the state as a
        # list for the Python readers (the same list on the plain path, a copy after each
        # compiled step)
        self._compiled = False
        self._core = _vk.plain_core
        self._switch_at = _vk.COMPILE_AFTER_S if _vk.ENABLED else math.inf
        self._x, self._p, self._u = [0.0] * _vk.X_LEN, [0.0] * _vk.P_LEN, [0.0] * _vk.U_LEN
        g = self.gains
        self._p[0:11] = [g.ang_rp_p, g.ang_y_p, g.rate_max_y, g.rate_max_rp,
                         1.0 if g.rate_integrators else 0.0, g.rate_imax, g.rate_rp_i,
                         g.rate_y_i, g.rate_rp_p, g.rate_rp_d, g.rate_y_p]
        self._p[14], self._p[15] = self._tau_max_rp, self._tau_max_y
        self._p[17:29] = self._mix_rp_flat
        self._p[29:35] = self._mix_y
        self._p[35] = self.drag
        self._p[36:42], self._p[42:48], self._p[48:54] = self._rx, self._ry, self._kyaw
        self._update_mass_props()
        # rigid-body state about the composite CoG: body level, yaw 0, origin at (0,0,0) on
        # the ground
        x = self._x
        x[12:15] = self._r_cg
        x[0] = x[4] = x[8] = 1.0
        x[39] = 1.0
        self._sync()
        self._reset_integrators()
        # controller outputs kept for inspection (rad): desired roll, pitch, yaw
        self.att_target = (0.0, 0.0, 0.0)
        self._state = VehicleState(motors=np.zeros(6))
        self._publish()

    # ---- payload coupling (called by the arm plant) ---------------------------------------
    def set_payload(self, cog_body: Sequence[float],
                    inertia_about_cog: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        """Set the manipulator system's CoG p̄_BM^B (m, FRD, eq 1) and its inertia about that
        CoG (Ixx, Iyy, Izz, Ixz) in kg·m². The composite CoG moves; the body moves the other
        way so that the composite CoG stays put (momentum conservation)."""
        old = self._r_cg
        self._pay_cog = (float(cog_body[0]), float(cog_body[1]), float(cog_body[2]))
        self._pay_I = tuple(float(v) for v in inertia_about_cog)  # type: ignore[assignment]
        self._update_mass_props()
        if self._on_ground:
            # on the ground the skids hold the body: the composite CoG moves instead
            R, r, x = self._xl, self._r_cg, self._x
            dx, dy, dz = r[0] - old[0], r[1] - old[1], r[2] - old[2]
            x[12] = R[12] + (R[0] * dx + R[1] * dy + R[2] * dz)
            x[13] = R[13] + (R[3] * dx + R[4] * dy + R[5] * dz)
            x[14] = R[14] + (R[6] * dx + R[7] * dy + R[8] * dz)
            self._sync()

    def set_payload_reaction(self, torque_body: Sequence[float]) -> None:
        """Reaction torque (N·m, FRD, about the composite CoG) of the payload's internal motion:
        −d/dt of its angular momentum relative to the body (the Q1, Q2 terms of (22))."""
        self._reaction = (float(torque_body[0]), float(torque_body[1]), float(torque_body[2]))
        self._u[18], self._u[19], self._u[20] = self._reaction

    def set_external_force(self, force_ned: Sequence[float], point_body: Sequence[float]) -> None:
        """An external force (N, NED) on the airframe at ``point_body`` (m, FRD from F_B's
        origin), e.g. the panel's contact and friction force on the brush."""
        self._ext_f = (float(force_ned[0]), float(force_ned[1]), float(force_ned[2]))
        self._ext_point_b = (float(point_body[0]), float(point_body[1]), float(point_body[2]))
        u = self._u
        u[12], u[13], u[14] = self._ext_f
        u[15], u[16], u[17] = self._ext_point_b

    def set_body_cog(self, cog_body: Sequence[float]) -> None:
        """The hexacopter's own CoG (m, FRD) off its rotor centre F_B (a machine error:
        ``sim_bridge.machine_error``); set before flight."""
        self._hex_cog = (float(cog_body[0]), float(cog_body[1]), float(cog_body[2]))
        self._update_mass_props()
        self._x[12:15] = self._r_cg
        self._sync()

    def set_payload_mass(self, m_pay: float) -> None:
        """The manipulator system's mass m_T (kg) changed in flight (water in the brush)."""
        self.m_pay = float(m_pay)
        self.mass = self.m_hex + self.m_pay
        self._update_mass_props()

    @property
    def payload_cog_body(self) -> tuple[float, float, float]:
        """The manipulator system's CoG in F_B (m, FRD)."""
        return self._pay_cog

    @property
    def composite_cog_body(self) -> tuple[float, float, float]:
        """The whole vehicle's CoG in F_B (m, FRD)."""
        return self._r_cg

    def _update_mass_props(self) -> None:
        m, mp, pc = self.mass, self.m_pay, self._pay_cog
        mh, oh = self.m_hex, self._hex_cog
        r = ((mp * pc[0] + mh * oh[0]) / m, (mp * pc[1] + mh * oh[1]) / m,
             (mp * pc[2] + mh * oh[2]) / m)
        self._r_cg = r
        # inertia about the composite CoG: hexacopter (diag about its own CoG, displaced by
        # oh − r), payload (its own inertia about its CoG, displaced by pc − r)
        hx, hy, hz = oh[0] - r[0], oh[1] - r[1], oh[2] - r[2]
        px, py, pz = pc[0] - r[0], pc[1] - r[1], pc[2] - r[2]
        Ixx_p, Iyy_p, Izz_p, Ixz_p = self._pay_I
        Ixx = self.I_hex[0] + mh * (hy * hy + hz * hz) + Ixx_p + mp * (py * py + pz * pz)
        Iyy = self.I_hex[1] + mh * (hx * hx + hz * hz) + Iyy_p + mp * (px * px + pz * pz)
        Izz = self.I_hex[2] + mh * (hx * hx + hy * hy) + Izz_p + mp * (px * px + py * py)
        Ixz = -mh * hx * hz + Ixz_p - mp * px * pz
        Ixy = -mh * hx * hy - mp * px * py
        Iyz = -mh * hy * hz - mp * py * pz
        self._J = (Ixx, Ixy, Ixz, Ixy, Iyy, Iyz, Ixz, Iyz, Izz)
        self._Ji = inv_sym3(Ixx, Ixy, Ixz, Iyy, Iyz, Izz)
        if not hasattr(self, "_J_ctrl"):
            # the controller's fixed nominal inertia (what the tuning was done with)
            self._J_ctrl = (Ixx, Iyy, Izz)
        P = self._p
        P[11:14] = self._J_ctrl
        P[16] = m
        P[54:57] = r
        P[57:66] = self._J
        P[66:75] = self._Ji

    def _sync(self) -> None:
        """The state list the Python side reads, after the kernel or a Python write."""
        self._xl = self._x.tolist() if self._compiled else self._x

    def keep_kernel(self) -> None:
        """Stay on the kernel in use now (no later switch to the compiled one): for runs that
        must not pause (real time)."""
        self._switch_at = math.inf

    def _use_compiled(self) -> None:
        """Switch to the compiled kernel (if numba is there): the same state as arrays."""
        self._switch_at = math.inf
        core = _vk.compiled_core()
        if core is None:
            return
        self._x, self._p, self._u = (np.array(self._x, dtype=float),
                                     np.array(self._p, dtype=float),
                                     np.array(self._u, dtype=float))
        self._core = core
        self._compiled = True
        self._sync()

    @property
    def _on_ground(self) -> bool:
        return self._xl[39] != 0.0

    @_on_ground.setter
    def _on_ground(self, value: bool) -> None:
        self._x[39] = 1.0 if value else 0.0
        self._sync()

    def retune(self) -> None:
        """Take the current inertia as the controller's nominal one: the autopilot is tuned for
        the vehicle as it flies (arm in its initial pose), not for the bare frame."""
        J = self._J
        self._J_ctrl = (J[0], J[4], J[8])
        self._p[11:14] = self._J_ctrl

    # ---- VehicleModel ----------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        """Truth state (see :class:`VehicleState`) after the latest step. The same object is
        refreshed in place, on demand (building numpy arrays every step would cost more than the
        physics)."""
        if self._dirty:
            self._publish()
        return self._state

    @property
    def t(self) -> float:
        """Plant time (s)."""
        return self._t

    def set_armed(self, armed: bool) -> None:
        """Arm (motors spin, the controller runs) or disarm (motors stop at once)."""
        armed = bool(armed)
        if armed and not self._armed:
            self._reset_integrators()
            self._target = None
            self._hold = self._nav_pos()
            self._yaw_hold = self._yaw()
        self._armed = armed
        self._u[6] = 1.0 if armed else 0.0
        self._publish()

    def set_rotor_commands(self, thrust_n: Sequence[float] | None) -> None:
        """Rotor thrust commands (N, ArduPilot motor order) from an external autopilot, which
        then replace the built-in controller (``sim_bridge.ardupilot_json``: ArduPilot SITL
        flies this plant); the rotor lag, thrust ceiling and battery still apply. ``None``
        hands the rotors back to the built-in controller. Lift-off needs ``set_armed(True)``."""
        if thrust_n is None:
            self._ext_cmd = None
            return
        cmd = [float(v) for v in thrust_n]
        if len(cmd) != 6:
            raise ValueError(f"set_rotor_commands needs 6 thrusts, got {len(cmd)}")
        self._ext_cmd = cmd

    def set_target(self, target: PositionTarget | None) -> None:
        """Track ``target``; ``None`` holds the current (estimated) position and heading.

        Per axis: a finite ``pos_ned`` component is tracked with ``vel_ned`` as feed-forward;
        a NaN ``pos_ned`` component (or ``pos_ned`` None) makes that axis track the
        ``vel_ned`` component (0 if not given). ``yaw`` None with ``yaw_rate`` None holds the
        heading; ``yaw_rate`` alone turns at that rate.
        """
        self._target = target
        if target is None:
            self._hold = self._nav_pos()
            self._yaw_hold = self._yaw()
        else:
            if target.pos_ned is not None and len(target.pos_ned) != 3:
                raise ValueError(f"PositionTarget.pos_ned must have 3 components, got "
                                 f"{target.pos_ned!r}")
            if target.vel_ned is not None and len(target.vel_ned) != 3:
                raise ValueError(f"PositionTarget.vel_ned must have 3 components, got "
                                 f"{target.vel_ned!r}")
            self._tgt_pos = (None if target.pos_ned is None
                             else tuple(float(v) for v in target.pos_ned))
            # GUIDED's copy of the target, which its velocity advances between set-points
            self._pin = list(self._tgt_pos) if self._tgt_pos is not None else [0.0] * 3
            self._tgt_vel = (None if target.vel_ned is None
                             else tuple(float(v) for v in target.vel_ned))
            if target.yaw is not None:
                self._yaw_hold = float(target.yaw)
            elif self._yaw_hold is None:
                self._yaw_hold = self._yaw()
            if self._hold is None:
                self._hold = self._nav_pos()

    def step(self, dt: float) -> None:
        """Advance the plant by ``dt`` (s): controller, mixer, motors, rigid body, battery."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        self._t += dt
        if self._t >= self._switch_at:
            self._use_compiled()
        wind = self.wind.step(self._t, dt)
        # what the pack can spin the props up to now (the battery steps after the rotors, so
        # the mixer's and the rotors' ceiling are the same number: computed once)
        ceil = self.f_max * min((self.battery.voltage_v / self._v_thrust_ref) ** 2, 1.0)
        ext = self._ext_cmd
        u = self._u
        if ext is not None:
            self._x[24:30] = ext
            u[5] = 2.0
        elif self._armed:
            if self._t + 1e-12 >= self._next_outer:
                h = self._t - self._t_outer if self._t_outer is not None else dt
                self._t_outer = self._t
                self._next_outer = self._t + 1.0 / self.OUTER_HZ
                self._outer(max(h, dt))
                # the inner loop's inputs change only here (inputs set elsewhere: the armed
                # flag, the external force and the reaction torque by their setters)
                u[0], u[1], u[2] = self.att_target
                u[3] = self._az_up
                u[4] = 1.0 if self._climb else 0.0
            u[5] = 1.0
        else:
            u[5] = 0.0
        # rotor lag (first order, exact for a constant command over the step)
        if dt != self._lag_dt:
            self._lag_dt, self._lag_a = dt, 1.0 - math.exp(-dt / self.tau_motor)
            u[8], u[21] = dt, self._lag_a
        u[7] = ceil
        u[9], u[10], u[11] = wind
        self._core(self._x, self._p, u)
        self._xl = x = self._x.tolist() if self._compiled else self._x
        if x[42] != 0.0:
            # the land detector (in the kernel) relaxes the velocity loop too, and the
            # shaped path may neither slide sideways nor dig below the vehicle
            iv = self._i_vel
            iv[0] = iv[1] = 0.0
            if iv[2] > 0.0:
                iv[2] = 0.0
            if not self._shape_reset:
                p = self._nav_pos()
                pd, vdd, ad = self._pos_d, self._vel_d, self._acc_d
                pd[0], pd[1] = p[0], p[1]
                vdd[0] = vdd[1] = ad[0] = ad[1] = 0.0
                if pd[2] > p[2]:
                    pd[2] = p[2]
                vdd[2] = min(vdd[2], 0.0)
                ad[2] = min(ad[2], 0.0)
        # battery: rotors by momentum theory, plus avionics and the payload's loads
        p_rot = x[41] * self._pw_c
        self.battery.step(p_rot + self.avionics_power_w + self.aux_power_w, dt)
        self._dirty = True

    # ---- controller ------------------------------------------------------------------------
    def _reset_integrators(self) -> None:
        self._next_outer = -math.inf
        self._t_outer: float | None = None
        self._az_up = G
        self._climb = False
        # the shaped desired path (m, m/s, m/s² NED), set from the vehicle at the next tick
        self._pos_d = [0.0, 0.0, 0.0]
        self._vel_d = [0.0, 0.0, 0.0]
        self._acc_d = [0.0, 0.0, 0.0]
        self._shape_reset = True
        self._pos_err = (0.0, 0.0)
        self._vel_err = (0.0, 0.0)      # the velocity PID's filtered error (m/s)
        self._vel_derr = [0.0, 0.0]     # its filtered rate (m/s²)
        self._pid_reset = True
        self._i_vel = [0.0, 0.0, 0.0]
        self._acc_limit: tuple[float, float] | None = None  # saturated xy accel direction
        self._x[30:36] = [0.0] * 6   # rate integrators, previous rate errors
        self._sync()

    def _nav_pos(self) -> tuple[float, float, float]:
        p = self._body_pos()
        if self.nav is None:
            return p
        e = self.nav()
        return (p[0] + e[0], p[1] + e[1], p[2] + e[2])

    def _yaw(self) -> float:
        R = self._xl
        return math.atan2(R[3], R[0])

    OUTER_HZ = 100.0
    """Rate of the position/velocity loops (ArduCopter runs them at 50-400 Hz); the attitude
    and rate loops and the mixer run at every physics step."""

    def _outer(self, dt: float) -> None:
        g = self.gains
        pos = self._nav_pos()
        vel = self._body_vel()
        tgt = self._target
        # ---- the target shaped into a jerk-limited desired path (GUIDED's
        # input_pos_vel_accel_NE / _U: the position loop never sees the raw target) ----
        tp = None if tgt is None else self._tgt_pos
        tv = None if tgt is None else self._tgt_vel
        if tgt is None or (tp is None and tv is None):
            hold = self._hold or pos
            pin: list[float | None] = [hold[0], hold[1], hold[2]]
            vin = [0.0, 0.0, 0.0]
        else:
            pin = [None if tp is None or math.isnan(tp[k]) else self._pin[k] for k in range(3)]
            vin = [0.0 if tv is None or math.isnan(tv[k]) else tv[k] for k in range(3)]
        vmax_xy = 5.0 if tgt is None else tgt.max_speed_xy
        vmax_z = 1.5 if tgt is None else tgt.max_speed_z
        pd, vdd, ad = self._pos_d, self._vel_d, self._acc_d
        if self._shape_reset:
            # init_NE_controller / init_U_controller: the path starts where the vehicle is
            self._shape_reset = False
            pd[:] = pos
            vdd[:] = vel
            ad[:] = (0.0, 0.0, 0.0)
        lim = self._acc_limit
        update_pos_vel_accel_xy(pd, vdd, ad, dt, lim, self._pos_err, self._vel_err)
        pd[2] += vdd[2] * dt + ad[2] * 0.5 * dt * dt
        vdd[2] += ad[2] * dt
        if pin[0] is not None and pin[1] is not None:
            shape_pos_vel_accel_xy((pin[0], pin[1]), vin, (0.0, 0.0), pd, vdd, ad,
                                   vmax_xy, g.accel_xy, g.jerk_xy, dt)
            pxy = True
        else:
            # velocity control: the path's position integrates its velocity (GUIDED keeps
            # stabilising position on it unless told not to)
            shape_vel_accel_xy(vin, (0.0, 0.0), vdd, ad, g.accel_xy, g.jerk_xy, dt)
            pxy = False
        # a vertical velocity target shapes the path's own position (no position correction)
        ad[2] = shape_pos_vel_accel(pd[2] if pin[2] is None else pin[2], vin[2], 0.0, pd[2],
                                    vdd[2], ad[2], vmax_z, g.accel_z, g.jerk_z, dt)
        # the input target moves on with its own velocity between set-points (the end of
        # input_pos_vel_accel_NE advances guided_pos_target)
        if tgt is not None and tp is not None:
            pi = self._pin
            for k in range(3):
                pi[k] += vin[k] * dt
        # ---- position -> velocity (sqrt controller on the path; xy on the error's norm) ----
        ex, ey = pd[0] - pos[0], pd[1] - pos[1]
        en = math.hypot(ex, ey)
        vs = sqrt_controller(en, g.pos_xy_p, g.accel_xy) / en if en > 1e-9 else 0.0
        vd = [vdd[0] + vs * ex, vdd[1] + vs * ey,
              vdd[2] + sqrt_controller(pd[2] - pos[2], g.pos_z_p, g.accel_z)]
        self._pos_err = (ex, ey) if pxy else (0.0, 0.0)
        vn = math.hypot(vd[0], vd[1])
        if vn > vmax_xy > 0:
            vd[0] *= vmax_xy / vn
            vd[1] *= vmax_xy / vn
        vd[2] = min(max(vd[2], -vmax_z), vmax_z)
        # ---- velocity -> acceleration (PI, integrator clamped, plus the path's acceleration
        # as feed-forward, as AC_PosControl does) ----
        iv = self._i_vel
        ax_ = [0.0, 0.0, 0.0]
        # AC_PID_2D::update_all: the error is low-passed (PSC_VELXY_FLTE), D acts on the
        # filtered error's rate, low-passed again (PSC_VELXY_FLTD)
        e0, e1 = vd[0] - vel[0], vd[1] - vel[1]
        fe = self._vel_err
        if self._pid_reset:
            self._pid_reset = False
            fe0, fe1 = e0, e1
            dd = self._vel_derr = [0.0, 0.0]
        else:
            ae = dt / (dt + 1.0 / (2.0 * math.pi * g.vel_xy_filt_e_hz))
            fe0, fe1 = fe[0] + (e0 - fe[0]) * ae, fe[1] + (e1 - fe[1]) * ae
            ad_ = dt / (dt + 1.0 / (2.0 * math.pi * g.vel_xy_filt_d_hz))
            dd = self._vel_derr
            dd[0] += ((fe0 - fe[0]) / dt - dd[0]) * ad_
            dd[1] += ((fe1 - fe[1]) / dt - dd[1]) * ad_
        self._vel_err = (fe0, fe1)
        # AC_PID_2D::update_i: the integrator may not grow along the direction in which the
        # output was saturated last time (the lean-angle limit), and its length is at most IMAX
        d0 = g.vel_xy_i * fe0 * dt
        d1 = g.vel_xy_i * fe1 * dt
        il = math.hypot(iv[0], iv[1])
        iv[0] += d0
        iv[1] += d1
        if lim is not None and d0 * lim[0] + d1 * lim[1] > 0:
            nl = math.hypot(iv[0], iv[1])
            if nl > il:
                iv[0] *= il / nl
                iv[1] *= il / nl
        nl = math.hypot(iv[0], iv[1])
        if nl > g.vel_xy_imax:
            iv[0] *= g.vel_xy_imax / nl
            iv[1] *= g.vel_xy_imax / nl
        ax_[0] = g.vel_xy_p * fe0 + iv[0] + g.vel_xy_d * dd[0] + ad[0]
        ax_[1] = g.vel_xy_p * fe1 + iv[1] + g.vel_xy_d * dd[1] + ad[1]
        ez = vd[2] - vel[2]
        iv[2] = min(max(iv[2] + g.vel_z_i * ez * dt, -g.vel_z_imax), g.vel_z_imax)
        ax_[2] = g.vel_z_p * ez + iv[2] + ad[2]
        amax = G * math.tan(g.angle_max)
        an = math.hypot(ax_[0], ax_[1])
        self._acc_limit = None
        if an > amax:
            ax_[0] *= amax / an
            ax_[1] *= amax / an
            self._acc_limit = (ax_[0] / amax, ax_[1] / amax)
        # ---- acceleration -> lean angles and thrust (ArduPilot accel_to_lean_angles) ----
        yaw_t = self._yaw_hold if self._yaw_hold is not None else self._yaw()
        if tgt is not None and tgt.yaw is None and tgt.yaw_rate is not None:
            yaw_t = yaw_t + tgt.yaw_rate * dt
            self._yaw_hold = yaw_t
        cy, sy = math.cos(yaw_t), math.sin(yaw_t)
        a_fwd = ax_[0] * cy + ax_[1] * sy
        a_rgt = -ax_[0] * sy + ax_[1] * cy
        az_up = G - ax_[2]  # required specific force upwards (m/s²)
        az_up = max(az_up, 0.1 * G)
        pitch_t = math.atan2(-a_fwd, az_up)
        roll_t = math.atan2(a_rgt * math.cos(pitch_t), az_up)
        am = g.angle_max
        pitch_t = min(max(pitch_t, -am), am)
        roll_t = min(max(roll_t, -am), am)
        self.att_target = (roll_t, pitch_t, yaw_t)
        self._az_up = az_up
        self._climb = vd[2] <= -0.1

    # ---- rigid body ------------------------------------------------------------------------
    def _body_pos(self) -> tuple[float, float, float]:
        R, r = self._xl, self._r_cg   # R 0-8, the composite CoG 12-14
        return (R[12] - (R[0] * r[0] + R[1] * r[1] + R[2] * r[2]),
                R[13] - (R[3] * r[0] + R[4] * r[1] + R[5] * r[2]),
                R[14] - (R[6] * r[0] + R[7] * r[1] + R[8] * r[2]))

    def _body_vel(self) -> tuple[float, float, float]:
        # v_origin = v_c + R (ω × (−r))
        R, r = self._xl, self._r_cg   # R 0-8, ω 9-11, v_c 15-17
        cx = -(R[10] * r[2] - R[11] * r[1])
        cy = -(R[11] * r[0] - R[9] * r[2])
        cz = -(R[9] * r[1] - R[10] * r[0])
        return (R[15] + R[0] * cx + R[1] * cy + R[2] * cz,
                R[16] + R[3] * cx + R[4] * cy + R[5] * cz,
                R[17] + R[6] * cx + R[7] * cy + R[8] * cz)

    def _publish(self) -> None:
        self._dirty = False
        R = x = self._xl
        st = self._state
        st.t = self._t
        st.pos_ned = np.array(self._body_pos())
        st.vel_ned = np.array(self._body_vel())
        st.acc_ned = np.array(x[36:39])
        st.rpy = np.array((math.atan2(R[7], R[8]),
                           -math.asin(max(-1.0, min(1.0, R[6]))),
                           math.atan2(R[3], R[0])))
        st.omega_body = np.array(x[9:12])
        st.motors = np.array(x[18:24]) / self.f_max
        b = self.battery
        st.battery_v = b.voltage_v
        st.battery_a = b.current_a
        st.battery_remaining = b.soc
        st.energy_j = b.energy_j
        st.armed = self._armed
        st.landed = self._on_ground

    # ---- inspection helpers for tests and the autopilot --------------------------------------
    @property
    def thrust_ceiling_n(self) -> float:
        """Largest thrust one rotor can give now (N): ``max_thrust_per_rotor_n`` while the
        loaded pack stays above ``cells × cell_empty_v``, below that falling with the square of
        the terminal voltage (prop thrust goes with rpm², rpm with voltage); above it ArduPilot's
        MOT_BAT_VOLT_MIN/MAX compensation keeps the thrust curve the same."""
        return self.f_max * min((self.battery.voltage_v / self._v_thrust_ref) ** 2, 1.0)

    @property
    def rotation(self) -> tuple[float, ...]:
        """Body-to-NED rotation matrix R_B^E, row-major 9-tuple."""
        return tuple(self._xl[0:9])

    @property
    def rotation_ref(self) -> Sequence[float]:
        """R_B^E as the plant's own row-major list, not a copy: for the arm plant's per-step
        read (valid until the next step; never to be written)."""
        return self._xl[0:9]

    @property
    def body_position(self) -> tuple[float, float, float]:
        """F_B origin (hexacopter centre) in NED, m (the same as ``state.pos_ned``)."""
        return self._body_pos()

    @property
    def acceleration_ned(self) -> tuple[float, float, float]:
        """Acceleration of the composite CoG, m/s², NED (zero while on the ground)."""
        x = self._xl
        return (x[36], x[37], x[38])

    @property
    def rotor_thrusts(self) -> tuple[float, ...]:
        """Actual rotor thrusts (N), ArduPilot motor order."""
        return tuple(self._xl[18:24])

    @property
    def rotor_positions(self) -> tuple[tuple[float, float], ...]:
        """Rotor (x, y) positions in F_B (m), ArduPilot motor order."""
        return tuple(zip(self._rx, self._ry))

    @property
    def hover_thrust_fraction(self) -> float:
        """Thrust per rotor at hover over the rotor's maximum (MOT_THST_HOVER)."""
        return self.mass * G / (6 * self.f_max)

    def place(self, pos_ned: Sequence[float], yaw: float = 0.0, airborne: bool = False) -> None:
        """Teleport the vehicle (tests, scenario set-up): body origin at ``pos_ned`` (m),
        level, heading ``yaw`` (rad), at rest. ``airborne`` skips the ground contact state; an
        armed airborne vehicle starts with the rotors at hover thrust."""
        cy, sy = math.cos(yaw), math.sin(yaw)
        x = self._x
        x[0:9] = [cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0]
        r = self._r_cg
        x[12:15] = [float(pos_ned[0]) + cy * r[0] - sy * r[1],
                    float(pos_ned[1]) + sy * r[0] + cy * r[1],
                    float(pos_ned[2]) + r[2]]
        x[15:18] = [0.0, 0.0, 0.0]
        x[9:12] = [0.0, 0.0, 0.0]
        x[39] = 0.0 if airborne else 1.0
        self._sync()
        self._hold = self._nav_pos()
        self._yaw_hold = yaw
        if airborne:
            self._armed = True
            self._u[6] = 1.0
            f = self.mass * G / 6
            x[18:30] = [f] * 12   # rotor thrusts and commands at hover
            self._reset_integrators()
        self._publish()
