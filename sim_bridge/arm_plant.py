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
        """Advance by dt (s)."""
        if self.stalled:
            self.qd = 0.0
            return
        q, cmd = self.q, self.cmd
        e = cmd - q
        lt = self.load_torque
        if abs(lt) > self.stall_torque and e * lt < 0:
            # moving against a load the servo cannot overcome: it holds
            self.qd = 0.0
            return
        # (the comparisons min/max make, written out: two servos every physics step)
        tau = self.tau
        v = e / (dt if dt > tau else tau)
        vm = self.v_max
        if -vm > v:
            v = -vm
        if vm < v:
            v = vm
        q_new = q + v * dt
        if (cmd - q_new) * e < 0:
            q_new = cmd
        self.qd = (q_new - q) / dt
        self.q = q_new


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

    def _step(self, dt: float, g_along: float, g_normal: float) -> None:
        p = self._disc.get(dt) or self._discretise(dt)
        V = min(max(self.duty, -1.0), 1.0) * self.v_supply
        w = self.v / self.r_p
        i = self.i
        tau_g = self.m_c * g_along * self.r_p
        tau_f = self.mu * self.m_c * abs(g_normal) * self.r_p
        if self.jammed:
            self.v = 0.0
            i_ss = V / self.R
            self.i = i_ss + (i - i_ss) * p[8]
            return
        moving = abs(w) > 1e-9
        if not moving:
            # stuck: does the drive (stall torque at this voltage) plus gravity beat stiction?
            drive = self.eta * self.K_t * V / self.R + tau_g
            if abs(drive) <= tau_f:
                i_ss = V / self.R
                self.i = i_ss + (i - i_ss) * p[8]
                self.v = 0.0
                return
            sgn = 1.0 if drive > 0 else -1.0
        else:
            sgn = 1.0 if w > 0 else -1.0
        tau_ext = tau_g - sgn * tau_f
        i_new = p[0] * i + p[1] * w + p[4] * V + p[5] * tau_ext
        w_new = p[2] * i + p[3] * w + p[6] * V + p[7] * tau_ext
        if w_new * sgn < 0:
            w_new = 0.0  # friction stops it within the step
        d_new = self.d + 0.5 * (w + w_new) * self.r_p * dt
        if d_new <= self.stop_lo:
            d_new, w_new = self.stop_lo, max(w_new, 0.0)
        elif d_new >= self.stop_hi:
            d_new, w_new = self.stop_hi, min(w_new, 0.0)
        self.d = d_new
        self.v = w_new * self.r_p
        self.i = i_new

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
        self._k_c = af.brush.contact_stiffness_n_m
        self._press_force = (lambda d: self._k_c * d) if not af.brush.compliant else (
            _compliant_force(af))
        self._c_c = float(contact_damping_ns_m)
        self._mu_c = af.brush.contact_friction
        self._half_w = af.brush.width_m / 2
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

    def set_airframe(self, af: Airframe) -> None:
        """The machine's masses changed in flight (``sim_bridge.machine_error.WetBrush``): the
        component CoGs are evaluated again with ``af`` at the next kinematic sample."""
        self.af = af
        self._m_T = af.m_T
        self._pred = []
        self._evaluate(self.q_a)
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
    def step(self, t: float, dt: float) -> None:
        """Advance the arm plant to time t (s) by dt (s) and load the vehicle with it."""
        self.t = t
        s0, s1 = self.servos
        s0.step(dt)
        s1.step(dt)
        if t + 1e-12 >= self._kin_next:
            self._update_kinematics(t)

        # pose of the body
        veh = self.vehicle
        if veh is not None:
            R = veh.rotation_ref
            pos = veh.body_position
            acc = veh.acceleration_ned
        else:
            pos, R = self.base_pose
            acc = (0.0, 0.0, 0.0)
        # effective gravity (g − a) in the body frame; the rail runs along −x_B as d_c grows
        gx, gy, gz = -acc[0], -acc[1], G - acc[2]
        gbx = R[0] * gx + R[3] * gy + R[6] * gz
        gbz = R[2] * gx + R[5] * gy + R[8] * gz
        sl = self.slider
        sl._step(dt, -gbx, gbz)
        if sl.guard is not None:
            sl.guard()
        # brush point: the kinematic sample moved on by the joints since (J_b Δq, first order)
        J = self._Jb
        qk = self._q_kin
        dq0 = s0.q - qk[0]
        dq1 = s1.q - qk[1]
        bx = self.brush_body[0] + J[0] * dq0 + J[1] * dq1
        bz = self.brush_body[2] + J[2] * dq0 + J[3] * dq1
        bw = (pos[0] + R[0] * bx + R[2] * bz, pos[1] + R[3] * bx + R[5] * bz,
              pos[2] + R[6] * bx + R[8] * bz)
        prev = self._brush_w_prev
        vel = (0.0, 0.0, 0.0) if prev is None else (
            (bw[0] - prev[0]) / dt, (bw[1] - prev[1]) / dt, (bw[2] - prev[2]) / dt)
        self._brush_w_prev = bw
        self.brush_ned = bw
        self._contact(t, bw, vel, (bx, 0.0, bz))
        if self.in_contact or self._loaded:
            # the panel's load on the joints, J_bᵀ F (F in F_B = F_M axes), with the brush
            # Jacobian of the last kinematic sample; the bristles' spring force only (the
            # damping would make a velocity-driven servo chatter between moving and holding)
            F = self._spring_force
            fbx = R[0] * F[0] + R[3] * F[1] + R[6] * F[2]
            fbz = R[2] * F[0] + R[5] * F[1] + R[8] * F[2]
            s0.load_torque = J[0] * fbx + J[2] * fbz
            s1.load_torque = J[1] * fbx + J[3] * fbz
            self._loaded = self.in_contact
        if veh is not None:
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

    def _contact(self, t: float, bw: tuple[float, float, float],
                 vel: tuple[float, float, float], b_body: tuple[float, float, float]) -> None:
        # every physics step: sums on scalars (the same additions, from 0.0, as on the lists
        # they replaced), Panel.local inline, height first (most panels are far from the brush)
        fn_total = 0.0
        F0 = F1 = F2 = 0.0
        S0 = S1 = S2 = 0.0
        hit: str | None = None
        b0, b1, b2 = bw
        v0, v1, v2 = vel
        for pan in self.panels:
            c = pan.corner_ned
            d0, d1, d2 = b0 - c[0], b1 - c[1], b2 - c[2]
            X, U, N = pan._axes
            h = d0 * N[0] + d1 * N[1] + d2 * N[2]
            if h >= 0.0 or h < -pan.max_depth_m:
                continue
            x = d0 * X[0] + d1 * X[1] + d2 * X[2]
            u = d0 * U[0] + d1 * U[1] + d2 * U[2]
            if not (-self._half_w <= x <= pan.width_m + self._half_w and 0.0 <= u <= pan.length_m):
                continue
            n0, n1, n2 = N   # the outward normal (Panel.normal_ned)
            vn = v0 * n0 + v1 * n1 + v2 * n2
            f_static = self._press_force(-h)
            fn = f_static - self._c_c * vn
            if fn < 0.0:   # max(fn, 0.0)
                fn = 0.0
            S0 += f_static * n0
            S1 += f_static * n1
            S2 += f_static * n2
            vt0, vt1, vt2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
            vtn = math.sqrt(vt0 ** 2 + vt1 ** 2 + vt2 ** 2)
            ff = self._mu_c * fn / (0.02 if 0.02 > vtn else vtn)  # regularised Coulomb friction
            F0 += fn * n0 - ff * vt0
            F1 += fn * n1 - ff * vt1
            F2 += fn * n2 - ff * vt2
            fn_total += fn
            hit = pan.id
            if fn > 0:
                self._record(pan.id, t, x, u, fn)
        was = self.in_contact
        self.in_contact = fn_total > 0
        if was and not self.in_contact and self.contact_panel is not None:
            # a zero-force sample closes the contact segment
            path = self._paths.get(self.contact_panel)
            if path:
                last = path[-1]
                path.append((t, last[1], last[2], 0.0, self.brush_duty))
        self.contact_panel = hit if self.in_contact else None
        self.normal_force = fn_total
        self.contact_force_ned = (F0, F1, F2)
        self._spring_force = (S0, S1, S2)
        if self.vehicle is not None and (self.in_contact or self._force_applied):
            self.vehicle.set_external_force(self.contact_force_ned, b_body)
            self._force_applied = self.in_contact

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
def _compliant_force(af: Airframe) -> Callable[[float], float]:
    """``mission.compensation.brush_normal_force`` for one depth δ > 0 (m) in plain floats, the
    same operations in the same order (the numpy version costs ~20 µs a call, every physics
    step in contact); tests/sim_bridge/test_sim_arm_plant.py holds the two equal."""
    b = af.brush
    kb, f0, km, T = (b.contact_stiffness_n_m, b.mount_preload_n, b.mount_stiffness_n_m,
                     b.mount_travel_m)
    lo, gain = f0 / kb, 1.0 + km / kb

    def force(d: float) -> float:
        s = (d - lo) / gain
        s = T if s > T else s
        if s <= 0.0:
            return kb * (d if d > 0.0 else 0.0)
        if s >= T:
            return kb * (d - T)
        return f0 + km * s

    return force


def coverage_fraction(points_s: np.ndarray, in_contact: np.ndarray, width_m: float,
                      length_m: float, brush_width_m: float, patch_m: float = 0.01,
                      cell_m: float = 0.005, max_gap_m: float = 0.05) -> float:
    """Cleaned fraction (0..1) of a W_S × L_S panel (m) from its brush contact path, by the one
    footprint model of :func:`mission.coverage.coverage_grid` (the flight summary's too):
    ``brush_width_m`` across the stroke, ``patch_m`` along it."""
    return coverage_grid(points_s, in_contact, width_m, length_m, brush_width_m, cell_m=cell_m,
                         patch_m=patch_m, max_gap_m=max_gap_m)[1]

