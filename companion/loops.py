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
2. the slider set-point from the law it was given (``--law``, one of the registry's in
   companion/laws.py): the loop fills a :class:`~companion.contracts.LawInputs` (commanded q_a,
   pitch from the autopilot's ATTITUDE or the IMU, the autopilot's attitude target, the plan's
   d_c(t), the panel's nominal brush load while the brush is on it, the executor's context) and
   calls ``law.setpoint(inputs)``; it never asks which law it runs;
3. the slider PID (section V) on the encoder position, with the limit switches;
4. one CSV row of the control signals and a :class:`Snapshot` for the supervisor and telemetry.

The CoG shift (eq 1) is evaluated by the supervisor task at its rate and for the log in one
vectorised call after the flight, which keeps a tick well under a millisecond (bench/loop.py).

The pilot is in charge: when the vehicle leaves GUIDED/OFFBOARD (or the link drops) the loop
freezes a stroke or an unfold on the very next tick and switches the brush off; only a stow is
still carried out. A device fault (``DeviceFault``) stops the slider and is reported in the
snapshot. Cancelling the task leaves the devices safe: slider and brush off, servos holding.

The loop reads the vehicle through :class:`companion.contracts.VehicleState` and is commanded by
the executor through :class:`companion.contracts.ArmPort`, by the supervisor task through
:class:`companion.contracts.SafetyPort` (both implemented here).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.contracts import (
    CONTACT_PHASES,
    ArmContext,
    ArmStopped,
    ContactLoad,
    DeviceFaultKind,
    LawInputs,
    SliderLaw,
    Station,
    VehicleState,
)
from companion.control import SliderPID, StaticLaw
from companion.press import PressLoop
from companion.summary import ControlLog
from hardware.interfaces import DeviceFault, HardwareSet
from mission.airframe import Airframe
from mission.frames import heading_vector
from mission.kinematics import servo_to_link
from mission.plan_io import Stroke

__all__ = ["ArmController", "ArmStopped", "Snapshot", "TickStats", "stow_pose"]


def stow_pose(af: Airframe) -> np.ndarray:
    """The stowed arm: the paper's initial configuration q_a = (105°, 115°) servo angles
    (section VI), i.e. link angles (75°, 65°) rad, brush 45 cm forward and 5 cm above the base."""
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
    cog_ref: float = 0.0      # CoG offset the law means (m): c_x* of (2c) while brushing, else 0
    at_start: bool = False
    at_end: bool = False
    device_fault: DeviceFaultKind | None = None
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


@dataclass
class _Release:
    """A planned lift-off under way (:meth:`ArmController.release_contact`): started at ``t0``
    (loop time, s), ``duration`` T (s), releasing ``load`` (F_n) at F_n / T per second; the
    brush held at ``hold_n`` (F_h) before it is lifted."""

    t0: float
    duration: float
    load: ContactLoad
    hold_n: float
    force: float = math.nan     # the law's force now (N)
    t: float = math.nan
    last_measured: float = math.nan
    #: the law's force is down to half the brush's: the brush may leave (it then falls to 0)
    ready: bool = False

    def step(self, now: float, measured: float | None) -> float:
        """The law's force (N) at loop time ``now`` given the holder's ``measured`` force."""
        f_n, T = self.load.force_n, self.duration
        if not math.isfinite(self.force):
            self.force, self.t = f_n, now
        dt, self.t = max(0.0, now - self.t), now
        if T <= 0:
            self.ready = True
            return 0.0
        plan = f_n * max(0.0, 1.0 - (now - self.t0) / T)
        if measured is not None:
            self.last_measured = measured
        # the brush's force: measured, else the plan's (held at F_h)
        real = (self.last_measured if math.isfinite(self.last_measured)
                else max(plan, self.hold_n))
        if self.ready:
            want = 0.0
        elif plan > self.hold_n:
            want = real
        else:
            want = 0.5 * real
        rate = f_n / T * dt
        self.force = max(0.0, self.force + min(max(want - self.force, -rate), rate))
        if not self.ready and plan <= self.hold_n and self.force <= 0.5 * real + 1e-9:
            self.ready = True
        return self.force


#: a motion's completion: a stroke's duration (s) when followed to its end, None for a move
_Done = asyncio.Future[float | None]


class _Motion:
    def __init__(self, kind: str, fut: _Done, *, target: np.ndarray | None = None,
                 stroke: Stroke | None = None, t0: float = 0.0, uncontrolled_ok: bool = False):
        self.kind = kind
        self.fut = fut
        self.target = target
        self.stroke = stroke
        self.t0 = t0
        self.uncontrolled_ok = uncontrolled_ok


class ArmController:
    """The control loop task and the arm commands the executor awaits (see module docstring).

    ``vehicle``: what the loop reads of the autopilot; ``law``: the slider law it runs (built
    from the registry, companion/laws.py); ``log``: the control.csv writer or None. The slider
    PID runs at ``rate_hz``.
    """

    def __init__(self, af: Airframe, hw: HardwareSet, vehicle: VehicleState, *,
                 law: SliderLaw, rate_hz: float = 50.0, log: ControlLog | None = None,
                 pitch_source: str = "attitude", cpu_clock: Callable[[], float] | None = None):
        self.af = af
        self.hw = hw
        self.vehicle = vehicle
        self.law = law
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.log = log
        self.pitch_source = pitch_source
        # the On-During joint rate limit: the joints move no faster than the counterweight can
        # follow the static law's set-point (whatever law runs the slider)
        self.static = StaticLaw(af)
        self.pid = SliderPID.for_airframe(af, rate_hz=self.rate_hz)
        self.snap = Snapshot(law=law.name)
        self.q_cmd = stow_pose(af)
        self.q_stow = stow_pose(af)
        self.servo_speed = math.radians(af.servo.max_speed_deg_s) * 0.5  # gentle, loaded
        # the static set-point may move at 80 % of the slider's no-load speed (section II-F)
        self.slider_follow_speed = 0.8 * af.slider.max_speed_m_s
        self.slider_tol = 0.004  # m: "arrived" for a move (a few PID tolerance bands)
        # m: an unfold / stow waits while the slider is further than this from its set-point
        # (1 cm of counterweight shifts the composite moment by m_c e / m_T = 0.5 % of L_x* on
        # the f550)
        self.follow_lag_m = 0.01
        self._motion: _Motion | None = None
        self._tau = 0.0
        self._stopped_tau = 0.0
        self._plan_dc: float | None = None
        self._stroke_left: float | None = None
        self._static_cache: tuple[np.ndarray, float] | None = None
        self._brush_on = False
        self._force_static = False
        self._slider_enabled = True
        self._ctx = ArmContext()
        #: nominal brush load per panel id: given to the law while the brush is on that panel
        #: (CONTACT_PHASES: from the first stroke's settle to the retract), for the
        #: contact-moment reference (2c) (mission.compensation); empty = none
        self.contact_loads: dict[str, ContactLoad] = {}
        #: a planned lift-off under way (:meth:`release_contact`)
        self._release: _Release | None = None
        #: closed-loop brush placement (companion/pose_correction.py) against the station the
        #: executor holds over a stroke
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
        self._station: Station | None = None
        #: press control on the holder's compression on scanned panels (companion/press.py)
        self.press: PressLoop | None = None
        self._dq_corr = np.zeros(2)
        self.corr_ok = 0
        self.corr_fallback = 0
        self._cpu = cpu_clock
        self.stats = TickStats(self.dt, [], [])
        self.keep_stats = False
        for s in hw.servos:
            s.set_speed_limit(self.servo_speed)

    # ---- commands from the executor ----------------------------------------------------------
    def _new_motion(self, kind: str, *, target: np.ndarray | None = None,
                    stroke: Stroke | None = None, t0: float = 0.0,
                    uncontrolled_ok: bool = False) -> _Done:
        loop = asyncio.get_running_loop()
        if self._motion is not None and not self._motion.fut.done():
            self._motion.fut.cancel()
        fut: _Done = loop.create_future()
        self._motion = _Motion(kind, fut, target=target, stroke=stroke, t0=t0,
                               uncontrolled_ok=uncontrolled_ok)
        return fut

    async def _await_motion(self, fut: _Done, timeout: float | None) -> float | None:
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

    async def follow(self, stroke: Stroke, offset_s: float = 0.0) -> float:
        """Follow the stroke's q_a(t) from ``offset_s`` (s) to its end; returns its duration."""
        loop = asyncio.get_running_loop()
        self.law.reset()
        fut = self._new_motion("follow", stroke=stroke, t0=loop.time() - float(offset_s))
        return float(await self._await_motion(fut, None) or 0.0)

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

    def set_station(self, station: Station | None) -> None:
        """The station the vehicle holds over a stroke, or None. While set and a stroke is
        followed, the servos are corrected for the measured attitude (``correct_position``: and
        position) error, so that the brush stays on the point it would have with the vehicle
        level on its set-point (pose_correction.py)."""
        self._along_f = 0.0
        self._station = station
        if station is None:
            self._dq_corr = np.zeros(2)
            if self.press is not None:
                self.press.end_stroke()

    def _pose_corrected(self, q_plan: np.ndarray, in_control: bool,
                        measure: bool = True) -> np.ndarray:
        """q_a to command for the planned ``q_plan`` (2,) rad: the pose-corrected IK solution
        (companion.pose_correction.corrected_qa), low-passed and rate-limited, or q_plan.
        ``measure``: the press loop counts this tick in the stroke's holder figures."""
        from companion.pose_correction import brush_point_ned, corrected_qa, panel_inward_normal

        st = self._station
        v = self.vehicle
        if st is None or not self.pose_correction or not in_control:
            return q_plan
        pos = v.position()
        att = v.attitude()
        if pos is None or att is None:
            return q_plan
        target_hover, yaw_plan = st.target_ned, st.yaw
        p_target = brush_point_ned(self.af, q_plan, target_hover, (0.0, 0.0, yaw_plan))
        if self.press is not None:   # the holder at mid travel: the brush point on the normal
            p_target = p_target + panel_inward_normal(yaw_plan, st.tilt_rad) * self.press.step(
                self.snap.t, self._ctx.panel, self._ctx.stroke, self.dt, measure=measure)
        if not self.correct_position:
            if self.correct_along_track:
                fwd = heading_vector(yaw_plan)
                e = float((np.asarray(pos, float) - target_hover) @ fwd)
                self._along_f += (e - self._along_f) * min(
                    1.0, self.dt / max(self.along_track_tau_s, 1e-9))
                pos = target_hover + self._along_f * fwd
            else:
                pos = target_hover   # attitude only: undo the arm's rotation with the lean
        pc = corrected_qa(self.af, p_target, pos, (att.roll, att.pitch, att.yaw), q_plan,
                          max_shift_m=self.max_correction_m)
        want = pc.q_a - q_plan if pc.ok else np.zeros(2)
        big = float(np.max(np.abs(want)))
        if big > self.max_joint_correction:
            # near the workspace edge a small shift asks a big swing: scaled back to the bound.
            # Dropped (as until issue 17), the arm swung by the whole bound at once when it
            # came back and the correction had no effect meanwhile (the holder left mid travel
            # over 30-90 % of a scanned panel's strokes; the reference flight hit it too)
            want = want * (self.max_joint_correction / big)
            pc = type(pc)(q_plan + want, False, pc.shift_m, pc.lateral_m, "joint correction")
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

    def slider_fault(self) -> DeviceFaultKind | None:
        """The device fault the slider has latched (reported in the snapshot), None."""
        return self.snap.device_fault

    def set_brush(self, on: bool) -> None:
        self._brush_on = bool(on)

    def set_context(self, ctx: ArmContext) -> None:
        if ctx.phase in CONTACT_PHASES:
            self._release = None    # on a panel again: its own load
        self._ctx = ctx

    def release_contact(self, hold_force_n: float) -> float:
        """A planned lift-off starts (companion/liftoff.py, its module docstring): the contact
        load the law is given (the panel's nominal F_n, for the contact-moment reference (2c))
        falls to none, whatever the phase, at the rate F_n / T the counterweight can follow:
        T, returned (s; 0: no load on the current panel or a law without the contact-moment
        feed-forward, ``SliderLaw.contact_feed_forward``: nothing to release), is the set-point's
        change at the commanded q_a over ``slider_follow_speed``. Along the way the
        law's force follows the holder's measured force (the planned one without a sensor) down
        to ``hold_force_n`` (N, where the executor holds the brush) and, once the plan's force
        F_n (1 − τ/T) is below that, to half of it (:meth:`lift_ready`: the brush is lifted
        then), and on to none (:meth:`_contact`)."""
        load = self.contact_loads.get(self._ctx.panel)
        if load is None or not load.force_n > 0 or not self.law.contact_feed_forward:
            self._release = None   # nothing the counterweight was moved for
            return 0.0
        q = self.q_cmd
        step = abs(self.static.setpoint_contact(q, load.force_n, load.tilt_rad)
                   - self.static.setpoint(q))
        duration = step / self.slider_follow_speed
        self._release = _Release(asyncio.get_running_loop().time(), duration, load,
                                 min(max(float(hold_force_n), 0.0), load.force_n))
        return duration

    def lift_ready(self) -> bool:
        """The lift-off under way has the law's force down to half the brush's (its module
        docstring): the brush may leave the panel now. True with none under way."""
        return self._release is None or self._release.ready

    def _contact(self, now: float) -> ContactLoad | None:
        """The contact load the law gets this tick: the panel's nominal one in the contact
        phases, the falling one of a lift-off under way (:meth:`release_contact`), else none."""
        rel = self._release
        if rel is None:
            return (self.contact_loads.get(self._ctx.panel) if self._ctx.phase in CONTACT_PHASES
                    else None)
        f = rel.step(now, self._holder_force())
        if f <= 0.0:
            self._release = None
            return None
        return ContactLoad(f, rel.load.tilt_rad)

    def _holder_force(self) -> float | None:
        """The contact force the holder's travel sensor reads (N), None without a sensor, a
        valid reading or any compression (off the holder's spring the force is unknown)."""
        h = self.hw.holder
        if h is None:
            return None
        try:
            s = h.read()
        except Exception:   # a sensor fault: the plan's force instead
            return None
        return s.force_n if s.valid and s.compression_m > 0 and math.isfinite(s.force_n) \
            else None

    def force_static(self, on: bool) -> None:
        self._force_static = bool(on)

    def slider_enabled(self, on: bool) -> None:
        """Stop (False) or re-enable (True, clearing a latched device fault) the slider motor."""
        self._slider_enabled = bool(on)
        if on:
            try:
                self.hw.slider.clear_fault()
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
            st = self._station
            if (st is not None and in_control and self.press is not None
                    and self.press.controls(self._ctx.panel)):
                # settling on a press-controlled stroke's start: the holder to mid travel
                # before the stroke (started off the surface, it was out of contact 0.5-2 s)
                self.q_cmd = self._pose_corrected(np.asarray(st.q_anchor, float), in_control,
                                                  measure=False)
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
            self._stroke_left = float(t[-1]) - tau_c
            self._tau = tau_c
            if tau >= float(t[-1]) and not m.fut.done():
                self.set_station(None)  # the stroke's end: hold the last commanded angles
                m.fut.set_result(float(t[-1]))
        else:
            # On-During for unfolding and stowing too: the joints move no faster than the
            # counterweight can follow the static law's set-point, wait while it is more than
            # follow_lag_m behind (stowing after a panel starts with it at the contact-moment
            # set-point (2c), ~7 cm off: the arm's moment would otherwise outrun it all the
            # way in), and the move is done only when the slider has arrived as well
            step = self.servo_speed * self.dt
            d = m.target - self.q_cmd
            n = float(np.max(np.abs(d)))
            if n > 1e-9 and self._slider_behind():
                pass
            elif n > 1e-9:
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

    def _slider_behind(self) -> bool:
        """The counterweight (a working one) is more than ``follow_lag_m`` from its set-point."""
        s = self.snap
        return (self._slider_enabled and s.device_fault is None and math.isfinite(s.d_c)
                and abs(s.d_c - s.d_sp) > self.follow_lag_m)

    def _static_of_cmd(self) -> float:
        """Static-law set-point (2)+(4) of the commanded q_a (m), cached while q_a holds."""
        c = self._static_cache
        if c is None or not np.array_equal(c[0], self.q_cmd):
            c = (self.q_cmd.copy(), self.static.setpoint(self.q_cmd))
            self._static_cache = c
        return c[1]

    def _pitch(self) -> tuple[float | None, float | None, float]:
        """(roll, pitch, pitch rate) of the selected source, the other one as the fallback."""
        imu = self.hw.imu
        if self.pitch_source == "imu" and imu is not None:
            s = imu.read()
            if s is not None:
                return s.roll, s.pitch, s.pitch_rate
        att = self.vehicle.attitude()
        if att is not None:
            return att.roll, att.pitch, att.pitch_rate
        if imu is not None:
            s = imu.read()
            if s is not None:
                return s.roll, s.pitch, s.pitch_rate
        return None, None, 0.0

    def tick(self, now: float) -> None:
        """One control period (see the module docstring)."""
        v = self.vehicle
        in_control = bool(v.in_control and v.link_ok)
        self._plan_dc = self._stroke_left = None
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
        tgt = v.attitude_target()
        ctx = self._ctx
        phase = "" if ctx.phase is None else ctx.phase.value
        eta = float(v.motor_eta())
        out = self.law.setpoint(LawInputs(
            t=now, q_a=q, pitch=pitch, pitch_rate=rate or 0.0,
            pitch_target=None if tgt is None else tgt.pitch, plan_d_c=self._plan_dc,
            contact=self._contact(now),
            over_panel=ctx.over_panel, held=self._force_static, in_control=in_control,
            eta=eta if math.isfinite(eta) else None, stroke_dir=ctx.stroke_dir,
            stroke_left_s=self._stroke_left))
        d_sp, name, cog_ref = out.d_c_m, out.law, out.cog_ref_m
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
        pitch_err = (float(pitch) - tgt.pitch if pitch is not None and tgt is not None
                     else math.nan)
        snap.t, snap.q_cmd, snap.d_sp, snap.d_c, snap.duty = now, (q[0], q[1]), d_sp, d_c, duty
        snap.pitch, snap.roll, snap.pitch_rate, snap.pitch_err = pitch, roll, rate or 0.0, \
            pitch_err
        snap.at_start, snap.at_end = at_start, at_end
        snap.mode = self._motion.kind if self._motion is not None else "hold"
        snap.law, snap.phase, snap.panel, snap.stroke, snap.over_panel = name, phase, \
            ctx.panel, ctx.stroke, ctx.over_panel
        snap.brush = brush
        snap.cog_ref = cog_ref
        snap.ticks += 1
        if self.log is not None:
            pos = v.position()
            sp = v.setpoint()
            bat = v.battery()
            pos_err = (float(np.linalg.norm(pos - sp.ned)) if pos is not None and sp is not None
                       else math.nan)
            n, e, dd = (pos if pos is not None else (math.nan,) * 3)
            self.log.write({
                "t": now, "phase": phase, "panel": ctx.panel, "stroke": ctx.stroke,
                "q1": float(q[0]),
                "q2": float(q[1]), "d_c_sp": float(d_sp), "d_c": float(d_c), "duty": duty,
                "pitch": math.nan if pitch is None else float(pitch),
                "roll": math.nan if roll is None else float(roll),
                "pitch_rate": float(rate or 0.0), "pitch_err": pitch_err,
                "brush": brush, "n": float(n), "e": float(e), "d": float(dd),
                "pos_err": pos_err,
                "battery_v": math.nan if bat is None else bat.voltage_v,
                "battery_a": math.nan if bat is None else bat.current_a,
                "motor_imbalance": float(v.motor_imbalance()), "eta": eta, "law": name,
                "ctl": int(in_control)})
