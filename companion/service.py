"""The companion service: the asyncio tasks of one flight, wired together.

Tasks (one per concern; the link's reader and heartbeat tasks belong to ``companion.link``):

* **control** - :class:`companion.loops.ArmController` at the fixed control rate;
* **executor** - :class:`companion.executor.MissionExecutor`, the mission state machine;
* **supervisor** - :func:`supervise`: builds an :class:`~companion.supervisor.Observation` from
  the control snapshot and the vehicle each period, runs the rules, acts at once where a period
  matters (slider stop, static hold) and queues the :class:`~companion.supervisor.Reaction` for
  the executor; every reaction is logged and sent as STATUSTEXT with its severity;
* **telemetry** - :func:`telemetry`: NAMED_VALUE_FLOAT of slider position, CoG offset and pitch
  error at a modest rate;
* **progress** - a callback for the CLI's live display.

Typed messages join them: ``asyncio.Queue[Reaction]`` from the supervisor to the executor, the
:class:`~companion.loops.Snapshot` the control loop publishes, the executor's
:class:`~companion.executor.Status`.

Cancellation (Ctrl-C, systemd stop) leaves the hardware safe: the control task's ``finally``
stops the slider and brush, and the service closes every device (``HardwareSet.close``).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from companion.executor import ExecutorConfig, MissionExecutor, MissionResult
from companion.gcs import MissionState, OperatorChannel
from companion.journal import Journal, iter_plan_strokes, route_panels
from companion.loops import ArmController
from companion.params import ParamStore
from companion.summary import (
    ControlLog,
    EventLog,
    PanelInfo,
    build_summary,
    read_contact_csv,
    read_control_csv,
    reference_length_x,
)
from companion.supervisor import Fault, Limits, Observation, Reaction, Supervisor
from mission.compensation import brush_normal_force
from mission.plan_io import PanelPlan, Plan

__all__ = [
    "AutopilotVehicle",
    "FlightResult",
    "ServiceConfig",
    "VehicleView",
    "run_service",
    "supervise",
    "telemetry",
]


class VehicleView(Protocol):
    """The autopilot as the service uses it (implemented over the MAVLink Autopilot facade)."""

    link_ok: bool
    in_control: bool

    async def wait_ready(self, timeout: float) -> None: ...
    async def takeoff(self, alt_m: float, timeout: float) -> None: ...
    async def goto(self, ned: np.ndarray, yaw: float) -> None: ...
    async def rtl(self) -> None: ...
    async def land(self) -> None: ...
    def position(self) -> np.ndarray | None: ...
    def velocity(self) -> np.ndarray | None: ...
    def target(self) -> np.ndarray | None: ...
    def position_accuracy(self) -> float | None: ...
    def to_local(self, mission_ned: np.ndarray) -> np.ndarray: ...
    def attitude(self) -> tuple[float, float, float] | None: ...
    def attitude_target(self) -> tuple[float, float] | None: ...
    def battery(self) -> tuple[float, float] | None: ...
    def battery_remaining(self) -> float | None: ...
    def motor_imbalance(self) -> float: ...
    def statustext(self, text: str, severity: int) -> None: ...
    def named_value(self, name: str, value: float) -> None: ...


class AutopilotVehicle:
    """:class:`VehicleView` over F1's :class:`companion.vehicle.Autopilot` and its link.

    Adds what the service needs beyond the facade: the mission-to-autopilot frame mapping
    (through the autopilot's GPS_GLOBAL_ORIGIN, else HOME_POSITION), the motor outputs from
    SERVO_OUTPUT_RAW for the motor-imbalance metric, and STATUSTEXT / NAMED_VALUE_FLOAT out.
    """

    def __init__(self, ap: Any, mission_origin: tuple[float, float, float], *,
                 rotors: int = 6, ground: Any = None):
        self.ap = ap
        self.link = ap.link
        self.mission_origin = tuple(float(v) for v in mission_origin)
        self.rotors = int(rotors)
        self.ground = ground
        self._motors: np.ndarray | None = None
        self._origin: tuple[float, float, float] | None = None
        self._task: asyncio.Task[Any] | None = None
        self._sub: Any = None

    async def start(self) -> None:
        """Subscribe to SERVO_OUTPUT_RAW and ask for it at 10 Hz (best effort)."""
        from companion.link import LinkError, mavlink2

        self._sub = self.link.subscribe("SERVO_OUTPUT_RAW", maxsize=64)
        self._task = asyncio.create_task(self._motor_reader(), name="motor-outputs")
        try:
            await self.link.command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                         [mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 1e5],
                                         timeout=1.0)
        except LinkError:
            pass  # no motor outputs: the imbalance column stays NaN

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except (asyncio.CancelledError, Exception):
                pass
        if self._sub is not None:
            self._sub.close()

    async def _motor_reader(self) -> None:
        while True:
            m = await self._sub.get()
            vals = [getattr(m, f"servo{i + 1}_raw", 0) for i in range(self.rotors)]
            self._motors = np.asarray(vals, dtype=float)

    # ---- state ---------------------------------------------------------------------------
    @property
    def link_ok(self) -> bool:
        return bool(self.link.is_connected)

    @property
    def in_control(self) -> bool:
        return bool(self.ap.in_control) and self.link_ok

    def landed(self) -> bool:
        return not self.ap.armed

    def position(self) -> np.ndarray | None:
        lp = self.ap.telemetry.local_position
        return None if lp is None else np.asarray(lp.pos_ned, dtype=float)

    def velocity(self) -> np.ndarray | None:
        lp = self.ap.telemetry.local_position
        return None if lp is None else np.asarray(lp.vel_ned, dtype=float)

    def target(self) -> np.ndarray | None:
        t = getattr(self.ap, "_target", None)
        return None if t is None else np.asarray(t[0], dtype=float)

    def position_accuracy(self) -> float | None:
        g = self.ap.telemetry.gps
        return None if g is None or g.eph_m is None else float(g.eph_m)

    def attitude(self) -> tuple[float, float, float] | None:
        a = self.ap.telemetry.attitude
        return None if a is None else (float(a.roll), float(a.pitch), float(a.pitchspeed))

    def attitude_target(self) -> tuple[float, float] | None:
        """The autopilot's attitude-controller target (roll, pitch; rad, ZYX Euler of body FRD
        in NED) from NAV_CONTROLLER_OUTPUT (ArduCopter) / ATTITUDE_TARGET (PX4), None when none
        is fresh (the facade's staleness bound: three periods of the requested rate)."""
        tgt = self.ap.attitude_target()
        return None if tgt is None else (float(tgt[0]), float(tgt[1]))

    def yaw(self) -> float | None:
        """Latest yaw from ATTITUDE (rad, NED, clockwise from north), None before any."""
        a = self.ap.telemetry.attitude
        return None if a is None else float(a.yaw)

    def battery(self) -> tuple[float, float] | None:
        b = self.ap.telemetry.battery
        if b is None or b.current_a is None:
            return None
        return float(b.voltage_v), float(b.current_a)

    def battery_remaining(self) -> float | None:
        b = self.ap.telemetry.battery
        return None if b is None or b.remaining is None else float(b.remaining)

    def motor_imbalance(self) -> float:
        """(max - min) / mean of the rotor PWM above idle (1000 us), NaN if unknown."""
        m = self._motors
        if m is None or m.size == 0:
            return math.nan
        x = m - 1000.0
        mean = float(np.mean(x))
        return float((np.max(x) - np.min(x)) / mean) if mean > 1.0 else math.nan

    def to_local(self, mission_ned: np.ndarray) -> np.ndarray:
        """Mission-local NED (m) into the autopilot's local NED (mission.geodesy)."""
        from mission.geodesy import mission_ned_to_autopilot_ned

        o = self._autopilot_origin()
        return np.asarray(mission_ned_to_autopilot_ned(np.asarray(mission_ned, float),
                                                       self.mission_origin, o), dtype=float)

    def _autopilot_origin(self) -> tuple[float, float, float]:
        if self._origin is None:
            tm = self.ap.telemetry
            src = tm.origin if tm.origin is not None else tm.home
            if src is None:
                from companion.vehicle import VehicleError

                raise VehicleError("the autopilot reported no GPS_GLOBAL_ORIGIN or "
                                   "HOME_POSITION: cannot map the mission into its frame")
            self._origin = (float(src.lat_deg), float(src.lon_deg), float(src.alt_amsl_m))
        return self._origin

    # ---- actions -------------------------------------------------------------------------
    async def wait_ready(self, timeout: float) -> None:
        await self.ap.wait_ready(timeout)
        loop = asyncio.get_running_loop()
        t_end = loop.time() + timeout
        while self.ap.telemetry.origin is None and self.ap.telemetry.home is None:
            if loop.time() > t_end:
                break
            await asyncio.sleep(0.2)

    async def takeoff(self, alt_m: float, timeout: float) -> None:
        await self.ap.takeoff(alt_m, timeout=timeout)
        if not self.ap.in_control:
            await self.ap.take_control()

    def keep_control_available(self, on: bool) -> None:
        """While paused: keep the pilot's switch back to OFFBOARD possible (PX4 hold stream)."""
        self.ap.keep_control_available(on)

    async def goto(self, ned: np.ndarray, yaw: float) -> None:
        from companion.vehicle import NotInControlError

        try:
            self.ap.set_position_target(np.asarray(ned, float), float(yaw))
        except NotInControlError:
            pass  # the pilot has it; the supervisor pauses the mission

    async def rtl(self) -> None:
        await self.ap.rtl()

    async def land(self) -> None:
        await self.ap.land()

    def statustext(self, text: str, severity: int) -> None:
        if self.ground is not None:
            self.ground.statustext(text, severity)
            return
        from companion.link import LinkError

        try:
            self.link.send(self.link.mav.statustext_encode(severity, text[:50].encode()))
        except LinkError:
            pass

    def named_value(self, name: str, value: float) -> None:
        if self.ground is not None and hasattr(self.ground, "named_value"):
            self.ground.named_value(name, value)
            return
        from companion.link import LinkError

        try:
            self.link.send(self.link.mav.named_value_float_encode(
                self.link.boot_ms(), name[:10].encode(), float(value)))
        except LinkError:
            pass


@dataclass
class ServiceConfig:
    """Settings of one run of the service (SI)."""

    law: str = "dynamic"
    rate_hz: float = 50.0
    supervisor_hz: float = 20.0
    telemetry_hz: float = 4.0
    pitch_source: str = "attitude"
    home_slider: bool = True
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    limits: Limits | None = None


@dataclass
class FlightResult:
    summary: dict[str, Any]
    result: MissionResult
    executor: MissionExecutor


async def supervise(sup: Supervisor, arm: ArmController, vehicle: VehicleView,
                    out: asyncio.Queue[Reaction], events: EventLog | None, period_s: float,
                    check_cog: bool, executor_phase: Callable[[], str],
                    target: Callable[[], np.ndarray | None] | None = None) -> None:
    """The supervisor task: observe, run the rules, act and report (module docstring)."""
    from mission.cog import cog_shift_x

    af = arm.af
    lo, hi = af.slider.L_c_m / 2, af.slider.L_s_m - af.slider.L_c_m / 2
    while True:
        s = arm.snap
        if math.isfinite(s.d_c):  # eq 1 with the commanded q_a and the measured d_c
            s.cog_x = float(cog_shift_x(af, np.asarray(s.q_cmd, dtype=float), s.d_c))
        pos = vehicle.position()
        tgt = target() if target is not None else vehicle.target()
        phase = executor_phase()
        near = phase in ("approach", "settle", "clean", "reposition", "hold")
        arm_out = phase in ("settle", "clean", "reposition", "hold")
        pos_err = None
        if pos is not None and tgt is not None and phase in ("settle", "clean", "reposition",
                                                              "hold"):
            # only once the vehicle has been told to be at the hover point (settled)
            pos_err = float(np.linalg.norm(pos - tgt))
            if phase == "settle" and pos_err > sup.limits.max_position_error_m:
                pos_err = None  # still descending onto the hover point: not an error yet
        # before the companion has control, and once it has handed it back, the mode is the
        # pilot's business: no takeover to react to
        flying = phase not in ("wait_vehicle", "takeoff", "return", "done")
        obs = Observation(
            t=s.t, link_ok=vehicle.link_ok or not flying,
            in_control=vehicle.in_control or not flying,
            battery_remaining=vehicle.battery_remaining(),
            # tilt matters with the arm out near a panel; in transit it is the autopilot's
            pitch=s.pitch if arm_out else None, roll=s.roll if arm_out else None,
            # against the law's own reference: under the contact feed-forward (2c) the CoG
            # sits ahead of the centre on purpose, to cancel the brush's contact moment
            cog_shift_x=s.cog_x - s.cog_ref if math.isfinite(s.cog_x) else None,
            slider_pos_m=s.d_c if math.isfinite(s.d_c) else None, slider_setpoint_m=s.d_sp,
            slider_duty=s.duty, at_start=s.at_start, at_end=s.at_end, slider_min_m=lo,
            slider_max_m=hi, device_fault=s.device_fault, pos_error_m=pos_err,
            pos_accuracy_m=vehicle.position_accuracy(), near_panel=near,
            arm_moving=s.mode == "follow", check_cog=check_cog)
        for r in sup.check(obs):
            if not r.cleared:
                # actions that cannot wait for the executor's turn
                if r.fault in (Fault.SLIDER_JAM, Fault.ENCODER_DROPOUT, Fault.LIMIT_SWITCH):
                    arm.slider_enabled(False)
                elif r.fault in (Fault.TILT, Fault.COG_BOUND) and s.mode == "follow":
                    arm.force_static(True)
            vehicle.statustext(r.statustext(), int(r.severity))
            if events is not None:
                events.write(r.t, "supervisor", fault=r.fault.value, action=r.action.value,
                             severity=r.severity.name, message=r.message, cleared=r.cleared)
            await out.put(r)
        await asyncio.sleep(period_s)


async def telemetry(arm: ArmController, vehicle: VehicleView, period_s: float) -> None:
    """NAMED_VALUE_FLOAT of slider position (m), CoG offset (m), pitch error (rad)."""
    while True:
        s = arm.snap
        vehicle.named_value("ps_slider", float(s.d_c) if math.isfinite(s.d_c) else 0.0)
        vehicle.named_value("ps_cog_x", float(s.cog_x) if math.isfinite(s.cog_x) else 0.0)
        vehicle.named_value("ps_pitch_e", float(s.pitch_err) if math.isfinite(s.pitch_err)
                            else 0.0)
        await asyncio.sleep(period_s)


def _panel_infos(plan: Any, mission: Any, result: MissionResult, journal: Journal
                 ) -> list[PanelInfo]:
    by_id = {str(p.id): p for p in getattr(mission, "panels", [])}
    brush_w = float(mission.cleaning.brush_width_m) if hasattr(mission, "cleaning") and \
        hasattr(mission.cleaning, "brush_width_m") else float(mission.airframe.brush.width_m)
    done_by_panel: dict[str, int] = {}
    for k in journal.done:
        done_by_panel[k.panel_id] = done_by_panel.get(k.panel_id, 0) + 1
    out = []
    for pp in route_panels(plan):
        pid = str(pp.id)
        mp = by_id.get(pid)
        st = result.panel_status.get(pid) or journal.panels.get(pid) or \
            {"status": "pending", "reason": ""}
        n_planned = sum(len(s.strokes) for s in pp.segments) if pp.feasible else 0
        out.append(PanelInfo(
            id=pid, width_m=float(mp.width_m) if mp is not None else 0.0,
            length_m=float(mp.length_m) if mp is not None else 0.0, brush_width_m=brush_w,
            brush_length_m=float(mission.airframe.brush.d_n_m),
            strokes_planned=n_planned, feasible=bool(pp.feasible),
            reason=st.get("reason", ""), status=st.get("status", "pending"),
            strokes_done=done_by_panel.get(pid, 0)))
    return out


async def run_service(*, plan: Any, mission: Any, vehicle: VehicleView, hw: Any,
                      journal: Journal, flight_dir: Path, cfg: ServiceConfig,
                      contact_writer: Callable[[Path], Any] | None = None,
                      contact_source: str = "estimate",
                      meta: dict[str, Any] | None = None,
                      progress: Callable[[list[MissionExecutor], ArmController], Any] | None
                      = None,
                      resume_event: asyncio.Event | None = None,
                      between_sorties: Callable[[], Any] | None = None,
                      max_sorties: int = 1,
                      operator: OperatorChannel | None = None) -> FlightResult:
    """Fly ``plan`` with the given vehicle and hardware; write logs; return the summary.

    ``contact_writer(path)``, when given (the simulator's brush contact record), writes
    ``contact.csv`` after the flight; without it the contact path is estimated from the plan's
    brush path of the strokes done (``contact_source`` says which).

    ``between_sorties()`` (async, returns bool): when a sortie ends in an RTL with strokes left
    (low battery) and fewer than ``max_sorties`` were flown, it is awaited after the landing
    (the simulator swaps the battery there) and the mission resumes from the journal.

    ``operator``: the channel of the operator's requests (``companion.gcs``: the ground
    station's commands, the CLI's signal handler); the service publishes the mission's state
    on it and the executor takes the requests from its queue.
    """
    af = mission.airframe
    flight_dir.mkdir(parents=True, exist_ok=True)
    if not cfg.executor.press_m:
        # into the panel along its normal by the airframe's nominal press: with the
        # spring-loaded holder its mid travel, so an altitude error of a few centimetres either
        # way neither lifts the brush off nor rams it (airframe brush.nominal_press_m)
        cfg.executor.press_m = {str(p.id): af.brush.nominal_press_m
                                for p in getattr(mission, "panels", [])}
    log = ControlLog(flight_dir / "control.csv")
    events = EventLog(flight_dir / "events.jsonl")
    limits = cfg.limits or Limits.for_airframe(af, max_position_accuracy_m=(
        cfg.executor.max_position_accuracy_m))
    sup = Supervisor(limits)
    reactions: asyncio.Queue[Reaction] = asyncio.Queue()
    arm = ArmController(af, hw, vehicle, law=cfg.law, rate_hz=cfg.rate_hz, log=log,
                        pitch_source=cfg.pitch_source)
    if cfg.law == "static":
        # the nominal load the press gives along the panel normal (airframe brush model);
        # the static law cancels its moment, eq (2c)
        arm.contact_loads = {
            str(p.id): (
                float(brush_normal_force(af, cfg.executor.press_m.get(str(p.id), 0.0))[0]),
                float(p.pose.tilt_rad))
            for p in plan.panels}
    def report(fault: Fault, detail: str) -> None:
        r = sup.record(loop.time(), fault, detail)
        vehicle.statustext(r.statustext(), int(r.severity))
        events.write(r.t, "supervisor", fault=r.fault.value, action=r.action.value,
                     severity=r.severity.name, message=r.message, cleared=False)

    def new_executor() -> MissionExecutor:
        return MissionExecutor(plan, vehicle, arm, journal, reactions, cfg.executor,
                               notify=lambda text, sev: vehicle.statustext(text, int(sev)),
                               event=events.write, resume_event=resume_event,
                               supervisor_active=sup.is_active, report=report,
                               operator=operator.queue if operator is not None else None)

    loop = asyncio.get_running_loop()

    cur = [new_executor()]  # the executor of the current sortie (read by the tasks)
    if operator is not None:
        operator.attach(lambda: MissionState(str(cur[0].status.phase), vehicle.in_control,
                                             cur[0].operator_paused))
        if operator.params is not None:
            _bind_params(operator.params, cfg, sup, arm)
    events.write(loop.time(), "start", law=cfg.law, journal=str(journal.path),
                 run=journal.runs, remaining=len(journal.remaining(plan)))
    tasks: list[asyncio.Task[Any]] = []
    strokes_run: list[str] = []
    sorties = 0
    try:
        if cfg.home_slider:
            await hw.slider.home()
        tasks.append(asyncio.create_task(arm.run(), name="control"))
        tasks.append(asyncio.create_task(
            supervise(sup, arm, vehicle, reactions, events, 1.0 / cfg.supervisor_hz,
                      check_cog=cfg.law != "off",
                      executor_phase=lambda: cur[0].status.phase,
                      target=lambda: cur[0].intended_target()),
            name="supervisor"))
        tasks.append(asyncio.create_task(telemetry(arm, vehicle, 1.0 / cfg.telemetry_hz),
                                         name="telemetry"))
        if progress is not None:
            tasks.append(asyncio.create_task(progress(cur, arm), name="progress"))
        while True:
            ex = cur[0]
            sorties += 1
            ex_task = asyncio.create_task(ex.run(), name="executor")
            done, _ = await asyncio.wait({ex_task, *tasks},
                                         return_when=asyncio.FIRST_COMPLETED)
            if ex_task not in done:
                # a service task ended by itself: that is a bug; stop the mission, surface it
                ex_task.cancel()
                bad = next(iter(done))
                try:
                    await ex_task
                except (asyncio.CancelledError, Exception):
                    pass
                exc = bad.exception() if not bad.cancelled() else None
                raise RuntimeError(f"service task {bad.get_name()} ended: {exc!r}") from exc
            result = ex_task.result()
            strokes_run += [str(k) for k in ex._strokes_run]
            progressed = bool(ex._strokes_run)
            # let the vehicle come home while the loop keeps logging (RTL / land)
            await _wait_landed(vehicle, timeout=cfg.executor.goto_timeout_s * 2)
            # another sortie only while each one cleans something: a pack that cannot finish
            # one stroke would otherwise swap forever
            if (result.completed or between_sorties is None or sorties >= max_sorties
                    or result.ended_by != "rtl" or not journal.remaining(plan)
                    or not progressed):
                break
            # another sortie (the simulator swaps the battery): resume from the journal
            events.write(loop.time(), "sortie_end", sortie=sorties, reason=result.ended_by)
            if not await between_sorties():
                break
            while not reactions.empty():
                reactions.get_nowait()
            journal.runs += 1
            journal.save()
            cur[0] = new_executor()
            events.write(loop.time(), "sortie_start", sortie=sorties + 1,
                         remaining=len(journal.remaining(plan)))
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        log.close()
        try:
            hw.close()
        except Exception as exc:
            events.write(loop.time(), "hardware_close_error", error=str(exc))
        events.write(loop.time(), "stop")
        events.close()
    if contact_writer is None:
        _estimate_contact(plan, flight_dir)
        contact_source = "estimate"
    else:
        contact_writer(flight_dir / "contact.csv")
    control = read_control_csv(flight_dir / "control.csv")
    control["cog_x"] = _cog_column(af, control)
    _rewrite_column(flight_dir / "control.csv", "cog_x", control["cog_x"])
    summary = build_summary(
        mission=str(getattr(mission, "name", plan.mission)),
        panels=_panel_infos(plan, mission, result, journal),
        log=control,
        contact=read_contact_csv(flight_dir / "contact.csv"),
        faults=dict(sup.counts), lx_star_m=reference_length_x(af),
        contact_source=contact_source,
        meta={**(meta or {}), "law": cfg.law, "lx_star_m": reference_length_x(af),
              # a low battery on the very last stroke still leaves nothing to do
              "completed": result.completed or not journal.remaining(plan),
              "ended_by": result.ended_by,
              "journal": str(journal.path), "run": journal.runs,
              "strokes_this_run": strokes_run, "sorties": sorties,
              "plan_duration_s": round(float(plan.duration_s), 1),
              "flight_dir": str(flight_dir)},
        reactions=[{"t": round(r.t, 3), "fault": r.fault.value, "action": r.action.value,
                    "severity": r.severity.name, "message": r.message}
                   for r in sup.history if not r.cleared])
    import json

    from companion.journal import atomic_write_text

    atomic_write_text(flight_dir / "summary.json", json.dumps(summary, indent=1) + "\n")
    try:
        from companion.plots import plot_flight

        plot_flight(flight_dir)
    except Exception as exc:  # plots are a convenience; never lose the summary over them
        summary["plot_error"] = str(exc)
    return FlightResult(summary, result, cur[0])


def _bind_params(store: ParamStore, cfg: ServiceConfig, sup: Supervisor,
                 arm: ArmController) -> None:
    """Apply the companion's parameters (companion.params) to the running objects now and on
    every change (the ground station cannot change them while brushing: companion.gcs)."""
    import dataclasses

    from mission import dynamics

    def apply(pid: str, v: float) -> None:
        if pid == "PS_SLD_KP":
            arm.pid.kp = v
        elif pid == "PS_SLD_KI":
            arm.pid.ki = v
        elif pid == "PS_SLD_KD":
            arm.pid.kd = v
        elif pid == "PS_DYN_OMEGA":
            arm.dynamic.omega = v
            arm.dynamic.k1, arm.dynamic.k2, arm.dynamic.k3 = dynamics.outer_loop_gains(v)
        elif pid == "PS_PRESS_M":
            cfg.executor.press_m = {k: v for k in cfg.executor.press_m}
        elif pid == "PS_MAX_TILT_DEG":
            sup.limits = dataclasses.replace(sup.limits, max_tilt_rad=math.radians(v))
        elif pid == "PS_MAX_POS_ERR":
            sup.limits = dataclasses.replace(sup.limits, max_position_error_m=v)
        elif pid == "PS_AUTO_RESUME":
            cfg.executor.auto_resume = bool(v)

    for d in store.defs:
        apply(d.id, store[d.id])
    store.on_change(apply)


def _cog_column(af: Any, log: dict[str, np.ndarray]) -> np.ndarray:
    """Horizontal CoG shift (m, eq 1) of every logged tick: commanded q_a, measured d_c."""
    from mission.cog import cog_shift_x

    q = np.stack([log["q1"], log["q2"]], axis=-1)
    d = log["d_c"]
    out = np.full(d.shape, np.nan)
    ok = np.isfinite(d) & np.all(np.isfinite(q), axis=-1)
    if np.any(ok):
        out[ok] = cog_shift_x(af, q[ok], d[ok])
    return out


def _rewrite_column(path: Path, name: str, values: np.ndarray) -> None:
    """Fill column ``name`` of a CSV written by ControlLog (atomically: temp + replace)."""
    import csv

    from companion.journal import atomic_write_text

    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    from companion.summary import CONTROL_COLUMNS, CONTROL_HEADER

    header = CONTROL_HEADER[CONTROL_COLUMNS.index(name)] if name in CONTROL_COLUMNS else name
    k = rows[0].index(header if header in rows[0] else name)
    body = [r for r in rows[1:] if len(r) == len(rows[0])]
    for r, v in zip(body, values):
        r[k] = "" if not np.isfinite(v) else f"{v:.6g}"
    import io

    buf = io.StringIO()
    csv.writer(buf).writerows([rows[0], *body])
    atomic_write_text(path, buf.getvalue())


async def _wait_landed(vehicle: VehicleView, timeout: float) -> None:
    """Wait for the vehicle to disarm after RTL/land (bounded)."""
    landed = getattr(vehicle, "landed", None)
    if landed is None:
        return
    loop = asyncio.get_running_loop()
    t_end = loop.time() + timeout
    while loop.time() < t_end and vehicle.link_ok:
        if landed():
            return
        await asyncio.sleep(0.2)


def _estimate_contact(plan: Plan, flight_dir: Path) -> None:
    """Without a contact sensor: the planned brush path of the strokes journalled as done in
    this flight's events, at the plan's samples (``contact_source = estimate``)."""
    import csv

    from companion.summary import CONTACT_COLUMNS, read_events

    done = {e["key"] for e in read_events(flight_dir / "events.jsonl")
            if e.get("kind") == "stroke_done"}
    with open(flight_dir / "contact.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CONTACT_COLUMNS)
        for key, pp, _seg, st in iter_plan_strokes(plan):
            if str(key) not in done:
                continue
            bp = np.asarray(st.brush_panel, dtype=float)
            u = _surface_u(pp, bp)
            for ti, (x, uu) in zip(st.t, zip(bp[:, 0], u)):
                w.writerow([f"{ti:.3f}", pp.id, f"{x:.4f}", f"{uu:.4f}", "1"])


def _surface_u(pp: PanelPlan, bp: np.ndarray) -> np.ndarray:
    """Distance up the slope u = y_S / cos α_S from the plan's horizontal y_S (mission/panels)."""
    return bp[:, 1] / max(math.cos(pp.pose.tilt_rad), 1e-6)
