"""The slider control laws and the slider motion controller (section V of the paper).

Pure of I/O and of asyncio: the companion service calls these at its fixed control rate and the
hook bench (``panelsweep rig``) calls the very same objects from its integrator, so what the bench
measures is what flies.

- :class:`SliderPID` is the discrete PID of section V on the encoder position, with a fixed sample
  period, anti-windup, a tolerance band, limit-switch stops and a duty output in [-1, 1].
- :class:`StaticLaw` gives the slider set-point of the static law (2) with saturation (4) from the
  joint angles alone, and while brushing with the contact-moment reference (2c)
  (:mod:`mission.compensation`, :meth:`StaticLaw.setpoint_contact`).
- :class:`DynamicLaw` is the feedback-linearising law (25) (corrected as MODEL-NOTES.md typo 11)
  on the measured pitch and pitch rate, with the outer loop v = -(k1 θ + k2 θ̇ + k3 x3),
  x3 = ∫ -θ dt, gains by pole placement (MODEL-NOTES.md typo 12), saturated per (4).
- :class:`OffLaw` holds the slider where it is told (no compensation).

Every equation has ``setpoint(q_a, pitch, pitch_rate, t) -> d_c`` (m); ``q_a`` are the active
link angles (rad, F_M), pitch nose-up positive (rad), pitch rate (rad/s), ``t`` (s) on the
caller's clock (the hook bench's ``SetpointLaw`` port). The laws the control loop runs, which
decide when each equation applies, are :mod:`companion.laws` (one protocol, one registry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.airframe import Airframe
from mission.errors import PanelsweepError

__all__ = [
    "DynamicLaw",
    "OffLaw",
    "SliderPID",
    "StaticLaw",
]

# --------------------------------------------------------------------------------------------
# The slider motion controller (section V)
# --------------------------------------------------------------------------------------------
class SliderPID:
    """Discrete PID of section V on the encoder position, at a fixed sample period ``dt``.

    The paper's law is u_c[k] = k_p e[k] + k_d (e[k] - e[k-1]) + k_i Σ_j e[j] with
    e[k] = d_c,d - d_c[k]. Here the gains are per second so they do not change with the rate:
    the paper's k_d = ``kd``/ΔT and k_i = ``ki``·ΔT. Two deliberate departures, both standard:
    the derivative acts on the measurement, not on the error, so a step in the set-point (the
    static law jumps when the joints get a step input) does not kick the motor; and the integral
    only accumulates while the output is not saturated in the direction of the error
    (conditional-integration anti-windup) and is clamped to ``integral_limit`` of duty.

    Output: duty in [-1, 1], positive moves the counterweight away from the start (d_c up), as
    :meth:`hardware.interfaces.Slider.drive`. Within ``tolerance_m`` of the set-point the output
    is 0 and the integral frozen ("the operation continues until the error is reasonably close
    to zero", section V), which stops hunting on the encoder quantisation. A closed limit switch
    in the direction of the output forces it to 0 and stops integration that way.

    Units: positions m, ``kp`` duty/m, ``ki`` duty/(m·s), ``kd`` duty/(m/s), ``dt`` s.
    """

    def __init__(self, kp: float, ki: float, kd: float, dt: float, *,
                 tolerance_m: float = 2.5e-4, integral_limit: float = 0.3,
                 out_limit: float = 1.0) -> None:
        for nm, val in (("kp", kp), ("ki", ki), ("kd", kd)):
            if not (math.isfinite(val) and val >= 0):
                raise PanelsweepError(f"SliderPID: {nm} = {val!r}: must be finite and >= 0")
        if not (math.isfinite(dt) and dt > 0):
            raise PanelsweepError(f"SliderPID: dt = {dt!r}: must be a positive period in s")
        if not 0 < out_limit <= 1:
            raise PanelsweepError(f"SliderPID: out_limit = {out_limit!r}: must be in (0, 1]")
        self.kp, self.ki, self.kd, self.dt = float(kp), float(ki), float(kd), float(dt)
        self.tolerance_m = float(tolerance_m)
        self.integral_limit = float(integral_limit)
        self.out_limit = float(out_limit)
        self.reset()

    @classmethod
    def for_airframe(cls, af: Airframe, rate_hz: float = 100.0) -> SliderPID:
        """Gains for the airframe's slider at ``rate_hz``.

        The geared motor makes the slider almost a velocity source, ḋ_c ≈ duty · v_max
        (v_max = r_p ω_0, 13.4 mm/s for the paper's motor). Full duty at 5 mm of error gives a
        position loop time constant 1/(k_p v_max) of about 0.37 s, well inside the speed limit;
        the small integral removes the friction offset (μ_f m_c g r_p is under 1 % of the stall
        torque); the derivative damps the motor's own lag.
        """
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise PanelsweepError(f"SliderPID: rate_hz = {rate_hz!r}: must be > 0")
        res = af.slider.metres_per_count
        return cls(kp=200.0, ki=40.0, kd=1.0, dt=1.0 / rate_hz,
                   tolerance_m=max(2.5e-4, 4 * res))

    def reset(self) -> None:
        """Zero the integral and the derivative history."""
        self.integral = 0.0
        self._prev_meas: float | None = None
        self.last_error = 0.0
        self.last_output = 0.0

    def update(self, setpoint_m: float, position_m: float, *, at_start: bool = False,
               at_end: bool = False) -> float:
        """One sample: set-point d_c,d and encoder position d_c[k] (m), limit switches.

        Returns the duty in [-``out_limit``, ``out_limit``] to apply until the next sample.
        A non-finite set-point or reading (a pose that does not assemble, an encoder fault) gives
        0 (motor off) and leaves the integral alone.
        """
        e = float(setpoint_m) - float(position_m)
        if not math.isfinite(e):
            self.last_error, self.last_output = e, 0.0
            return 0.0
        deriv = 0.0 if self._prev_meas is None else -(position_m - self._prev_meas) / self.dt
        self._prev_meas = float(position_m)
        self.last_error = e
        if abs(e) <= self.tolerance_m:
            self.last_output = 0.0
            return 0.0
        u_pd = self.kp * e + self.kd * deriv
        u_try = u_pd + self.ki * (self.integral + e * self.dt)
        blocked = (at_end and e > 0) or (at_start and e < 0)
        saturated_same_way = abs(u_try) > self.out_limit and np.sign(u_try) == np.sign(e)
        if not blocked and not saturated_same_way:
            self.integral += e * self.dt
            if self.ki > 0:  # clamp the integral's share of the duty
                lim = self.integral_limit / self.ki
                self.integral = min(max(self.integral, -lim), lim)
        u = u_pd + self.ki * self.integral
        u = min(max(u, -self.out_limit), self.out_limit)
        if (at_end and u > 0) or (at_start and u < 0):
            u = 0.0
        self.last_output = u
        return u


# --------------------------------------------------------------------------------------------
# Set-point laws
# --------------------------------------------------------------------------------------------
def _as_qa(q_a: np.ndarray) -> np.ndarray:
    q = np.asarray(q_a, dtype=float)
    if q.shape != (2,) or not np.all(np.isfinite(q)):
        raise PanelsweepError(f"slider law: q_a = {q_a!r}: must be two finite link angles (rad)")
    return q


class OffLaw:
    """No compensation: the slider stays at ``hold_m`` (default: the airframe's initial d_c)."""

    name = "off"

    def __init__(self, af: Airframe, hold_m: float | None = None) -> None:
        self.af = af
        self.hold_m = float(af.slider.d_c_initial_m if hold_m is None else hold_m)

    def setpoint(self, q_a: np.ndarray, pitch: float = 0.0, pitch_rate: float = 0.0,
                 t: float = 0.0) -> float:
        """The held slider position d_c (m), whatever the arm does."""
        return self.hold_m

    def reset(self) -> None:
        """Nothing to forget."""


class StaticLaw:
    """Static law (2) with saturation (4): the d_c that puts the CoG back at its reference.

    By default the reference is the paper's flight choice, the hexacopter centre
    (p̄_d = -p_M^B, i.e. p̄_x = x_M in F_M; :func:`mission.cog.cog_reference`). ``reference_x``
    (m, F_M) sets another one; ``hold=(q_a0, d_c0)`` sets it to the CoG of the unperturbed
    system at t = 0, p̄_d = p̄(q_a0, d_c0) (the first definition under (2)), which is what keeps
    a hanging bench at its initial tilt. Pitch and time are ignored.
    """

    name = "static"

    def __init__(self, af: Airframe, *, reference_x: float | None = None,
                 hold: tuple[np.ndarray, float] | None = None) -> None:
        from mission import cog

        if reference_x is not None and hold is not None:
            raise PanelsweepError("StaticLaw: give reference_x or hold, not both")
        self.af = af
        self._cog = cog
        if hold is not None:
            q0, d0 = hold
            reference_x = float(cog.system_cog(af, _as_qa(q0), float(d0))[0])
        self.reference_x = float(cog.cog_reference(af) if reference_x is None else reference_x)
        self._last_key: tuple[float, float] | None = None
        self._last = math.nan
        self.last_contact_shift = 0.0

    def unsaturated(self, q_a: np.ndarray) -> float:
        """d_c* of (2) (m) before saturation (4)."""
        q = _as_qa(q_a)
        key = (float(q[0]), float(q[1]))
        if key != self._last_key:  # the arm holds still most of the time
            self._last = float(self._cog.static_slider_setpoint(self.af, q,
                                                                reference_x=self.reference_x))
            self._last_key = key
        return self._last

    def setpoint(self, q_a: np.ndarray, pitch: float = 0.0, pitch_rate: float = 0.0,
                 t: float = 0.0) -> float:
        """d_c = f(d_c*) of (2)+(4), m."""
        return float(self._cog.saturate_slider(self.af, self.unsaturated(q_a)))

    def setpoint_contact(self, q_a: np.ndarray, force_n: float, tilt_rad: float) -> float:
        """d_c (m) of (2) with the contact-moment reference (2c) of :mod:`mission.compensation`,
        saturated per (4): the counterweight cancels the arm's weight moment *and* the moment of
        a nominal normal force ``force_n`` (N) on a panel tilted ``tilt_rad`` (rad) about the
        composite CoG. ``force_n`` = 0 is :meth:`setpoint`."""
        from mission.compensation import contact_reference_x

        q = _as_qa(q_a)
        if not (math.isfinite(force_n) and force_n >= 0 and math.isfinite(tilt_rad)):
            raise PanelsweepError(f"StaticLaw: contact force {force_n!r} N, tilt {tilt_rad!r} "
                                  "rad: must be finite, force >= 0")
        if force_n == 0.0:
            self.last_contact_shift = 0.0
            return self.setpoint(q)
        shift = float(contact_reference_x(self.af, q, force_n, tilt_rad)) - \
            self._cog.cog_reference(self.af)
        self.last_contact_shift = shift  # c_x* of (2c), m: the CoG offset meant on purpose
        d = self._cog.static_slider_setpoint(self.af, q, reference_x=self.reference_x + shift)
        return float(self._cog.saturate_slider(self.af, d))

    def reset(self) -> None:
        """Nothing to forget."""


@dataclass
class _DynState:
    x3: float = 0.0
    t_prev: float | None = None
    q_prev: np.ndarray | None = None
    qd_prev: np.ndarray | None = None
    pitch_f: float | None = None
    rate_f: float | None = None
    last: float | None = None


class DynamicLaw:
    """Dynamic law (25), corrected as MODEL-NOTES.md typo 11, with the outer loop of (26).

    The pitch is feedback-linearised to θ̈ = v with v = -(k1 θ_e + k2 θ̇ + k3 x3),
    θ_e = θ - ``pitch_ref``, x3 = ∫ -θ_e dt, and the gains from
    :func:`mission.dynamics.outer_loop_gains` (triple pole at -``omega`` rad/s). The joint rates
    and accelerations in Q1, Q2 are taken from the caller (``q_a_dot``, ``q_a_ddot``) or, when
    not given, by finite differences of successive ``q_a`` on ``t`` (the plan is a known function
    of time). The measured pitch and rate pass a first-order low-pass of ``filter_hz`` (the IMU's
    noise would otherwise reach the slider through the gravity terms; 0 turns it off). The output
    is saturated per (4) and rate-limited to ``max_rate_m_s`` (default: the slider's no-load
    speed r_p ω_0; 0 disables): a set-point the slider cannot follow would only wind up the
    integrator and the slider PID. The integrator x3 does not grow while the output is held by
    either limit (anti-windup).

    ``fixed_inertia`` is the pitch inertia of the parts (22) does not list (kg·m²): the
    hexacopter's I_yy in flight (the default), the bench structure on the hook. ``pivot`` is the
    pitch axis in F_B (x, z down, m) relative to the hexacopter centre: (0, 0) in flight, the hook
    on the bench.
    """

    name = "dynamic"

    def __init__(self, af: Airframe, omega: float = 1.5, *, pitch_ref: float = 0.0,
                 fixed_inertia: float | None = None, filter_hz: float = 4.0,
                 pivot: tuple[float, float] = (0.0, 0.0),
                 max_rate_m_s: float | None = None) -> None:
        from mission import cog, dynamics

        self.af = af
        self._cog = cog
        self._dyn = dynamics
        self.omega = float(omega)
        self.k1, self.k2, self.k3 = dynamics.outer_loop_gains(self.omega)
        self.pitch_ref = float(pitch_ref)
        self.model = dynamics.ReducedModel.from_airframe(af, pivot=pivot,
                                                         fixed_inertia=fixed_inertia)
        if filter_hz < 0 or not math.isfinite(filter_hz):
            raise PanelsweepError(f"DynamicLaw: filter_hz = {filter_hz!r}: must be >= 0")
        self.filter_hz = float(filter_hz)
        rate = af.slider.max_speed_m_s if max_rate_m_s is None else float(max_rate_m_s)
        if rate < 0 or not math.isfinite(rate):
            raise PanelsweepError(f"DynamicLaw: max_rate_m_s = {max_rate_m_s!r}: must be >= 0")
        self.max_rate_m_s = rate
        self._arm_key: tuple[float, ...] | None = None
        self._arm = None
        self._s = _DynState()

    def reset(self) -> None:
        """Zero the integrator x3, the filters and the finite-difference history."""
        self._s = _DynState()

    @property
    def x3(self) -> float:
        """The outer loop's integral state x3 = ∫ -(θ - θ_ref) dt, rad·s."""
        return self._s.x3

    def setpoint(self, q_a: np.ndarray, pitch: float = 0.0, pitch_rate: float = 0.0,
                 t: float = 0.0, *, q_a_dot: np.ndarray | None = None,
                 q_a_ddot: np.ndarray | None = None, slider_velocity: float = 0.0,
                 slider_position: float | None = None) -> float:
        """d_c set-point (m) of (25) + (4) for the measured pitch (rad) and rate (rad/s).

        ``q_a_dot``/``q_a_ddot`` (rad/s, rad/s²) default to finite differences of the plan;
        ``slider_velocity`` (m/s) is v_c of (25); ``slider_position`` (m) is used for J_yy only
        (default: the last set-point)."""
        q = _as_qa(q_a)
        s = self._s
        if not (math.isfinite(pitch) and math.isfinite(pitch_rate)):
            # no usable attitude this period: hold the last set-point, keep the state clean
            return s.last if s.last is not None else float(self.af.slider.d_c_initial_m)
        dt = 0.0 if s.t_prev is None else float(t) - s.t_prev
        if s.t_prev is not None and dt < 0:
            raise PanelsweepError(f"DynamicLaw: t = {t!r} went backwards (last {s.t_prev!r})")
        # measured pitch through the low-pass
        if s.pitch_f is None or dt == 0.0 or self.filter_hz == 0.0:
            pf = float(pitch) if s.pitch_f is None or self.filter_hz == 0.0 else s.pitch_f
            rf = float(pitch_rate) if s.rate_f is None or self.filter_hz == 0.0 else s.rate_f
        else:
            a = 1.0 - math.exp(-2 * math.pi * self.filter_hz * dt)
            pf = s.pitch_f + a * (float(pitch) - s.pitch_f)
            rf = s.rate_f + a * (float(pitch_rate) - s.rate_f)
        # joint rates from the caller or by finite differences of the plan
        if q_a_dot is None:
            qd = np.zeros(2) if (s.q_prev is None or dt <= 0) else (q - s.q_prev) / dt
        else:
            qd = np.asarray(q_a_dot, dtype=float)
        if q_a_ddot is None:
            qdd = np.zeros(2) if (s.qd_prev is None or dt <= 0) else (qd - s.qd_prev) / dt
        else:
            qdd = np.asarray(q_a_ddot, dtype=float)
        err = pf - self.pitch_ref
        x3_new = s.x3 - err * dt
        v = -(self.k1 * err + self.k2 * rf + self.k3 * x3_new)
        dci = slider_position if slider_position is not None else s.last
        key = (*q.tolist(), *np.ravel(qd).tolist(), *np.ravel(qdd).tolist())
        if key != self._arm_key:  # the arm holds still most of the time: reuse its terms
            self._arm = self._dyn.arm_terms(self.af, q, qd, qdd, pivot=self.model.pivot)
            self._arm_key = key
        d_raw = self._dyn.dynamic_law(self.af, q, pf, rf, v, v_c=slider_velocity,
                                      model=self.model, arm=self._arm, d_c_inertia=dci)
        d_raw = float(d_raw)
        if not math.isfinite(d_raw):  # singular (|θ| near 90°): hold the last good output
            d = s.last if s.last is not None else float(self.af.slider.d_c_initial_m)
        else:
            d = float(self._cog.saturate_slider(self.af, d_raw))
            if self.max_rate_m_s > 0 and s.last is not None:
                step = self.max_rate_m_s * dt
                d = min(max(d, s.last - step), s.last + step)
            # conditional-integration anti-windup: d_raw grows with x3 (∂u/∂x3 = −J k3/(m_c g)
            # > 0), so x3 may not move further in the direction in which a limit holds d
            push = x3_new - s.x3
            held_up, held_down = d < d_raw, d > d_raw
            if not ((held_up and push > 0) or (held_down and push < 0)):
                s.x3 = x3_new
        s.pitch_f, s.rate_f = pf, rf
        s.t_prev, s.q_prev, s.qd_prev, s.last = float(t), q, qd, d
        return d
