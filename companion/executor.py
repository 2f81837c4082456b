"""The mission executor: one state machine per mission, from waiting for the vehicle to landing.

Phases (``Phase``)::

    WAIT_VEHICLE -> [TAKEOFF] -> for each panel, for each segment:
        TRANSIT (hover xy at transit altitude) -> APPROACH (above the hover point, arm unfolded
        to the first stroke's start, position accuracy checked: the supervisor refuses to clean
        on coarse GPS) -> SETTLE (down to the stroke's hover point) -> CLEAN (brush on, servos
        follow q_a(t), slider follows d_c(t): On-During) -> [REPOSITION -> CLEAN]... ->
        RETRACT (up, arm stowed)
    -> RETURN (RTL or LAND) -> DONE

Interruptions come from the supervisor as :class:`companion.supervisor.Reaction` s on a queue and
are handled where the executor waits (``_guard``): the pilot taking over or the link dropping
(PAUSED: the control loop has already frozen the arm within one tick; the executor stows it and
waits for control to come back and the operator, or ``auto_resume``, to allow), low battery
(finish the stroke, stow, RTL), tilt or CoG out of bounds (HOLD: arm stopped, slider to the
static-law position, resume the stroke where it stopped once clear, abort the panel after
``hold_timeout_s``), slider faults (abort the panel, continue or land), position errors (back off
upwards, retry once, else skip the panel).

Every finished stroke is journalled (:mod:`companion.journal`) before the next one starts, so a
restarted service resumes with the first stroke not done.

Positions are NED in metres in the *autopilot's* local frame (the vehicle adapter maps the
mission's frame into it); yaw in rad from north. The executor knows the vehicle and the arm only
through their typed ports, :class:`companion.contracts.VehicleView` and
:class:`companion.contracts.ArmPort`, and the plan through :mod:`mission.plan_io`'s types.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, TypeVar

import numpy as np

from companion.contracts import (
    BACK_OFF_PHASES,
    ArmContext,
    ArmPort,
    ArmStopped,
    HoverSetpoint,
    Phase,
    Station,
    VehicleView,
)
from companion.gcs import OperatorCommand, Request
from companion.hover_trim import HOVER_TRIM_GAIN_1_S, HOVER_TRIM_HOLD_S, HoverTrim
from companion.journal import Journal, StrokeKey, route_panels
from companion.liftoff import lift_off
from companion.pose_correction import brush_point_ned, cross_track_error, panel_inward_normal
from companion.supervisor import Action, Fault, Reaction, Severity
from mission.kinematics import stroke_direction
from mission.plan_io import PanelPlan, Plan, Segment, Stroke

if TYPE_CHECKING:
    from companion.align import PanelAligner

__all__ = [
    "HOVER_TRIM_GAIN_1_S",
    "HOVER_TRIM_HOLD_S",
    "EventSink",
    "ExecutorConfig",
    "MissionExecutor",
    "MissionResult",
    "PanelAborted",
    "Phase",
    "Status",
]

T = TypeVar("T")


class EventSink(Protocol):
    """Where the executor's events go (``companion.summary.EventLog.write``)."""

    def __call__(self, t: float, kind: str, /, **fields: object) -> None: ...


@dataclass
class ExecutorConfig:
    """Executor settings. Distances m, times s."""

    takeoff_alt_m: float | None = None
    auto_resume: bool = False
    end_action: str = "rtl"               # rtl | land
    # after a slider fault aborted a panel and the fault stays: rtl | land; continue = go on
    # with the next panel whatever (companion.executor.MissionExecutor._device_fault_stays)
    on_device_fault: str = "rtl"
    approach_clearance_m: float = 0.6     # hover this far above the hover point first
    back_off_m: float = 1.5               # climb this far above the hover point on BACK_OFF
    position_tolerance_m: float = 0.04    # settled within this of the target ...
    speed_tolerance_m_s: float = 0.1      # ... and this slow ...
    settle_s: float = 0.5                 # ... for this long
    transit_tolerance_m: float = 0.3
    goto_timeout_s: float = 90.0
    settle_timeout_s: float = 25.0
    arm_timeout_s: float = 60.0           # a full slider traverse at 80 % speed takes ~35 s
    ready_timeout_s: float = 120.0
    hold_timeout_s: float = 10.0
    # a stroke held (tilt / CoG bound) this many times aborts its panel: a bound that trips
    # again as soon as the stroke goes on is a machine fault (a slider not following), not a
    # gust, and would otherwise cycle hold / resume for ever
    max_holds_per_stroke: int = 3
    back_off_wait_s: float = 8.0          # wait this long for a position fault to clear
    retries: int = 1                      # re-tries of a panel after a back-off
    max_position_accuracy_m: float = 0.10
    poll_s: float = 0.1
    reposition_lift_m: float = 0.04       # lift the brush off the panel between strokes
    # across the stroke (the body's y axis) the planar arm cannot correct the hover error: a
    # stroke starts only once the vehicle holds its line within this (half the planner's
    # 30 mm minimum overlap: no stripe between neighbouring strokes)
    cross_track_tolerance_m: float = 0.015
    # the hover set-point trim against an autopilot's steady offset (companion/hover_trim.py):
    # integral gain (1/s; 0 = off), bound (m), and how long the vehicle must hold still near
    # but not on the set-point before the trim integrates (s; `fly --hover-trim` auto: 5 s,
    # on: 1 s); kept for the panel's strokes
    hover_trim_gain_1_s: float = 0.0
    max_hover_trim_m: float = 0.05
    hover_trim_hold_s: float = 1.0
    # per panel id: how far to fly the hover point into the panel along its normal while
    # brushing (m), so the brush presses with its holder at mid travel (the plan puts the
    # brush point exactly on the surface). Along the normal, not straight down: a vertical
    # offset would also move the contact point down the slope by press·sin(tilt).
    press_m: dict[str, float] = field(default_factory=dict)


@dataclass
class Status:
    """Live progress, read by the CLI display and the telemetry task."""

    phase: Phase = Phase.WAIT_VEHICLE
    panel: str = ""
    panel_index: int = 0
    panels_total: int = 0
    stroke: str = ""
    strokes_done: int = 0
    strokes_total: int = 0
    message: str = ""


@dataclass
class MissionResult:
    """Per panel id {"status": cleaned | partial | aborted | skipped, "reason": ...}; whether
    the mission completed and how it ended (rtl, land, none)."""

    panel_status: dict[str, dict[str, str]] = field(default_factory=dict)
    completed: bool = False
    ended_by: str = ""


class PanelAborted(Exception):
    """The current panel cannot go on (reason in args[0]); ``status`` is aborted or skipped."""

    def __init__(self, reason: str, status: str = "aborted", retry: bool = False,
                 free: bool = False):
        super().__init__(reason)
        self.reason = reason
        self.status = status
        self.retry = retry
        self.free = free  # a restart after a pause: does not use up a retry


class _EndMission(Exception):
    def __init__(self, how: str, reason: str, retract: bool = False):
        super().__init__(reason)
        self.how = how
        self.reason = reason
        self.retract = retract   # climb clear of the panel first


class MissionExecutor:
    """Runs one plan on one vehicle with one arm. See the module docstring."""

    def __init__(self, plan: Plan, vehicle: VehicleView, arm: ArmPort, journal: Journal,
                 reactions: asyncio.Queue[Reaction], cfg: ExecutorConfig, *,
                 notify: Callable[[str, Severity], None] | None = None,
                 event: EventSink | None = None,
                 resume_event: asyncio.Event | None = None,
                 supervisor_active: Callable[[Fault], bool] | None = None,
                 report: Callable[[Fault, str], None] | None = None,
                 operator: asyncio.Queue[OperatorCommand] | None = None,
                 align: PanelAligner | None = None):
        self.plan = plan
        self.align = align   # the scan step of roughly known panels (companion/align.py)
        self.v = vehicle
        self.arm = arm
        self.journal = journal
        self.reactions = reactions
        self.cfg = cfg
        self._notify = notify or _no_notice
        self._event: EventSink = event or _no_event
        self.resume_event = resume_event or asyncio.Event()
        self._sup_active = supervisor_active or (lambda f: False)
        self._report = report or (lambda fault, detail: None)
        self.status = Status()
        self.result = MissionResult()
        self._low_battery = False
        #: the strokes brushed (journalled) by this executor, in order
        self.strokes_run: list[StrokeKey] = []
        self._st_target: np.ndarray | None = None
        self._trim = HoverTrim(cfg.hover_trim_gain_1_s, cfg.max_hover_trim_m,
                               cfg.speed_tolerance_m_s, cfg.hover_trim_hold_s)
        # the operator's requests (companion.gcs, the service's signal handler)
        self.operator: asyncio.Queue[OperatorCommand] = operator or asyncio.Queue()
        self.operator_paused = False    # a pause only the operator's resume ends
        self._skip_on_resume = False

    # ---- helpers -----------------------------------------------------------------------------
    def _now(self) -> float:
        return asyncio.get_running_loop().time()

    def _phase(self, phase: Phase, msg: str = "", sev: Severity = Severity.INFO) -> None:
        self.status.phase = phase
        self.status.message = msg
        self._event(self._now(), "phase", phase=phase.value, panel=self.status.panel,
                    stroke=self.status.stroke, message=msg)
        if msg:
            self._notify(msg, sev)

    def _ctx(self, phase: Phase, over_panel: bool, stroke: Stroke | None = None) -> None:
        sdir = 0 if stroke is None else stroke_direction(self.arm.af, stroke.q_a[0],
                                                         stroke.q_a[-1])
        s = self.status
        self.arm.set_context(ArmContext(phase, s.panel, s.stroke, over_panel, sdir))

    async def _guard(self, aw: Awaitable[T], *, in_stroke: bool = False) -> T:
        """Await ``aw`` while handling supervisor reactions; returns its result.

        Reactions that interrupt (pause, hold, abort, back off) cancel ``aw`` and are handled
        here; a handler either resumes by raising :class:`_Retry` to the caller's loop or
        raises :class:`PanelAborted` / :class:`_EndMission`.
        """
        task = asyncio.ensure_future(aw)
        try:
            while True:
                getter = asyncio.ensure_future(self.reactions.get())
                op = asyncio.ensure_future(self.operator.get())
                done, _ = await asyncio.wait({task, getter, op},
                                             return_when=asyncio.FIRST_COMPLETED)
                if op in done:
                    if getter in done:   # both at once: the reaction waits for the next turn
                        self.reactions.put_nowait(getter.result())
                    else:
                        getter.cancel()
                    self._on_operator(op.result(), task)
                elif getter in done:
                    op.cancel()
                    r = getter.result()
                    await self._react(r, task, in_stroke)
                else:
                    getter.cancel()
                    op.cancel()
                if task.done():
                    exc = None if task.cancelled() else task.exception()
                    if isinstance(exc, ArmStopped):
                        # the control loop stopped the arm (pilot/link): the supervisor's
                        # reaction follows within its period; treat it as a pause meanwhile
                        try:
                            r = await asyncio.wait_for(self.reactions.get(), 2.0)
                        except TimeoutError:
                            r = Reaction(self._now(), Fault.PILOT_TAKEOVER, Action.STOW_WAIT,
                                         Severity.WARNING, "control lost: stow_wait")
                        await self._react(r, task, in_stroke)
                        continue
                    return task.result()
        finally:
            if not task.done():
                task.cancel()
                try:
                    await task
                except (asyncio.CancelledError, Exception):
                    pass

    async def _react(self, r: Reaction, task: asyncio.Future[T], in_stroke: bool) -> None:
        self._event(r.t, "reaction", fault=r.fault.value, action=r.action.value,
                    severity=int(r.severity), message=r.message, cleared=r.cleared)
        if r.cleared:
            return
        if r.action is Action.FINISH_STROKE_RTL:
            self._low_battery = True      # acted on at the next stroke boundary
            return
        if r.action is Action.STOW_WAIT:
            self.arm.freeze()
            task.cancel()
            raise _Interrupted(r)
        if r.action is Action.HOLD_STATIC:
            if in_stroke:
                task.cancel()
                raise _Interrupted(r)
            return  # not moving the arm: nothing to stop; the control loop holds static anyway
        if r.action is Action.ABORT_PANEL:
            self.arm.slider_enabled(False)
            self.arm.freeze()
            task.cancel()
            raise _Interrupted(r)
        if r.action is Action.BACK_OFF:
            if self.status.phase in BACK_OFF_PHASES:
                self.arm.freeze()
                task.cancel()
                raise _Interrupted(r)

    def _on_operator(self, cmd: OperatorCommand, task: asyncio.Future[T]) -> None:
        """An operator request during a guarded step (companion.gcs documents them)."""
        self._event(cmd.t, "operator", request=cmd.request.value, sender=list(cmd.sender),
                    phase=self.status.phase)
        if cmd.request is Request.PAUSE:
            self.operator_paused = True
            self.arm.freeze()
            task.cancel()
            raise _Interrupted(Reaction(cmd.t, Fault.OPERATOR, Action.STOW_WAIT,
                                        Severity.NOTICE, "operator pause"))
        if cmd.request is Request.SKIP and self.status.panel:
            self.arm.freeze()
            task.cancel()
            raise PanelAborted("operator skip", status="skipped", retry=False)
        if cmd.request is Request.ABORT:
            self.arm.freeze()
            task.cancel()
            self._abort(cmd)
        # start / resume while running: nothing to do

    def _abort(self, cmd: OperatorCommand) -> None:
        """End the mission now: the panel under way is aborted (not journalled: a restart
        flies it again), the arm retracts and stows, then ``cmd.how``."""
        if self.status.panel and self.status.panel not in self.result.panel_status:
            self._set_panel(self.status.panel, "aborted", cmd.reason, persist=False)
        raise _EndMission(cmd.how, cmd.reason, retract=bool(self.status.panel))

    def intended_target(self) -> np.ndarray | None:
        """Where the executor wants the vehicle over a panel (m, local NED), else the
        vehicle's current set-point."""
        if self._st_target is not None:
            return self._st_target
        sp = self.v.setpoint()
        return None if sp is None else sp.ned

    def accuracy_now(self) -> float | None:
        """The accuracy the supervisor holds near a panel (m): panel-relative on a scanned one."""
        acc = self.v.position_accuracy()
        return acc if self.align is None else self.align.supervised(self.status.panel, acc)

    def _station(self, target: np.ndarray | None) -> None:
        self._st_target = None if target is None else np.asarray(target, float).copy()

    async def _reach(self, target: np.ndarray, yaw: float, tol: float, timeout: float,
                     settle_s: float = 0.0, station: bool = False,
                     cross_tol: float | None = None, lever_m: float = 0.0) -> None:
        """Send the set-point and wait until within ``tol`` m (and slow, for ``settle_s``).
        ``station``: this is a hover point over the panel (the supervisor's position-error
        reference while brushing). ``cross_tol``: also the brush, ``lever_m`` ahead of the
        vehicle, within this of its line across the heading ``yaw`` (m): the position error
        across plus the heading error times the lever (a sideways step leaves the weak yaw
        loop a few degrees off for seconds: 3° is 25 mm at the brush). Over a panel
        (``station``) the set-point sent is the target plus the panel's hover trim, which a
        settle (``cross_tol``) integrates while the vehicle holds still off the target
        (companion/hover_trim.py)."""
        self._station(target if station else None)
        target = np.asarray(target, dtype=float)
        trimming = station and cross_tol is not None and self._trim.enabled
        sent = target + self._trim.trim if station else target
        await self.v.goto(HoverSetpoint(sent, float(yaw)))
        t_end = self._now() + timeout
        since: float | None = None
        self._trim.restart()
        while True:
            p, vel = self.v.position(), self.v.velocity()
            now = self._now()
            if trimming and p is not None:
                trimmed = target + self._trim.update(now, target, p, vel, yaw, 2 * tol)
                if float(np.linalg.norm(trimmed - sent)) >= 1e-3:   # re-send per mm
                    sent = trimmed
                    await self.v.goto(HoverSetpoint(sent, float(yaw)))
            ok = p is not None and float(np.linalg.norm(p - target)) <= tol
            if ok and cross_tol is not None:
                att = self.v.attitude()
                dpsi = 0.0 if att is None else math.remainder(att.yaw - yaw, math.tau)
                ok = abs(cross_track_error(p - target, yaw) + lever_m * math.sin(dpsi)) \
                    <= cross_tol
            if ok and settle_s > 0:
                ok = vel is None or float(np.linalg.norm(vel)) <= self.cfg.speed_tolerance_m_s
            if ok:
                since = now if since is None else since
                if now - since >= settle_s:
                    return
            else:
                since = None
            if now > t_end:
                err = math.inf if p is None else float(np.linalg.norm(p - target))
                raise PanelAborted(f"did not reach the set-point ({err:.2f} m off after "
                                   f"{timeout:.0f} s)", status="aborted", retry=True)
            await asyncio.sleep(self.cfg.poll_s)

    # ---- the mission -------------------------------------------------------------------------
    async def run(self) -> MissionResult:
        """Fly the whole plan. Returns per-panel status; the arm is stowed on every exit."""
        panels = route_panels(self.plan)
        self.status.panels_total = len(panels)
        self.status.strokes_total = sum(len(s.strokes) for pp in panels if pp.feasible
                                        for s in pp.segments)
        self.status.strokes_done = len(self.journal.done)
        for pp in panels:
            if not pp.feasible:
                self._set_panel(pp.id, "skipped", pp.reason or "infeasible", persist=False)
            elif self.journal.panel_over(pp.id):
                self.result.panel_status[str(pp.id)] = dict(self.journal.panels[str(pp.id)])
        try:
            await self._start()
            for i, pp in enumerate(panels):
                if not pp.feasible or self.journal.panel_over(pp.id):
                    continue
                self.status.panel_index = i + 1
                if self._low_battery:
                    self._set_panel(pp.id, "skipped", "low battery")
                    continue
                await self._panel(pp)
            self.journal.mark_complete()
            await self._finish(self.cfg.end_action, "mission complete")
            self.result.completed = True
        except _EndMission as e:
            if e.retract:
                await self._retract(None)
            # not journalled: a later sortie / restart still flies these panels
            for pp in panels:
                if str(pp.id) not in self.result.panel_status:
                    self._set_panel(pp.id, "skipped", e.reason, persist=False)
            await self._finish(e.how, e.reason)
        return self.result

    def _set_panel(self, pid: str, status: str, reason: str = "", persist: bool = True) -> None:
        self.result.panel_status[str(pid)] = {"status": status, "reason": reason}
        if persist:
            self.journal.mark_panel(str(pid), status, reason)
        self._event(self._now(), "panel", panel=str(pid), status=status, reason=reason)

    async def _start(self) -> None:
        self._phase(Phase.WAIT_VEHICLE, "PS waiting for vehicle")
        await self._guard(self.arm.stow(self.cfg.arm_timeout_s))
        await self.v.wait_ready(self.cfg.ready_timeout_s)
        if self.cfg.takeoff_alt_m is not None:
            self._phase(Phase.TAKEOFF, f"PS takeoff {self.cfg.takeoff_alt_m:.1f} m")
            await self.v.takeoff(self.cfg.takeoff_alt_m, self.cfg.goto_timeout_s)
        await self._wait_control()

    async def _wait_control(self, airborne: bool = False) -> None:
        """Wait until the autopilot is in GUIDED/OFFBOARD with a live link. ``airborne``: the
        mission was under way, so a vehicle the pilot has landed (disarmed) ends it."""
        while not (self.v.link_ok and self.v.in_control):
            if airborne and self.v.link_ok and self.v.landed():
                raise _EndMission("none", "landed by the pilot")
            await asyncio.sleep(self.cfg.poll_s)

    async def _finish(self, how: str, reason: str) -> None:
        self.arm.set_brush(False)
        self._ctx(Phase.RETURN, False)
        try:
            await asyncio.wait_for(self.arm.stow(self.cfg.arm_timeout_s),
                                   self.cfg.arm_timeout_s + 1)
        except (TimeoutError, Exception):
            pass
        self._phase(Phase.RETURN, f"PS {how}: {reason}"[:50])
        self.result.ended_by = how
        if self.v.link_ok and how != "none":
            try:
                if how == "land":
                    await self.v.land()
                else:
                    await self.v.rtl()
            except Exception as exc:  # the autopilot's own failsafes still apply
                self._notify(f"PS {how} refused: {exc}"[:50], Severity.ERROR)
        self._phase(Phase.DONE)
        self._ctx(Phase.DONE, False)

    async def _panel(self, pp: PanelPlan) -> None:
        """Clean one panel: every segment, every stroke not journalled yet."""
        self.status.panel = str(pp.id)
        attempts = 0
        while True:
            try:
                if self.align is not None:   # found, fitted and re-planned, or skipped
                    pp = await self._step(self.align.before_panel(self, pp))
                for si, seg in enumerate(pp.segments):
                    keys = [StrokeKey(str(pp.id), si, k) for k in range(len(seg.strokes))]
                    todo = [k for k in keys if not self.journal.is_done(k)]
                    if todo:
                        await self._segment(pp, si, seg, todo)
                self._set_panel(pp.id, "cleaned")
                return
            except PanelAborted as e:
                self.arm.set_brush(False)
                await self._retract(pp)
                self.arm.slider_enabled(True)
                if e.retry and (e.free or attempts < self.cfg.retries):
                    attempts += 0 if e.free else 1
                    self._notify(f"PS {pp.id} retry: {e.reason}"[:50], Severity.WARNING)
                    continue
                self._set_panel(pp.id, e.status, e.reason)
                if e.status == "aborted" and self._device_fault and \
                        self.cfg.on_device_fault != "continue" and \
                        await self._device_fault_stays():
                    raise _EndMission(self.cfg.on_device_fault,
                                      f"{e.reason} persists") from None
                self._device_fault = False
                return

    _device_fault = False

    async def _device_fault_stays(self) -> bool:
        """After a slider fault aborted a panel (the slider re-enabled, its latch cleared, the
        arm stowed): drive the counterweight to its set-point. The fault stays when the slider
        latches a fault again, the supervisor sees it again, or it does not get there; a slider
        already at its set-point proves nothing and counts as recovered."""
        arrived = await self.arm.wait_slider(self.cfg.settle_timeout_s)
        await asyncio.sleep(2 * self.cfg.poll_s)   # one supervisor period or two to report
        latched = self.arm.slider_fault() is not None
        seen = any(self._sup_active(f) for f in (Fault.SLIDER_JAM, Fault.ENCODER_DROPOUT,
                                                 Fault.LIMIT_SWITCH))
        return latched or seen or not arrived

    async def _retract(self, pp: PanelPlan | None) -> None:
        """Brush off, released (after a stroke: companion/liftoff.py), climb clear, stow. Never
        raises (best effort)."""
        self.arm.set_brush(False)
        await lift_off(self, pp)
        p = self.v.position()
        if p is not None and self.v.in_control and self.v.link_ok:
            up = p.copy()
            up[2] -= self.cfg.approach_clearance_m
            try:
                await asyncio.wait_for(self._reach(up, self._yaw, self.cfg.transit_tolerance_m,
                                                   15.0), 20.0)
            except (PanelAborted, TimeoutError):
                pass
        try:
            await asyncio.wait_for(self.arm.stow(self.cfg.arm_timeout_s),
                                   self.cfg.arm_timeout_s + 1)
        except TimeoutError:
            pass

    _yaw = 0.0

    async def _segment(self, pp: PanelPlan, si: int, seg: Segment, todo: list[StrokeKey]) -> None:
        if self._low_battery:
            await self._low_battery_end(pp)
        yaw = float(seg.yaw_rad)
        self._yaw = yaw
        first = seg.strokes[todo[0].stroke]
        hover0 = self.v.to_local(np.asarray(first.hover_ned_m, dtype=float))
        transit = hover0.copy()
        transit[2] = self.v.to_local(np.array([0.0, 0.0, -float(self.plan.transit_alt_m)]))[2]
        above = hover0.copy()
        above[2] -= self.cfg.approach_clearance_m
        n_seg = len(pp.segments)
        label = f"{pp.id}" + (f" seg {si + 1}/{n_seg}" if n_seg > 1 else "")
        # TRANSIT at transit altitude (never lower than the approach point)
        transit[2] = min(transit[2], above[2])
        self.status.stroke = ""
        self._trim.reset()   # each panel, and each of its segments, trims afresh
        self._phase(Phase.TRANSIT, f"PS transit to {label}")
        self._ctx(Phase.TRANSIT, False)
        await self._step(self._reach(transit, yaw, self.cfg.transit_tolerance_m,
                                     self.cfg.goto_timeout_s))
        # APPROACH: refuse on coarse positioning before going near the panel at all, then
        # above the hover point, arm to the first stroke's start
        self._check_accuracy()
        self._phase(Phase.APPROACH, f"PS approach {label}")
        self._ctx(Phase.APPROACH, False)
        await self._step(self._reach(above, yaw, self.cfg.position_tolerance_m * 2,
                                     self.cfg.goto_timeout_s, settle_s=self.cfg.settle_s))
        self._check_accuracy()
        await self._step(self.arm.move_to(np.asarray(first.q_a[0]), self.cfg.arm_timeout_s))
        for n, key in enumerate(todo):
            st = seg.strokes[key.stroke]
            self.status.stroke = f"{key.stroke + 1}/{len(seg.strokes)}"
            target = self.v.to_local(np.asarray(st.hover_ned_m, dtype=float))
            inward = panel_inward_normal(yaw, pp.pose.tilt_rad)
            press = self.cfg.press_m.get(str(pp.id), 0.0)
            target += press * inward
            phase = Phase.SETTLE if n == 0 else Phase.REPOSITION
            self._phase(phase)
            self._ctx(phase, False, st)
            if n > 0:
                # lift the brush off the panel along its normal (by the press and a
                # clearance), move across above the next stroke, then down again: dragged
                # sideways in contact, the brush twists the vehicle in yaw
                lifted = target - (press + self.cfg.reposition_lift_m) * inward
                await self._step(self._reach(lifted, yaw, 2 * self.cfg.position_tolerance_m,
                                             self.cfg.settle_timeout_s, station=True))
                await self._step(self.arm.move_to(np.asarray(st.q_a[0]), self.cfg.arm_timeout_s))
            # the arm keeps the brush on the planned point against the vehicle's pose error
            # while it settles and brushes (ArmController.set_station, pose_correction.py)
            self.arm.set_station(Station(target.copy(), yaw, pp.pose.tilt_rad,
                                         np.asarray(st.q_a[0], dtype=float).copy()))
            await self._step(self._reach(target, yaw, self.cfg.position_tolerance_m,
                                         self.cfg.settle_timeout_s, settle_s=self.cfg.settle_s,
                                         station=True,
                                         cross_tol=self.cfg.cross_track_tolerance_m,
                                         lever_m=self._brush_lever(st)))
            # On-During: the counterweight at its (contact-moment) set-point before the stroke
            await self._step(self.arm.wait_slider(self.cfg.settle_timeout_s))
            await self._stroke(pp, key, st, target, yaw)
            if self._low_battery:
                await self._low_battery_end(pp)
        await self._retract(pp)

    def _brush_lever(self, st: Stroke) -> float:
        """Horizontal distance (m) from the vehicle to the brush point at a stroke's start
        (FK of its first planned q_a)."""
        b = brush_point_ned(self.arm.af, np.asarray(st.q_a[0], dtype=float), np.zeros(3),
                            (0.0, 0.0, 0.0))
        return float(math.hypot(b[0], b[1]))

    async def _low_battery_end(self, pp: PanelPlan) -> None:
        """The stroke is finished: retract, stow, and end the mission with RTL."""
        await self._retract(pp)
        left = [k for k in self.journal.remaining(self.plan) if k.panel_id == str(pp.id)]
        if left:
            self._set_panel(pp.id, "partial", "low battery", persist=False)
        else:
            self._set_panel(pp.id, "cleaned")
        raise _EndMission("rtl", "low battery")

    def _check_accuracy(self) -> None:
        """The 2 cm vs 2 m case: with the position accuracy the autopilot reports worse than
        the bound, the brush would scrub the air or ram the panel: refuse this panel."""
        from companion.accuracy import accuracy_refusal

        acc, bound = self.v.position_accuracy(), self.cfg.max_position_accuracy_m
        why = (accuracy_refusal(acc, bound) if self.align is None  # unknown is refused
               else self.align.accuracy_refusal(self.status.panel, acc, bound))
        if why is not None:
            self._report(Fault.GPS_ACCURACY, why[0])
            raise PanelAborted(why[1], status="skipped", retry=False)

    async def _step(self, aw: Awaitable[T]) -> T:
        """A non-stroke step under the guard: an interruption is handled, then the step is
        re-tried from the panel's approach (PanelAborted with retry) or resumed."""
        try:
            return await self._guard(aw)
        except _Interrupted as i:
            await self._handle_interruption(i.reaction, stroke=None)
            raise PanelAborted(f"{i.reaction.fault.value}: approach restarted",
                               status="aborted", retry=True,
                               free=i.reaction.action is Action.STOW_WAIT) from None

    async def _stroke(self, pp: PanelPlan, key: StrokeKey, st: Stroke, target: np.ndarray,
                      yaw: float) -> None:
        """Brush one stroke (On-During), resuming after a hold where it stopped."""
        offset = 0.0
        holds = 0
        self._event(self._now(), "stroke_start", key=str(key))
        self._notify(f"PS panel {pp.id} stroke {self.status.stroke}", Severity.INFO)
        while True:
            self.arm.set_brush(True)
            self._phase(Phase.CLEAN)
            self._ctx(Phase.CLEAN, True, st)
            try:
                await self._guard(self.arm.follow(st, offset), in_stroke=True)
                break
            except _Interrupted as i:
                offset = self.arm.freeze()
                if i.reaction.action is Action.HOLD_STATIC:
                    holds += 1
                    if holds > self.cfg.max_holds_per_stroke:
                        self.arm.set_brush(False)
                        self._notify(f"PS {i.reaction.fault.value} held "
                                     f"{holds - 1} times on this stroke: abort panel",
                                     Severity.ERROR)
                        raise PanelAborted(
                            f"{i.reaction.fault.value} tripped {holds} times on stroke {key}: "
                            "the machine cannot keep it in bounds", status="aborted",
                            retry=False) from None
                resumed = await self._handle_interruption(i.reaction, stroke=st)
                if not resumed:
                    raise PanelAborted(f"{i.reaction.fault.value}", retry=True,
                                       free=i.reaction.action is Action.STOW_WAIT) from None
                # back where the stroke stopped: the arm is still at q_a(offset)
        self.arm.set_brush(False)
        self.journal.mark_stroke_done(key)
        self.strokes_run.append(key)
        self.status.strokes_done += 1
        self._event(self._now(), "stroke_done", key=str(key))

    async def _handle_interruption(self, r: Reaction, stroke: Stroke | None) -> bool:
        """Carry out ``r``'s action. True: the stroke may resume in place (after a hold)."""
        self.arm.set_brush(False)
        if r.action is not Action.HOLD_STATIC:
            self._station(None)  # the set-point is the pilot's / the back-off's now
        if r.action is Action.HOLD_STATIC:
            self._phase(Phase.HOLD, r.statustext(), r.severity)
            self.arm.force_static(True)
            t_end = self._now() + self.cfg.hold_timeout_s
            try:
                while self._sup_active(r.fault):
                    if self._now() > t_end:
                        raise PanelAborted(f"{r.fault.value} did not clear in "
                                           f"{self.cfg.hold_timeout_s:.0f} s", retry=False)
                    await asyncio.sleep(self.cfg.poll_s)
            finally:
                self.arm.force_static(False)
            self._notify(f"PS {r.fault.value} cleared, resuming", Severity.NOTICE)
            return True
        if r.action is Action.STOW_WAIT:
            self._phase(Phase.PAUSED, r.statustext(), r.severity)
            self._ctx(Phase.PAUSED, False)
            # PX4 accepts the pilot's switch back to OFFBOARD only with a set-point stream
            # already running: keep one (a hold where the pilot flies the vehicle) while paused
            self.v.keep_control_available(True)
            try:
                await self.arm.stow(self.cfg.arm_timeout_s)
                self.resume_event.clear()
                await self._wait_resume()
            finally:
                self.v.keep_control_available(False)
            self._notify("PS control back, resuming", Severity.NOTICE)
            self._drain()
            return False
        if r.action is Action.ABORT_PANEL:
            self._phase(Phase.RETRACT, r.statustext(), r.severity)
            self._device_fault = True
            raise PanelAborted(r.message, status="aborted", retry=False)
        if r.action is Action.BACK_OFF:
            self._phase(Phase.BACK_OFF, r.statustext(), r.severity)
            self._ctx(Phase.BACK_OFF, False)
            p = self.v.position()
            if p is not None and self.v.in_control:  # climb away first, stow on the way
                up = p.copy()
                up[2] -= self.cfg.back_off_m
                await self.v.goto(HoverSetpoint(up, self._yaw))
            await self.arm.stow(self.cfg.arm_timeout_s)
            t_end = self._now() + self.cfg.back_off_wait_s
            while self._sup_active(r.fault) and self._now() < t_end:
                await asyncio.sleep(self.cfg.poll_s)
            if self._sup_active(r.fault):
                raise PanelAborted(r.message.split(":")[0], status="skipped", retry=False)
            return False
        return False

    async def _wait_resume(self) -> None:
        """Paused: return once the vehicle is under companion control again (the pilot's mode
        switch gives it back) and the resume is allowed (``auto_resume`` or the operator's
        resume). A vehicle the pilot landed ends the mission."""
        while True:
            self._operator_while_paused()
            if self.v.link_ok and self.v.in_control:
                if (self.cfg.auto_resume and not self.operator_paused) \
                        or self.resume_event.is_set():
                    self.operator_paused = False
                    if self._skip_on_resume:
                        self._skip_on_resume = False
                        raise PanelAborted("operator skip", status="skipped", retry=False)
                    return
            if self.v.link_ok and self.v.landed():
                raise _EndMission("none", "landed by the pilot")
            await asyncio.sleep(self.cfg.poll_s)

    def _operator_while_paused(self) -> None:
        """Paused (pilot, link or operator): the operator's resume allows going on, a skip
        takes effect on the resume, an abort ends the mission now."""
        while not self.operator.empty():
            cmd = self.operator.get_nowait()
            self._event(cmd.t, "operator", request=cmd.request.value, sender=list(cmd.sender),
                        phase=self.status.phase)
            if cmd.request in (Request.START, Request.RESUME):
                self.resume_event.set()
            elif cmd.request is Request.PAUSE:
                self.operator_paused = True
                self.resume_event.clear()
            elif cmd.request is Request.SKIP:
                self._skip_on_resume = True
            elif cmd.request is Request.ABORT:
                self._abort(cmd)

    def _drain(self) -> None:
        """Drop reactions that queued up while paused (they describe the pause itself)."""
        while not self.reactions.empty():
            r = self.reactions.get_nowait()
            self._event(r.t, "reaction", fault=r.fault.value, action=r.action.value,
                        severity=int(r.severity), message=r.message, cleared=r.cleared)
            if r.action is Action.FINISH_STROKE_RTL and not r.cleared:
                self._low_battery = True


def _no_notice(text: str, severity: Severity) -> None:
    return None


def _no_event(t: float, kind: str, /, **fields: object) -> None:
    return None


class _Interrupted(Exception):
    def __init__(self, reaction: Reaction):
        super().__init__(reaction.message)
        self.reaction = reaction
