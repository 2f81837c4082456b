"""The fixed-rate control loop: servos along the plan, slider law + PID, logging.

One :class:`ArmController` owns the machine's devices (``hardware.interfaces.HardwareSet``) while
the service runs. Its :meth:`ArmController.run` task ticks at a fixed rate (absolute schedule on
the event loop's clock, so it runs unchanged on the lockstep virtual-time loop):

1. the servo set-points: the plan's q_a(t) while a stroke is followed (On-During), corrected
   each tick for the body's measured lean (roll, pitch, yaw from ATTITUDE: the IK of the planned
   brush point moved into F_M, companion/pose_correction.py; low-passed, rate-limited, bounded,
   the plan's q_a as fallback; of the measured *position* error only the part along the
   stroke, ``correct_along_track``: the full error made coverage worse with a rigid brush,
   chasing the altitude estimate, see ``correct_position``), a rate-limited
   move towards a target pose (unfold, stow), or held;
2. the slider set-point from the law selected by ``--law``: the dynamic law (25) while hovering
   over a panel (the state it was derived for), the static law (2)+(4) elsewhere, or ``off``
   (slider held); pitch from the autopilot's ATTITUDE or the IMU;
3. the slider PID (section V) on the encoder position, with the limit switches;
4. one CSV row of the control signals and a :class:`Snapshot` for the supervisor and telemetry.

While a stroke is followed under the static law the slider set-point is the plan's d_c(t), which
the planner computed with the same law (2)+(4) along the same q_a(t) - unless the service gave
the panel's nominal brush load (``contact_loads``): then, from settling onto the first stroke
until the retract, the static law uses the contact-moment reference (2c)
(mission/compensation.py) at the commanded q_a, so that the counterweight cancels the brush's
contact moment as well as the arm's weight; the CoG shift (eq 1) is
evaluated by the supervisor at its rate and for the log in one vectorised call after the flight,
which keeps a tick well under a millisecond (bench/loop.py).

The pilot is in charge: when the vehicle leaves GUIDED/OFFBOARD (or the link drops) the loop
freezes a stroke or an unfold on the very next tick and switches the brush off; only a stow is
still carried out. A device fault (``DeviceFault``) stops the slider and is reported in the
snapshot. Cancelling the task leaves the devices safe: slider and brush off, servos holding.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.control import DynamicLaw, OffLaw, SliderPID, StaticLaw
from hardware.interfaces import DeviceFault, HardwareSet
from mission.frames import heading_vector

__all__ = ["ArmController", "ArmStopped", "Snapshot", "TickStats", "stow_pose"]


#: phases in which the brush is on (or is being put on) the panel: settling onto a stroke,
#: brushing, and the short lift between strokes of a segment (the counterweight needs seconds to
#: travel, so it is not moved back and forth for a lift of a few centimetres)
_CONTACT_PHASES = ("settle", "clean", "reposition")


class ArmStopped(Exception):
    """A motion was stopped by the loop itself because the companion lost control."""


def stow_pose(af: Any) -> np.ndarray:
    """The stowed arm: the paper's initial configuration q_a = (105°, 115°) servo angles
    (section VI), i.e. link angles (75°, 65°) rad, brush 45 cm forward and 5 cm above the base."""
    from mission.kinematics import servo_to_link

    return np.asarray(servo_to_link(np.radians([105.0, 115.0])), dtype=float)


@dataclass
class Snapshot:
    """Latest state of the control loop (SI; read by the supervisor and telemetry)."""

    t: float = 0.0
    q_cmd: tuple[float, float] = (0.0, 0.0)
    d_sp: float = 0.0
    d_c: float = math.nan
    duty: float = 0.0
    pitch: float | None = None
    roll: float | None = None
    pitch_rate: float = 0.0
    pitch_err: float = 0.0
    cog_x: float = math.nan   # filled by the supervisor task (eq 1 at its rate)
    cog_ref: float = 0.0      # CoG offset the law means (m): c_x* of (2c) while brushing, else 0
    at_start: bool = False
    at_end: bool = False
    device_fault: str | None = None
    mode: str = "idle"
    law: str = "static"
    phase: str = ""
    panel: str = ""
    stroke: str = ""
    over_panel: bool = False
    brush: float = 0.0
    ticks: int = 0


@dataclass
class TickStats:
    """Timing of the loop: scheduled period, measured periods and CPU time per tick (s)."""

    period_s: float
    periods: list[float]
    cpu_s: list[float]


class _Motion:
    def __init__(self, kind: str, fut: asyncio.Future[Any], *, target: np.ndarray | None = None,
                 stroke: Any = None, t0: float = 0.0, uncontrolled_ok: bool = False):
        self.kind = kind
        self.fut = fut
        self.target = target
        self.stroke = stroke
        self.t0 = t0
        self.uncontrolled_ok = uncontrolled_ok


class ArmController:
    """The control loop task and the arm commands the executor awaits (see module docstring).

    ``vehicle`` supplies ``in_control``, ``link_ok``, ``attitude()`` -> (roll, pitch, pitch_rate)
    or None, ``position()``, ``target()``, ``battery()`` -> (V, A) and ``motor_imbalance()``;
    ``log`` is a :class:`companion.summary.ControlLog` or None. The dynamic law is evaluated
    at ``law_rate_hz`` (at most the loop rate), the slider PID at ``rate_hz``.
    """

    def __init__(self, af: Any, hw: HardwareSet, vehicle: Any, *, law: str = "dynamic",
                 rate_hz: float = 50.0, log: Any = None, pitch_source: str = "attitude",
                 dynamic_omega: float = 1.5, cpu_clock: Callable[[], float] | None = None,
                 law_rate_hz: float = 50.0):
        from mission import cog

        if law not in ("dynamic", "static", "off"):
            raise ValueError(f"law = {law!r}: one of dynamic, static, off")
        self.af = af
        self.hw = hw
        self.vehicle = vehicle
        self.law_name = law
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.log = log
        self.pitch_source = pitch_source
        self._cog = cog
        self.static = StaticLaw(af)
        self.dynamic = DynamicLaw(af, omega=dynamic_omega)
        self.off = OffLaw(af)
        self.pid = SliderPID.for_airframe(af, rate_hz=self.rate_hz)
        self.snap = Snapshot(law="off" if law == "off" else "static")
        self.q_cmd = stow_pose(af)
        self.q_stow = stow_pose(af)
        self.servo_speed = math.radians(af.servo.max_speed_deg_s) * 0.5  # gentle, loaded
        # the static set-point may move at 80 % of the slider's no-load speed (section II-F)
        self.slider_follow_speed = 0.8 * af.slider.max_speed_m_s
        self.slider_tol = 0.004  # m: "arrived" for a move (a few PID tolerance bands)
        self._motion: _Motion | None = None
        self._tau = 0.0
        self._stopped_tau = 0.0
        self._plan_dc: float | None = None
        self._law_every = max(1, math.ceil(self.rate_hz / law_rate_hz - 1e-9))
        self._law_count = 0
        self._d_dyn: float | None = None
        self._static_cache: tuple[np.ndarray, float] | None = None
        self._brush_on = False
        self._force_static = False
        self._slider_enabled = True
        self._prev_law = ""
        self._ctx = ("", "", "", False)
        #: nominal brush load per panel id, (normal force N, panel tilt rad): with it the static
        #: law uses the contact-moment reference (2c) from the first stroke's settle to the
        #: retract (mission.compensation); empty = the plain static law (2)+(4) everywhere
        self.contact_loads: dict[str, tuple[float, float]] = {}
        self._contact_cache: tuple[np.ndarray, str, float, float] | None = None
        #: closed-loop brush placement (companion/pose_correction.py): the station the executor
        #: holds over a stroke, (target local NED (3,) m, yaw rad, panel tilt rad, anchor q_a)
        self.pose_correction = True
        self.max_correction_m = 0.08
        self.correction_tau_s = 0.3
        self.correction_rate = 0.6
        self.max_joint_correction = 0.15  # rad
        self.correct_position = False
        #: the along-stroke part of the measured position error only (the bristles' friction
        #: pushes the vehicle back 1-3 cm on an up stroke): the arm runs the brush along its
        #: line by it; across is not in the arm's plane, along the normal the holder takes it
        self.correct_along_track = True
        self.along_track_tau_s = 2.0   # its own low-pass: the push is slow, estimate noise not
        self._along_f = 0.0
        self._station: tuple[np.ndarray, float, float, np.ndarray] | None = None
        self._dq_corr = np.zeros(2)
        self.corr_ok = 0
        self.corr_fallback = 0
        self._cpu = cpu_clock
        self.stats = TickStats(self.dt, [], [])
        self.keep_stats = False
        for s in hw.servos:
            s.set_speed_limit(self.servo_speed)

    # ---- commands from the executor ----------------------------------------------------------
    def _new_motion(self, kind: str, **kw: Any) -> asyncio.Future[Any]:
        loop = asyncio.get_running_loop()
        if self._motion is not None and not self._motion.fut.done():
            self._motion.fut.cancel()
        fut = loop.create_future()
        self._motion = _Motion(kind, fut, **kw)
        return fut

    async def _await_motion(self, fut: asyncio.Future[Any], timeout: float | None) -> Any:
        try:
            if timeout is None:
                return await fut
            return await asyncio.wait_for(asyncio.shield(fut), timeout)
        finally:
            if not fut.done():
                fut.cancel()
            if self._motion is not None and self._motion.fut is fut:
                self._motion = None  # hold where we are

    async def move_to(self, q_a: np.ndarray, timeout: float) -> None:
        """Move the servos to link angles ``q_a`` (rad) at the servo speed limit."""
        self.set_station(None)
        fut = self._new_motion("move", target=np.asarray(q_a, dtype=float).copy())
        await self._await_motion(fut, timeout)

    async def stow(self, timeout: float) -> None:
        """Stow the arm (allowed also while the pilot has control); brush off."""
        self._brush_on = False
        self.set_station(None)
        fut = self._new_motion("move", target=self.q_stow.copy(), uncontrolled_ok=True)
        await self._await_motion(fut, timeout)

    async def follow(self, stroke: Any, offset_s: float = 0.0) -> float:
        """Follow the stroke's q_a(t) from ``offset_s`` (s) to its end; returns its duration."""
        loop = asyncio.get_running_loop()
        if self.law_name == "dynamic":
            self.dynamic.reset()
        fut = self._new_motion("follow", stroke=stroke, t0=loop.time() - float(offset_s))
        return await self._await_motion(fut, None)

    def freeze(self) -> float:
        """Stop the arm where it is now; returns how far (s) into the stroke it had got."""
        m = self._motion
        tau = self._tau if (m is not None and m.kind == "follow") else self._stopped_tau
        self._stopped_tau = 0.0
        self.set_station(None)
        if m is not None and not m.fut.done():
            m.fut.cancel()
        self._motion = None
        return tau

    async def wait_slider(self, timeout: float) -> bool:
        """Wait (at most ``timeout`` s) until the counterweight is within the arrival tolerance
        of its set-point, so that a stroke does not start with the slider still travelling to
        the contact-moment set-point (2c) (it moves ~13 mm/s). True if it arrived."""
        loop = asyncio.get_running_loop()
        t_end = loop.time() + float(timeout)
        while True:
            s = self.snap
            if (not self._slider_enabled or s.device_fault is not None or not math.isfinite(s.d_c)
                    or abs(s.d_c - s.d_sp) <= self.slider_tol):
                return True
            if loop.time() >= t_end:
                return False
            await asyncio.sleep(self.dt)

    def set_station(self, target_ned: np.ndarray | None, yaw: float = 0.0,
                    tilt_rad: float = 0.0, q_anchor: np.ndarray | None = None) -> None:
        """The hover set-point (local NED, m) and yaw (rad) the vehicle holds over a stroke, or
        None. While set and a stroke is followed, the servos are corrected for the measured
        attitude (``correct_position``: and position) error, so that the brush stays on the
        point it would have with the vehicle level on its set-point (pose_correction.py);
        ``q_anchor``: the stroke's first planned q_a (kept for the record)."""
        self._along_f = 0.0
        if target_ned is None:
            self._station = None
            self._dq_corr = np.zeros(2)
            return
        qa = self.q_cmd.copy() if q_anchor is None else np.asarray(q_anchor, float).copy()
        self._station = (np.asarray(target_ned, float).copy(), float(yaw), float(tilt_rad), qa)

    def _pose_corrected(self, q_plan: np.ndarray, in_control: bool) -> np.ndarray:
        """q_a to command for the planned ``q_plan`` (2,) rad: the pose-corrected IK solution
        (companion.pose_correction.corrected_qa), low-passed and rate-limited, or q_plan."""
        from companion.pose_correction import brush_point_ned, corrected_qa

        st = self._station
        v = self.vehicle
        if st is None or not self.pose_correction or not in_control:
            return q_plan
        pos = v.position()
        att = v.attitude()
        yaw_f = getattr(v, "yaw", None)
        yaw = yaw_f() if callable(yaw_f) else None
        if pos is None or att is None or yaw is None:
            return q_plan
        target_hover, yaw_plan, _tilt, _qa = st
        p_target = brush_point_ned(self.af, q_plan, target_hover, (0.0, 0.0, yaw_plan))
        if not self.correct_position:
            if self.correct_along_track:
                fwd = heading_vector(yaw_plan)
                e = float((np.asarray(pos, float) - target_hover) @ fwd)
                self._along_f += (e - self._along_f) * min(
                    1.0, self.dt / max(self.along_track_tau_s, 1e-9))
                pos = target_hover + self._along_f * fwd
            else:
                pos = target_hover   # attitude only: undo the arm's rotation with the lean
        pc = corrected_qa(self.af, p_target, pos, (att[0], att[1], yaw), q_plan,
                          max_shift_m=self.max_correction_m)
        want = pc.q_a - q_plan if pc.ok else np.zeros(2)
        if float(np.max(np.abs(want))) > self.max_joint_correction:
            want = np.zeros(2)   # near the workspace edge: a small shift asks a big swing
            pc = type(pc)(q_plan, False, pc.shift_m, pc.lateral_m, "joint correction")
        if pc.ok:
            self.corr_ok += 1
        else:
            self.corr_fallback += 1
        # first-order filter against estimate noise, then the servos' (loaded) speed limit
        a = min(1.0, self.dt / max(self.correction_tau_s, 1e-9))
        step = (want - self._dq_corr) * a
        lim = self.correction_rate * self.dt
        self._dq_corr = self._dq_corr + np.clip(step, -lim, lim)
        return q_plan + self._dq_corr

    def set_brush(self, on: bool) -> None:
        self._brush_on = bool(on)

    def set_context(self, phase: str, panel: str, stroke: str, over_panel: bool) -> None:
        self._ctx = (phase, panel, stroke, bool(over_panel))

    def force_static(self, on: bool) -> None:
        self._force_static = bool(on)

    def slider_enabled(self, on: bool) -> None:
        """Stop (False) or re-enable (True, clearing a latched device fault) the slider motor."""
        self._slider_enabled = bool(on)
        if on:
            clear = getattr(self.hw.slider, "clear_fault", None)
            if callable(clear):
                try:
                    clear()
                except Exception:  # a fault that will not clear shows up again at once
                    pass
            self.snap.device_fault = None
        else:
            self._safe_drive(0.0)

    # ---- the loop ----------------------------------------------------------------------------
    async def run(self) -> None:
        """Tick at ``rate_hz`` until cancelled; devices are left safe on every exit."""
        loop = asyncio.get_running_loop()
        t_next = loop.time()
        t_prev: float | None = None
        try:
            while True:
                now = loop.time()
                if self.keep_stats and t_prev is not None:
                    self.stats.periods.append(now - t_prev)
                t_prev = now
                c0 = self._cpu() if self._cpu else 0.0
                self.tick(now)
                if self._cpu and self.keep_stats:
                    self.stats.cpu_s.append(self._cpu() - c0)
                t_next += self.dt
                delay = t_next - loop.time()
                if delay < -self.dt:  # overran by more than a period: drop ticks, keep phase
                    t_next = loop.time()
                    delay = 0.0
                await asyncio.sleep(max(0.0, delay))
        finally:
            self.make_safe()

    def make_safe(self) -> None:
        """Slider motor off, brush off (servos hold their last angle)."""
        self._brush_on = False
        self._safe_drive(0.0)
        try:
            self.hw.brush.set_duty(0.0)
        except Exception:
            pass

    def _safe_drive(self, duty: float) -> None:
        try:
            self.hw.slider.drive(duty)
        except DeviceFault as exc:
            self.snap.device_fault = exc.kind
        except Exception:
            pass

    def _servo_targets(self, now: float, in_control: bool) -> None:
        m = self._motion
        if m is None:
            return
        if not in_control and not m.uncontrolled_ok:
            # the pilot has the vehicle: stop right here, this tick
            if m.kind == "follow":
                self._stopped_tau = self._tau
            self._motion = None
            self._brush_on = False
            if not m.fut.done():
                m.fut.set_exception(ArmStopped("companion lost control"))
            return
        if m.kind == "follow":
            st = m.stroke
            tau = now - m.t0
            t = np.asarray(st.t, dtype=float)
            q = np.asarray(st.q_a, dtype=float)
            tau_c = min(max(tau, float(t[0])), float(t[-1]))
            q_plan = np.array([np.interp(tau_c, t, q[:, 0]), np.interp(tau_c, t, q[:, 1])])
            self.q_cmd = self._pose_corrected(q_plan, in_control)
            # the plan's d_c(t) is the static law (2)+(4) along these very q_a(t)
            self._plan_dc = float(np.interp(tau_c, t, np.asarray(st.d_c, dtype=float)))
            self._tau = tau_c
            if tau >= float(t[-1]) and not m.fut.done():
                self.set_station(None)  # the stroke's end: hold the last commanded angles
                m.fut.set_result(float(t[-1]))
        else:
            # On-During for unfolding and stowing too: the joints move no faster than the
            # counterweight can follow the static law's set-point, and the move is done only
            # when the slider has arrived as well
            step = self.servo_speed * self.dt
            d = m.target - self.q_cmd
            n = float(np.max(np.abs(d)))
            if n > 1e-9:
                frac = min(1.0, step / n)
                q_new = self.q_cmd + d * frac
                d_new = self.static.setpoint(q_new)
                dd = abs(d_new - self._static_of_cmd())
                v_ok = self.slider_follow_speed * self.dt
                if dd > v_ok:
                    q_new = self.q_cmd + (q_new - self.q_cmd) * (v_ok / dd)
                    d_new = self.static.setpoint(q_new)
                self.q_cmd = q_new
                self._static_cache = (q_new.copy(), d_new)
            elif not m.fut.done():
                s = self.snap
                if (not self._slider_enabled or s.device_fault is not None
                        or not math.isfinite(s.d_c) or abs(s.d_c - s.d_sp) <= self.slider_tol):
                    m.fut.set_result(None)

    def _static_of_cmd(self) -> float:
        """Static-law set-point (2)+(4) of the commanded q_a (m), cached while q_a holds."""
        c = self._static_cache
        if c is None or not np.array_equal(c[0], self.q_cmd):
            c = (self.q_cmd.copy(), self.static.setpoint(self.q_cmd))
            self._static_cache = c
        return c[1]

    def _static_contact_of_cmd(self, panel: str, load: tuple[float, float]) -> float:
        """Static law with the contact-moment reference (2c) at the commanded q_a (m), cached
        while q_a holds."""
        c = self._contact_cache
        if c is None or c[1] != panel or not np.array_equal(c[0], self.q_cmd):
            d = self.static.setpoint_contact(self.q_cmd, load[0], load[1])
            c = (self.q_cmd.copy(), panel, d, self.static.last_contact_shift)
            self._contact_cache = c
        return c[2]

    def _pitch(self) -> tuple[float | None, float | None, float]:
        if self.pitch_source == "imu" and self.hw.imu is not None:
            s = self.hw.imu.read()
            if s is not None:
                return s.roll, s.pitch, s.pitch_rate
        att = self.vehicle.attitude()
        if att is not None:
            return att
        if self.hw.imu is not None:
            s = self.hw.imu.read()
            if s is not None:
                return s.roll, s.pitch, s.pitch_rate
        return None, None, 0.0

    def tick(self, now: float) -> None:
        """One control period (see the module docstring)."""
        v = self.vehicle
        in_control = bool(v.in_control and v.link_ok)
        self._plan_dc = None
        self._servo_targets(now, in_control)
        q = self.q_cmd
        for servo, qi in zip(self.hw.servos, q):
            try:
                servo.set_angle(float(qi))
            except DeviceFault:
                pass
        roll, pitch, rate = self._pitch()
        # the autopilot's own attitude target (NAV_CONTROLLER_OUTPUT / ATTITUDE_TARGET), None
        # without a fresh one
        tgt_f = getattr(v, "attitude_target", None)
        tgt = tgt_f() if callable(tgt_f) else None
        phase, panel, stroke, over = self._ctx
        # law selection: dynamic only while hovering over a panel and not held static
        if self.law_name == "off":
            law, name = self.off, "off"
        elif (self.law_name == "dynamic" and over and not self._force_static
              and pitch is not None and in_control):
            law, name = self.dynamic, "dynamic"
        else:
            law, name = self.static, "static"
        if name == "dynamic" and self._prev_law != "dynamic":
            self.dynamic.reset()
            self._d_dyn = None
        self._prev_law = name
        load = self.contact_loads.get(panel) if phase in _CONTACT_PHASES else None
        cog_ref = 0.0
        if name == "static" and load is not None and not self._force_static:
            d_sp = self._static_contact_of_cmd(panel, load)
            cog_ref = self._contact_cache[3] if self._contact_cache is not None else 0.0
        elif name == "static":
            d_sp = self._plan_dc if self._plan_dc is not None else self._static_of_cmd()
        elif name == "off":
            d_sp = law.setpoint(q, pitch or 0.0, rate or 0.0, now)
        else:
            # multi-rate: the set-point law at <= law_rate_hz, the PID at the loop rate (the
            # counterweight moves 13 mm/s at most: a 50 Hz set-point is far inside its band)
            self._law_count += 1
            if self._law_count >= self._law_every or self._d_dyn is None:
                self._law_count = 0
                # in flight the attitude loop is closed and leans the vehicle on purpose (to
                # hold station against the brush): (25) is fed the part of the pitch the
                # autopilot did not ask for, pitch − target, the witness of an unbalanced
                # moment; on the hook bench (no target) that is the pitch itself
                p_in = (pitch or 0.0) - (float(tgt[1]) if tgt is not None else 0.0)
                self._d_dyn = law.setpoint(q, p_in, rate or 0.0, now)
            d_sp = self._d_dyn
        # slider PID on the encoder
        duty = 0.0
        snap = self.snap
        try:
            st = self.hw.slider.status()
            d_c = st.position_m
            at_start, at_end = st.at_start, st.at_end
            if self._slider_enabled and snap.device_fault is None:
                duty = self.pid.update(d_sp, d_c, at_start=at_start, at_end=at_end)
            self.hw.slider.drive(duty)
        except DeviceFault as exc:
            snap.device_fault = exc.kind
            self._safe_drive(0.0)
            d_c, at_start, at_end, duty = snap.d_c, snap.at_start, snap.at_end, 0.0
        brush = 1.0 if (self._brush_on and in_control) else 0.0
        try:
            self.hw.brush.set_duty(brush)
        except DeviceFault:
            pass
        # against the autopilot's own attitude target; unknown (NaN) without a fresh one:
        # absolute pitch holds the lean the autopilot commands to keep station, no error of ours
        pitch_err = (float(pitch) - float(tgt[1]) if pitch is not None and tgt is not None
                     else math.nan)
        snap.t, snap.q_cmd, snap.d_sp, snap.d_c, snap.duty = now, (q[0], q[1]), d_sp, d_c, duty
        snap.pitch, snap.roll, snap.pitch_rate, snap.pitch_err = pitch, roll, rate or 0.0, \
            pitch_err
        snap.at_start, snap.at_end = at_start, at_end
        snap.mode = self._motion.kind if self._motion is not None else "hold"
        snap.law, snap.phase, snap.panel, snap.stroke, snap.over_panel = name, phase, panel, \
            stroke, over
        snap.brush = brush
        snap.cog_ref = cog_ref
        snap.ticks += 1
        if self.log is not None:
            pos = v.position()
            tgt = v.target()
            bat = v.battery() or (math.nan, math.nan)
            pos_err = (float(np.linalg.norm(pos - tgt)) if pos is not None and tgt is not None
                       else math.nan)
            n, e, dd = (pos if pos is not None else (math.nan,) * 3)
            self.log.write({
                "t": now, "phase": phase, "panel": panel, "stroke": stroke, "q1": float(q[0]),
                "q2": float(q[1]), "d_c_sp": float(d_sp), "d_c": float(d_c), "duty": duty,
                "pitch": math.nan if pitch is None else float(pitch),
                "roll": math.nan if roll is None else float(roll),
                "pitch_rate": float(rate or 0.0), "pitch_err": pitch_err,
                "brush": brush, "n": float(n), "e": float(e), "d": float(dd),
                "pos_err": pos_err, "battery_v": float(bat[0]), "battery_a": float(bat[1]),
                "motor_imbalance": float(v.motor_imbalance()), "law": name,
                "ctl": int(in_control)})
