"""The arm, the slider and the brush as a plant coupled to the hexacopter body.

- Joint servos: each link angle follows its command through the servo's own position loop (first
  order, ``servo_tau_s``) at most at the servo's speed (airframe ``servo.max_speed_deg_s``),
  inside the joint range A1; a stalled servo holds its angle.
- The five-bar's geometry comes from the mission model: ``mission.cog.component_cogs`` (eq 1,
  with the forward kinematics (5)-(8) inside) for every component's CoG, and the brush point from
  those CoGs. It is evaluated at ``kinematics_hz`` while the joints move (cached when they do
  not); between samples the brush point follows the joints through the brush Jacobian.
  The payload CoG p̄_BM^B (eq 1) and its inertia go to the vehicle; the change of the payload's
  angular momentum relative to the body is the five-bar's (and counterweight's) reaction torque on
  the body (the Q1, Q2 terms of (22)).
- The slider: the counterweight on a rigid belt (stretch neglected as in (22)-(23)), driven by the
  DC motor of section IV-B, L_m di/dt = −R_m i − K_e ω + V_m with ω = ḋ_c / r_p (MODEL-NOTES typo
  10), τ = η K_t i at the pulley (section II-F's 50 % efficiency), the counterweight and pulley
  inertia (m_c r_p² + I_p) ω̇ = τ − b_c r_p² ω + r_p (F_g − F_f) as in (23), F_g the effective
  gravity along the rail (body pitch and acceleration), F_f the rails' Coulomb friction μ_f m_c g
  (section II-F). The linear (i, ω) part is integrated exactly (matrix exponential per step), so
  the 0.25 ms electrical and ~4 ms mechanical time constants are stable at any physics rate;
  friction sticks and slips. Hard end stops lie 2 mm beyond the two limit switches, which close at
  d_c = L_c/2 and L_s − L_c/2 (eq 4). The quadrature encoder counts pulley revolutions from
  power-on (``slider.encoder_counts_per_rev`` per revolution).
- The brush: its motor draws ``brush.motor_power_w`` × duty. In contact with a panel surface the
  bristles push back with k δ + c δ̇ (``brush.contact_stiffness_n_m``, penetration δ along the
  panel normal; with a spring-loaded holder, ``brush.mount_*``, the static part is
  :func:`mission.compensation.brush_normal_force`) and Coulomb friction μ F_n against the
  sliding direction
  (``brush.contact_friction``); the force acts on the airframe at the brush point. The contact
  path on each panel is recorded in the panel frame F_S (x along the bottom edge, y up the slope)
  for :func:`coverage_fraction`.

Faults (through ``sim_bridge.faults``): ``slider.jammed``, ``slider.encoder_dead``,
``slider.stuck[which]``, ``servos[i].stalled``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.linalg import expm

from mission.airframe import Airframe
from mission.cog import component_cogs, hexacopter_centre
from mission.coverage import coverage_grid
from mission.kinematics import servo_to_link
from sim_bridge import arm_kernel as _ak
from sim_bridge import vehicle_kernel as _vk

__all__ = [
    "INITIAL_SERVO_DEG",
    "ArmPlant",
    "ContactSample",
    "ServoPlant",
    "SliderPlant",
    "coverage_fraction",
]

G = 9.80665
INITIAL_SERVO_DEG = (105.0, 115.0)
"""Section VI's initial servo angles (deg); link angles q = π − q_servo."""

ContactSample = tuple[float, float, float, float, float]
"""(t s, x_S m, y_S m, normal force N, brush duty) of one recorded contact point."""


class ServoPlant:
    """One joint servo: link angle q (rad) tracking its command at most at ``v_max`` (rad/s).

    ``load_torque`` (N·m): the generalised force J_pᵀ F of the panel's force on this joint; above
    ``stall_torque`` the servo cannot move against it (a brush rammed into a panel stalls the
    servos instead of pressing harder)."""

    def __init__(self, name: str, q0: float, q_lo: float, q_hi: float, v_max: float,
                 tau_s: float = 0.03) -> None:
        self.name = name
        self.q_lo, self.q_hi = float(q_lo), float(q_hi)
        self.q = min(max(float(q0), self.q_lo), self.q_hi)
        self.cmd = self.q
        self.qd = 0.0
        self.v_max = float(v_max)
        self.tau = float(tau_s)
        self.stalled = False
        # generalised force of external loads on this joint (N·m, J_pᵀ F) beyond the stall
        # torque: the servo cannot move against it (it may still give way to it)
        self.load_torque = 0.0
        self.stall_torque = math.inf

    def command(self, q: float) -> float:
        """Command link angle q (rad), clamped to the joint range; returns what was commanded."""
        self.cmd = min(max(float(q), self.q_lo), self.q_hi)
        return self.cmd

    def step(self, dt: float) -> None:
        """Advance by dt (s) (``sim_bridge.arm_kernel.servo_step``, the arm plant's kernel's
        own arithmetic)."""
        self.q, self.qd = _ak.servo_step(self.q, self.cmd, 1.0 if self.stalled else 0.0,
                                         self.load_torque, self.stall_torque, self.tau,
                                         self.v_max, dt)


class SliderPlant:
    """Counterweight, belt, pulley and DC motor (section IV-B), limit switches and encoder.

    State: ``d`` counterweight position d_c (m, eq 1), ``v`` = ḋ_c (m/s), ``i`` motor current (A).
    ``duty`` in [−1, 1] sets V_m = duty · V_supply (positive moves d_c up).
    """

    STOP_MARGIN_M = 0.002

    def __init__(self, af: Airframe, d0: float | None = None) -> None:
        s = af.slider
        self.af = af
        self.r_p = s.r_p_m
        self.m_c = s.m_c_kg
        self.J = s.I_p_kgm2 + s.m_c_kg * s.r_p_m ** 2
        self.b = s.b_c_ns_m * s.r_p_m ** 2
        self.R = s.R_m_ohm
        self.L = s.L_m_h
        self.K_e = s.K_e
        self.K_t = s.K_t
        self.eta = s.gear_efficiency
        self.mu = s.mu_f
        self.v_supply = s.supply_voltage_v
        self.d_min = s.d_c_min_m
        self.d_max = s.d_c_max_m
        self.stop_lo = self.d_min - self.STOP_MARGIN_M
        self.stop_hi = self.d_max + self.STOP_MARGIN_M
        self.m_per_count = s.metres_per_count
        self.d = float(s.d_c_initial_m if d0 is None else d0)
        if not self.stop_lo <= self.d <= self.stop_hi:
            raise ValueError(f"slider start d_c = {self.d} m outside the rail "
                             f"[{self.stop_lo}, {self.stop_hi}]")
        self.v = 0.0
        self.i = 0.0
        self.duty = 0.0
        self._d_ref = self.d           # encoder zero at power-on
        self._counts_frozen: int | None = None
        self.jammed = False
        self.encoder_dead = False
        self.stuck: dict[str, bool | None] = {"start": None, "end": None}
        self._disc: dict[float, tuple[float, ...]] = {}
        self.guard: Callable[[], None] | None = None

    # ---- sensors -----------------------------------------------------------------------------
    def counts(self) -> int:
        """Quadrature encoder count since power-on (freezes on an encoder dropout)."""
        c = math.floor((self.d - self._d_ref) / self.m_per_count + 0.5)
        if self.encoder_dead:
            if self._counts_frozen is None:
                self._counts_frozen = self._last_counts
            return self._counts_frozen
        self._counts_frozen = None
        self._last_counts = c
        return c

    _last_counts = 0

    def at_start(self) -> bool:
        """Start limit switch (closes at d_c ≤ L_c/2, eq 4), unless stuck."""
        st = self.stuck["start"]
        return st if st is not None else self.d <= self.d_min

    def at_end(self) -> bool:
        """End limit switch (closes at d_c ≥ L_s − L_c/2), unless stuck."""
        st = self.stuck["end"]
        return st if st is not None else self.d >= self.d_max

    @property
    def electrical_power_w(self) -> float:
        """Power drawn from the motor driver's supply, W (≥ 0)."""
        return max(self.duty * self.v_supply * self.i, 0.0)

    # ---- dynamics ------------------------------------------------------------------------------
    def _discretise(self, dt: float) -> tuple[float, ...]:
        A = np.array([[-self.R / self.L, -self.K_e / self.L],
                      [self.eta * self.K_t / self.J, -self.b / self.J]])
        B = np.array([[1.0 / self.L, 0.0], [0.0, 1.0 / self.J]])
        M = np.zeros((4, 4))
        M[:2, :2] = A * dt
        M[:2, 2:] = B * dt
        E = expm(M)
        Phi, Gam = E[:2, :2], E[:2, 2:]
        out = (*Phi.ravel(), *Gam.ravel(), math.exp(-self.R * dt / self.L))
        self._disc[dt] = tuple(float(x) for x in out)
        return self._disc[dt]

    def step(self, dt: float, g_along: float = 0.0, g_normal: float = G) -> None:
        """Advance by dt (s). ``g_along``: effective gravity along +d_c (m/s², body frame, from
        pitch and acceleration); ``g_normal``: its magnitude normal to the rail (friction).
        Then runs ``guard()`` (the motor driver's limit-switch cut-off) if one is installed."""
        self._step(dt, g_along, g_normal)
        if self.guard is not None:
            self.guard()

    def kernel_params(self, dt: float) -> tuple[float, ...]:
        """The slider's parameters for a step of dt (s) as ``sim_bridge.arm_kernel`` lays
        them out (the discretisation, then the motor, rail and stops)."""
        p = self._disc.get(dt) or self._discretise(dt)
        return (*p, self.r_p, self.m_c, self.mu, self.v_supply, self.R, self.eta, self.K_t,
                self.stop_lo, self.stop_hi)

    def _step(self, dt: float, g_along: float, g_normal: float) -> None:
        self.d, self.v, self.i = _ak.slider_step(
            self.kernel_params(dt), self.d, self.v, self.i, float(self.duty),
            1.0 if self.jammed else 0.0, dt, g_along, g_normal)

    def zero_encoder_here(self, d_value: float) -> None:
        """Re-zero the encoder so that the current position reads ``d_value`` (homing)."""
        self._d_ref = self.d - d_value
        self._counts_frozen = None


class ArmPlant:
    """Servos, five-bar, slider and brush coupled to a vehicle (or standing alone).

    Each evaluation of A's model is one batched call for this configuration and the
    ``PREDICT_SAMPLES`` the joints reach in the next samples at their current speed, each with
    ±ε neighbours for the Jacobians of every CoG and of the brush point (central differences).
    Between samples the brush follows the actual joint angles (p_n + J_b Δq). At a later sample
    the nearest of those configurations within ``PREDICTION_TOL_RAD`` is used, moved to the
    actual angles through its Jacobians (error ~½|∂²p/∂q²|Δq², a few µm); only when none is
    that near is A's model called again.

    ``vehicle``: a :class:`~sim_bridge.vehicle.Hexacopter` to couple to, or ``None`` (the base
    is then fixed in the world at ``base_pose``, tilted by :meth:`set_attitude`). ``panels``:
    panel surfaces (``sim_bridge.world.Panel``). ``q_a0``: initial link angles (rad, default
    section VI's servo (105°, 115°)); ``d_c0``: initial counterweight position (m, default
    ``slider.d_c_initial_m``). ``contact_damping_ns_m``: bristle damping normal to the panel.
    """

    PREDICTION_TOL_RAD = 3e-3
    PREDICT_SAMPLES = 4

    def __init__(self, af: Airframe, *, vehicle: Any = None, panels: Sequence[Any] = (),
                 q_a0: Sequence[float] | None = None, d_c0: float | None = None,
                 kinematics_hz: float = 50.0, servo_tau_s: float = 0.03,
                 contact_damping_ns_m: float = 5.0, record_spacing_m: float = 0.002) -> None:
        if not kinematics_hz > 0:
            raise ValueError(f"kinematics_hz must be > 0, got {kinematics_hz!r}")
        self.af = af
        self.vehicle = vehicle
        self.panels = list(panels)
        q0 = (servo_to_link(np.radians(INITIAL_SERVO_DEG)) if q_a0 is None
              else np.asarray(q_a0, dtype=float))
        lo, hi = af.q_min, af.q_min + af.q_r
        vmax = math.radians(af.servo.max_speed_deg_s)
        self.servos = (ServoPlant("q1", float(q0[0]), lo[0], hi[0], vmax, servo_tau_s),
                       ServoPlant("q2", float(q0[1]), lo[1], hi[1], vmax, servo_tau_s))
        for sv in self.servos:
            sv.stall_torque = af.servo.stall_torque_nm
        self.slider = SliderPlant(af, d_c0)
        self.brush_duty = 0.0
        self.t = 0.0
        self._kin_period = 1.0 / kinematics_hz
        self._kin_next = 0.0
        self._hc = tuple(float(v) for v in hexacopter_centre(af))  # p_B^M in F_M
        self._j2 = tuple(float(v) for v in af.joint_positions[1])
        self._m_T = af.m_T
        ipb = getattr(af.slider, "I_p_body_kgm2", None)
        self._I_p_body = af.slider.I_p_kgm2 if ipb is None else ipb
        self._c_c = float(contact_damping_ns_m)
        # the contact's parameters in sim_bridge.arm_kernel's layout (the servos' part, 0-5,
        # is added per step size: _kernel_params)
        self._contact_params = (af.brush.width_m / 2, self._c_c, af.brush.contact_friction,
                                *_press_params(af))
        # the per-step core: sim_bridge.arm_kernel's, plain first, compiled after
        # COMPILE_AFTER_S of plant time (the vehicle's rule; the same bits either way)
        self._core: Callable[..., None] = _ak.plain_core
        self._compiled = False
        self._switch_at = _ak.COMPILE_AFTER_S if _vk.ENABLED else math.inf
        self._vp: list[float] = [0.0] * 57   # the vehicle's CoG offset for a plain arm kernel
        self._vp_src: Any = None
        self._run_s = 0.0   # plant time stepped (a standalone arm's clock may start anywhere)
        self._kp: tuple[float, Any, Any] | None = None
        self._pan_rows: Any = []
        self._pan_list: Any = None
        self._pan_n = -1
        self._hits: Any = []
        self._a: Any = [0.0] * _ak.A_LEN
        self._al: Any = self._a   # the state as a list (a copy of the compiled kernel's)
        self._in: tuple[Any, ...] = (None,) * 6
        self._rec_sp = float(record_spacing_m)
        self._attitude = (0.0, 0.0, 0.0)
        self.base_pose: tuple[tuple[float, float, float], tuple[float, ...]] = (
            (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
        # kinematic cache, and the next sample predicted at constant joint speed
        self._q_kin: tuple[float, float] | None = None
        self._pred: list[tuple[Any, ...]] = []
        self._idx: tuple[int, int, int] = (0, 0, 0)  # rows of link2, link4, brush
        self.kin_evaluated = 0
        self.kin_predicted = 0
        self._comp: list[tuple[float, float]] = []
        self._masses: tuple[float, ...] = ()
        self._cw_index = -1
        self._d_kin = self.slider.d
        self._d_last = math.nan
        self.brush_M = (0.0, 0.0)
        self.brush_body = (0.0, 0.0, 0.0)
        self._Jb = (0.0, 0.0, 0.0, 0.0)  # d(brush x, z)/d(q1, q2) at the sample, m/rad
        self.psi_n = 0.0
        self.cog_body = (0.0, 0.0, 0.0)
        self._h_prev: float | None = 0.0
        self._r_prev: list[tuple[float, float]] | None = None
        self.reaction_torque_y = 0.0
        # contact
        self.in_contact = False
        self.contact_panel: str | None = None
        self.normal_force = 0.0
        self.contact_force_ned = (0.0, 0.0, 0.0)
        self._spring_force = (0.0, 0.0, 0.0)
        self._brush_w_prev: tuple[float, float, float] | None = None
        self.brush_ned = (0.0, 0.0, 0.0)
        self._paths: dict[str, list[ContactSample]] = {}
        self._force_applied = False
        self._loaded = False
        self._update_kinematics(0.0, first=True)
        self._write_kinematics()

    def set_airframe(self, af: Airframe) -> None:
        """The machine's masses changed in flight (``sim_bridge.machine_error.WetBrush``): the
        component CoGs are evaluated again with ``af`` at the next kinematic sample."""
        self.af = af
        self._m_T = af.m_T
        self._pred = []
        self._evaluate(self.q_a)
        self._write_kinematics()
        self._d_last = math.nan   # the next sample recomputes the payload CoG with them
        self._h_prev = None       # and does not read the mass step as angular momentum

    # ---- inputs ------------------------------------------------------------------------------
    @property
    def q_a(self) -> tuple[float, float]:
        """Actual link angles (q1, q2), rad."""
        return (self.servos[0].q, self.servos[1].q)

    @property
    def d_c(self) -> float:
        """Actual counterweight position d_c, m."""
        return self.slider.d

    def set_attitude(self, roll: float, pitch: float, yaw: float = 0.0) -> None:
        """Attitude of the base (rad) when no vehicle is coupled: pitch from whatever autopilot
        is connected (the standalone backend), for the slider's gravity load."""
        self._attitude = (float(roll), float(pitch), float(yaw))
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        R = (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
             sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
             -sp, cp * sr, cp * cr)
        self.base_pose = (self.base_pose[0], R)

    @property
    def spring_force(self) -> tuple[float, float, float]:
        """The panel's static (spring) force on the brush, NED, N: bristles and holder, without
        the damping (what the holder's travel sensor reads, issue 17)."""
        return self._spring_force

    def add_panel(self, panel: Any) -> None:
        """Add a panel surface the brush can touch."""
        self.panels.append(panel)

    # ---- stepping ------------------------------------------------------------------------------
    def _press_force(self, d: float) -> float:
        """The panel's static push on the brush (N) at penetration d (m)."""
        return _ak.press_force(d, (0.0,) * 6 + self._contact_params)

    def keep_kernel(self) -> None:
        """Stay on the kernel in use now (no later switch to the compiled one): for runs that
        must not pause (real time). Coupled to a vehicle, the plant follows the vehicle's."""
        self._switch_at = math.inf

    def _use_compiled(self) -> None:
        """Switch to the compiled kernel (if numba is there): the same state as an array."""
        self._switch_at = math.inf
        core = _ak.compiled_core()
        if core is not None:
            self._core = core
            self._compiled = True
            self._a = np.array(self._a, dtype=float)
            self._al = self._a.tolist()
            self._in = (None,) * 6
            self._pan_list = None   # the panels and the parameters again, as arrays
            self._kp = None

    def _kernel_params(self, dt: float) -> tuple[Any, Any]:
        kp = self._kp
        if kp is None or kp[0] != dt:
            s0, s1 = self.servos
            c = (float(s0.stall_torque), float(s0.tau), float(s0.v_max),
                 float(s1.stall_torque), float(s1.tau), float(s1.v_max), *self._contact_params)
            sp = self.slider.kernel_params(dt)
            if self._compiled:
                # arrays: numba's dispatcher types a tuple argument element by element
                c, sp = np.array(c), np.array(sp)
            self._kp = kp = (dt, c, sp)
            self._a[1] = dt
        return kp[1], kp[2]

    def _panel_rows(self) -> Any:
        """The panels in the kernel's layout (a list of tuples for the plain kernel, an array
        for the compiled one), rebuilt when the list of panels changes."""
        if self._pan_list is not self.panels or self._pan_n != len(self.panels):
            rows = []
            for pan in self.panels:
                X, U, N = pan._axes
                rows.append((*pan.corner_ned, *X, *U, *N, float(pan.max_depth_m),
                             float(pan.width_m), float(pan.length_m)))
            n = max(len(rows), 1)
            if self._compiled:
                self._pan_rows = np.array(rows, dtype=float).reshape(-1, _ak.PANEL_LEN)
                self._hits = np.zeros((n, 4))
            else:
                self._pan_rows = rows
                self._hits = [[0.0] * 4 for _ in range(n)]
            self._pan_list, self._pan_n = self.panels, len(self.panels)
        return self._pan_rows

    def _write_kinematics(self) -> None:
        """The kinematic sample's brush Jacobian, joint angles and brush point into the
        kernel's state (after each sample and each evaluation of A's model)."""
        J, qk, bb = self._Jb, self._q_kin, self.brush_body
        a = self._a
        a[17], a[18], a[19], a[20] = J
        a[21], a[22], a[23], a[24] = qk[0], qk[1], bb[0], bb[2]

    def _vehicle_arrays(self) -> tuple[Any, Any]:
        """The vehicle kernel's state and parameters (read by the arm's kernel for the body's
        pose), or, standing alone, the same layout made from ``base_pose``."""
        veh = self.vehicle
        if veh is not None:
            if self._compiled or not veh._compiled:
                return veh._x, veh._p
            # a plain arm kernel beside a compiled vehicle: the vehicle's list copy of its
            # state and its composite CoG offset (the same floats as its arrays hold)
            vp = self._vp
            if veh._r_cg is not self._vp_src:
                self._vp_src = veh._r_cg
                vp[54], vp[55], vp[56] = veh._r_cg
            return veh._xl, vp
        pos, R = self.base_pose
        vx = [*map(float, R), 0.0, 0.0, 0.0, *map(float, pos), *(0.0,) * 24]
        vp = [0.0] * 57
        if self._compiled:
            return np.array(vx), np.array(vp)
        return vx, vp

    def step(self, t: float, dt: float) -> None:
        """Advance the arm plant to time t (s) by dt (s) and load the vehicle with it: the
        servos, then (when due) the kinematic sample, then the slider, the brush point and its
        contact (``sim_bridge.arm_kernel``), then the limit-switch guard."""
        self.t = t
        veh = self.vehicle
        self._run_s += dt
        if (not self._compiled and self._run_s >= self._switch_at
                and (veh is None or veh._compiled)):
            # coupled, the compiled kernel reads the vehicle's arrays: not before the vehicle's
            self._use_compiled()
        # (the parameters, panels and the vehicle's arrays are rebuilt only when they change:
        # checked inline, every physics step)
        kp = self._kp
        if kp is not None and kp[0] == dt:
            c, sp = kp[1], kp[2]
        else:
            c, sp = self._kernel_params(dt)
        pans = self._pan_rows
        if self.panels is not self._pan_list or len(self.panels) != self._pan_n:
            pans = self._panel_rows()
        hits = self._hits
        core = self._core
        a = self._a
        s0, s1 = self.servos
        sl = self.slider
        al = self._al
        if (s0.q is not al[2] or s1.q is not al[7] or sl.d is not al[12] or s0.qd is not al[4]
                or s1.qd is not al[9] or sl.v is not al[13] or sl.i is not al[14]
                or s0.load_torque is not al[6] or s1.load_torque is not al[11]):
            # the state was written from outside since the last step (a test placing the
            # joints, a reset): the kernel takes it from the objects (otherwise it keeps its
            # own, which the objects mirror)
            a[2], a[4], a[6] = s0.q, s0.qd, s0.load_torque
            a[7], a[9], a[11] = s1.q, s1.qd, s1.load_torque
            a[12], a[13], a[14] = sl.d, sl.v, sl.i
        # the inputs the companion's hardware and the faults set (written when one of them
        # is another object than the last time: numpy's item writes cost)
        last = self._in
        if (s0.cmd is not last[0] or s1.cmd is not last[1] or sl.duty is not last[2]
                or s0.stalled is not last[3] or s1.stalled is not last[4]
                or sl.jammed is not last[5]):
            a[3], a[5] = s0.cmd, 1.0 if s0.stalled else 0.0
            a[8], a[10] = s1.cmd, 1.0 if s1.stalled else 0.0
            a[15], a[16] = float(sl.duty), 1.0 if sl.jammed else 0.0
            self._in = (s0.cmd, s1.cmd, sl.duty, s0.stalled, s1.stalled, sl.jammed)
        vx, vp = ((veh._x, veh._p) if veh is not None and (self._compiled or not veh._compiled)
                  else self._vehicle_arrays())
        if t + 1e-12 >= self._kin_next:
            # the sample reads the stepped joints and the slider before its step
            a[0] = 1.0
            core(a, c, sp, pans, hits, vx, vp)
            al = a.tolist() if self._compiled else a
            s0.q, s0.qd, s1.q, s1.qd = al[2], al[4], al[7], al[9]
            self._update_kinematics(t)
            self._write_kinematics()
            if veh is None or (veh._compiled and not self._compiled):
                vx, vp = self._vehicle_arrays()   # (a copy: the sample moved the body's CoG)
            a[0] = 2.0
        else:
            a[0] = 0.0
        core(a, c, sp, pans, hits, vx, vp)
        self._al = al = a.tolist() if self._compiled else a
        s0.q, s0.qd, s0.load_torque = al[2], al[4], al[6]
        s1.q, s1.qd, s1.load_torque = al[7], al[9], al[11]
        sl.d, sl.v, sl.i = al[12], al[13], al[14]
        # the guard after the contact, which does not read the motor duty it may cut
        if sl.guard is not None:
            sl.guard()
        self._brush_w_prev = self.brush_ned = (al[26], al[27], al[28])
        self._loaded = al[29] != 0.0
        nh = int(al[39])
        if nh:
            for row in (hits.tolist() if self._compiled else hits)[:nh]:
                self._record(self.panels[int(row[3])].id, t, row[0], row[1], row[2])
        was = self.in_contact
        self.in_contact = in_contact = al[30] != 0.0
        if was and not in_contact and self.contact_panel is not None:
            # a zero-force sample closes the contact segment
            path = self._paths.get(self.contact_panel)
            if path:
                last = path[-1]
                path.append((t, last[1], last[2], 0.0, self.brush_duty))
        self.contact_panel = self.panels[int(al[38])].id if in_contact else None
        self.normal_force = al[31]
        self.contact_force_ned = (al[32], al[33], al[34])
        self._spring_force = (al[35], al[36], al[37])
        if veh is not None:
            if in_contact or self._force_applied:
                veh.set_external_force(self.contact_force_ned, (al[40], 0.0, al[41]))
                self._force_applied = in_contact
            # electrical_power_w inline (every physics step)
            p_sl = sl.duty * sl.v_supply * sl.i
            veh.aux_power_w = (2 * self.af.servo.power_w + (p_sl if p_sl > 0.0 else 0.0)
                               + self.brush_duty * self.af.brush.motor_power_w)

    @property
    def electrical_power_w(self) -> float:
        """Servos (holding), slider motor and brush motor, W."""
        return (2 * self.af.servo.power_w + self.slider.electrical_power_w
                + self.brush_duty * self.af.brush.motor_power_w)

    def _update_kinematics(self, t: float, first: bool = False) -> None:
        q = self.q_a
        if (not first and q == self._q_kin and self.slider.d == self._d_last
                and self.reaction_torque_y == 0.0):
            # nothing moved since the last sample: the payload is as it was
            self._t_kin = t
            self._kin_next = t + self._kin_period
            self._h_prev = 0.0  # nothing moves relative to the body: no angular momentum
            return
        self._d_last = self.slider.d
        if self._q_kin is None or abs(q[0] - self._q_kin[0]) > 1e-9 or \
                abs(q[1] - self._q_kin[1]) > 1e-9:
            tol = self.PREDICTION_TOL_RAD
            best, pred = tol, None
            for cand in self._pred:
                err = max(abs(q[0] - cand[0][0]), abs(q[1] - cand[0][1]))
                if err <= best:
                    best, pred = err, cand
            if pred is not None:
                # the nearest sample evaluated ahead, moved to the actual angles through the
                # Jacobians of A's CoGs evaluated with it (error second order in Δq)
                qp, comp, self._d_kin, self._Jb, Jc = pred
                dq0, dq1 = q[0] - qp[0], q[1] - qp[1]
                self._comp = [(x + j[0] * dq0 + j[1] * dq1, z + j[2] * dq0 + j[3] * dq1)
                              for (x, z), j in zip(comp, Jc)]
                self.brush_M, self.psi_n = self._brush_from_cogs(self._idx, self._comp)
                self._q_kin = q
                self.kin_predicted += 1
            else:
                self._evaluate(q)
        # counterweight moves along −x of F_M as d_c grows (eq 1), between FK evaluations too
        cw = self._comp[self._cw_index]
        shift = self.slider.d - self._d_kin
        comp = list(self._comp)
        comp[self._cw_index] = (cw[0] - shift, cw[1])
        hx, hz = self._hc
        r = [(x - hx, z - hz) for x, z in comp]   # component CoGs in F_B (x, z)
        m = self._masses
        mT = self._m_T
        # (sums left to right from 0.0, as sum() adds floats)
        sx = sz = 0.0
        for mi, (x, z) in zip(m, r):
            sx += mi * x
            sz += mi * z
        cx, cz = sx / mT, sz / mT
        Ixx = Izz = sxz = 0.0
        for mi, (x, z) in zip(m, r):
            Ixx += mi * (z - cz) ** 2
            Izz += mi * (x - cx) ** 2
            sxz += mi * (x - cx) * (z - cz)
        Ixz = -sxz
        self.cog_body = (cx, 0.0, cz)
        # brush point in F_B at this sample (between samples: + J_b (q − q_sample), in step)
        self.brush_body = (self.brush_M[0] - hx, 0.0, self.brush_M[1] - hz)
        dtk = t - getattr(self, "_t_kin", t)
        # reaction torque: −dh/dt, h_y = Σ m (z ẋ − x ż) − M (z_c ẋ_c − x_c ż_c) about the
        # composite CoG (the hexacopter itself sits at F_B's origin, at rest in F_B)
        if self._r_prev is not None and dtk > 0:
            h = 0.0
            for mi, ri, rp in zip(m, r, self._r_prev):
                vx, vz = (ri[0] - rp[0]) / dtk, (ri[1] - rp[1]) / dtk
                h += mi * (ri[1] * vx - ri[0] * vz)
            M = mT + (self.vehicle.m_hex if self.vehicle is not None else 0.0)
            rcx, rcz = mT * cx / M, mT * cz / M
            px = pz = 0.0
            for mi, rp in zip(m, self._r_prev):
                px += mi * rp[0]
                pz += mi * rp[1]
            pcx, pcz = px / M, pz / M
            h -= M * (rcz * (rcx - pcx) / dtk - rcx * (rcz - pcz) / dtk)
            # the pulley and motor rotor spinning about the body's y axis: the I_py/r_p term of
            # (22), with the sign (22) gives it next to −m_c (p_c)_z
            h += self._I_p_body * self.slider.v / self.slider.r_p
            if self._h_prev is not None:
                self.reaction_torque_y = -(h - self._h_prev) / dtk
            self._h_prev = h
        self._r_prev = r
        self._t_kin = t
        self._kin_next = t + self._kin_period
        if self.vehicle is not None:
            self.vehicle.set_payload(self.cog_body, (Ixx, Ixx + Izz, Izz, Ixz))
            self.vehicle.set_payload_reaction((0.0, self.reaction_torque_y, 0.0))

    _EPS_Q = 1e-6

    def _evaluate(self, q: tuple[float, float]) -> None:
        """One batched call of A's ``component_cogs``: this sample, the sample one period on at
        the joints' current speed (the prediction), and ±ε neighbours of both for the brush
        Jacobian J_b = ∂p_n/∂q_a (central differences)."""
        T = self._kin_period
        s0, s1 = self.servos
        ahead = [(min(max(q[0] + s0.qd * T * k, s0.q_lo), s0.q_hi),
                  min(max(q[1] + s1.qd * T * k, s1.q_lo), s1.q_hi))
                 for k in range(self.PREDICT_SAMPLES + 1)]
        e = self._EPS_Q
        batch = []
        for a, b in ahead:
            batch += [(a, b), (a + e, b), (a - e, b), (a, b + e), (a, b - e)]
        masses, pos, names = component_cogs(self.af, np.array(batch), self.slider.d)
        self.kin_evaluated += 1
        idx = {n: i for i, n in enumerate(names)}
        bidx = (idx["link2"], idx["link4"], idx["brush"])
        # plain floats from here on (the same IEEE operations as numpy's on these values,
        # without a numpy temporary per difference)
        P = pos.tolist()
        isfinite = math.isfinite
        h2 = 2 * e

        def sample(k: int) -> tuple[Any, ...] | None:
            """CoGs, brush point, ψ_n, J_b and every CoG's Jacobian of batch entry k (None if
            it does not close)."""
            rows = P[5 * k:5 * k + 5]
            for r in rows:
                for x, z in r:
                    if not (isfinite(x) and isfinite(z)):
                        return None
            r0, r1, r2, r3, r4 = rows
            comp = [(x, z) for x, z in r0]
            # ∂(x, z)/∂q1 and ∂(x, z)/∂q2 of every component, as (∂x/∂q1, ∂x/∂q2, ∂z/∂q1, ∂z/∂q2)
            Jc = [((a[0] - b[0]) / h2, (c[0] - d[0]) / h2, (a[1] - b[1]) / h2,
                   (c[1] - d[1]) / h2) for a, b, c, d in zip(r1, r2, r3, r4)]
            br = [self._brush_from_cogs(bidx, r) for r in rows]
            J = ((br[1][0][0] - br[2][0][0]) / h2, (br[3][0][0] - br[4][0][0]) / h2,
                 (br[1][0][1] - br[2][0][1]) / h2, (br[3][0][1] - br[4][0][1]) / h2)
            return comp, br[0][0], br[0][1], J, Jc

        now = sample(0)
        if now is not None or self._q_kin is None:
            if now is None:
                raise ValueError(f"initial arm configuration q_a = {q} rad does not assemble")
            self._masses = tuple(float(m) for m in masses)
            self._cw_index = idx["counterweight"]
            self._idx = bidx
            self._comp, self.brush_M, self.psi_n, self._Jb, _ = now
            self._d_kin = self.slider.d
            self._q_kin = q
        # this sample and the ones ahead stay usable while the joints pass near them
        self._pred = []
        for k in range(self.PREDICT_SAMPLES + 1 if (s0.qd or s1.qd) else 1):
            smp = now if k == 0 else sample(k)
            if smp is not None:
                self._pred.append((ahead[k], smp[0], self.slider.d, smp[3], smp[4]))

    def _brush_from_cogs(self, idx: tuple[int, int, int], rows: Any
                         ) -> tuple[tuple[float, float], float]:
        """Brush point p_n and ψ_n from A's component CoGs (eq 1 as mission.cog defines them:
        p̄_2 = J2 + L2/2 e2, p̄_4 = elbow2 + L4/2 e4, p̄_n = tip + d_n/2 e_ψ), so one call of
        ``component_cogs`` per sample gives both the CoGs and the brush (no second FK).
        ``idx``: the rows of link2, link4 and the brush; ``rows``: (x, z) floats per component."""
        l2, l4, bc = rows[idx[0]], rows[idx[1]], rows[idx[2]]
        j2 = self._j2
        elbow2 = (2 * l2[0] - j2[0], 2 * l2[1] - j2[1])
        tip = (2 * l4[0] - elbow2[0], 2 * l4[1] - elbow2[1])
        brush = (2 * bc[0] - tip[0], 2 * bc[1] - tip[1])
        return brush, math.atan2(brush[1] - bc[1], brush[0] - bc[0])

    def _record(self, pid: str, t: float, x: float, u: float, fn: float) -> None:
        path = self._paths.setdefault(pid, [])
        if path:
            last = path[-1]
            if (last[3] > 0 and (x - last[1]) ** 2 + (u - last[2]) ** 2 < self._rec_sp ** 2
                    and t - last[0] < 0.1 and last[4] == self.brush_duty):
                return
        path.append((t, x, u, fn, self.brush_duty))

    # ---- outputs ------------------------------------------------------------------------------
    def contact_path(self, panel_id: str) -> dict[str, np.ndarray]:
        """The recorded brush contact path on one panel: arrays ``t`` (s), ``x_s`` (m along the
        bottom edge), ``y_s`` (m up the slope), ``force`` (N, 0 closes a segment), ``duty``."""
        rows = self._paths.get(panel_id, [])
        a = np.array(rows, dtype=float).reshape(-1, 5)
        return {"t": a[:, 0], "x_s": a[:, 1], "y_s": a[:, 2], "force": a[:, 3],
                "duty": a[:, 4]}

    def contact_panels(self) -> list[str]:
        """Ids of the panels the brush has touched."""
        return sorted(self._paths)

    def coverage(self, panel_id: str, brush_width_m: float | None = None,
                 require_brush_on: bool = True) -> float:
        """Cleaned fraction (0..1) of panel ``panel_id`` from the recorded contact path
        (:func:`coverage_fraction`); only samples with the brush spinning count by default."""
        pan = next((p for p in self.panels if p.id == panel_id), None)
        if pan is None:
            raise KeyError(f"no panel {panel_id!r} in this plant")
        cp = self.contact_path(panel_id)
        ok = cp["force"] > 0
        if require_brush_on:
            ok &= cp["duty"] > 0
        return coverage_fraction(np.stack([cp["x_s"], cp["y_s"]], axis=-1), ok, pan.width_m,
                                 pan.length_m, brush_width_m or self.af.brush.width_m,
                                 patch_m=self.af.brush.d_n_m)

    def joint_torques(self) -> tuple[float, float]:
        """Generalised force J_pᵀ F (N·m) of the current contact force on (q1, q2): the torque
        the servos must resist (``mission.workspace.joint_torques``)."""
        from mission.workspace import joint_torques

        F = self.contact_force_ned
        if self.vehicle is not None:
            R = self.vehicle.rotation
        else:
            R = self.base_pose[1]
        fbx = R[0] * F[0] + R[3] * F[1] + R[6] * F[2]
        fbz = R[2] * F[0] + R[5] * F[1] + R[8] * F[2]
        tau = joint_torques(self.af, np.array(self.q_a), np.array([fbx, fbz]))
        return float(tau[0]), float(tau[1])


# ---- pure numpy ------------------------------------------------------------------------------
def _press_params(af: Airframe) -> tuple[float, ...]:
    """The brush's contact spring in ``sim_bridge.arm_kernel.press_force``'s layout (flag,
    k_b, then the holder's F_0, k_m, travel, F_0/k_b, 1 + k_m/k_b; zeros without one)."""
    b = af.brush
    kb = b.contact_stiffness_n_m
    if not b.compliant:
        return (0.0, float(kb), 0.0, 0.0, 0.0, 0.0, 0.0)
    f0, km, T = b.mount_preload_n, b.mount_stiffness_n_m, b.mount_travel_m
    return (1.0, float(kb), float(f0), float(km), float(T), f0 / kb, 1.0 + km / kb)


def _compliant_force(af: Airframe) -> Callable[[float], float]:
    """``mission.compensation.brush_normal_force`` for one depth δ > 0 (m) in plain floats, as
    the kernel computes it (the numpy version costs ~20 µs a call, every physics step in
    contact); tests/sim_bridge/test_sim_arm_plant.py holds the two equal."""
    c = (0.0,) * 9 + _press_params(af)
    return lambda d: _ak.press_force(d, c)


def coverage_fraction(points_s: np.ndarray, in_contact: np.ndarray, width_m: float,
                      length_m: float, brush_width_m: float, patch_m: float = 0.01,
                      cell_m: float = 0.005, max_gap_m: float = 0.05) -> float:
    """Cleaned fraction (0..1) of a W_S × L_S panel (m) from its brush contact path, by the one
    footprint model of :func:`mission.coverage.coverage_grid` (the flight summary's too):
    ``brush_width_m`` across the stroke, ``patch_m`` along it."""
    return coverage_grid(points_s, in_contact, width_m, length_m, brush_width_m, cell_m=cell_m,
                         patch_m=patch_m, max_gap_m=max_gap_m)[1]

