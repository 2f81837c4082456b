"""Wiring one flight's service: its settings and the parts built from them.

:func:`wire` builds, from the plan, the mission, the vehicle and the machine, every part the
tasks share: the logs, the slider law (from the registry, companion/laws.py), the control loop,
the supervisor's rules, the reaction queue, the supervisor's published CoG estimate, and the
factory of the executor of each sortie. Nothing here runs a task (companion/service/sorties.py
does) or writes the report (companion/service/reporting.py).
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from companion.align import PanelAligner
from companion.contracts import ContactLoad, SliderLaw, VehicleView
from companion.executor import ExecutorConfig, MissionExecutor
from companion.gcs import MissionState, OperatorChannel
from companion.journal import Journal
from companion.laws import LawSettings, make_law, resolve_law
from companion.loops import ArmController
from companion.params import ParamStore
from companion.press import PressLoop
from companion.service.mavlink_vehicle import AutopilotVehicle
from companion.service.tasks import SupervisorOutput
from companion.summary import ControlLog, EventLog, continued_time
from companion.supervisor import Fault, Limits, Reaction, Severity, Supervisor
from companion.trim import load_learnt, save_learnt, trim_path
from hardware.interfaces import HardwareSet
from mission.compensation import brush_normal_force
from mission.loader import Mission
from mission.plan_io import Plan

__all__ = ["Service", "ServiceConfig", "bind_params", "wire"]


@dataclass
class ServiceConfig:
    """Settings of one run of the service (SI). ``law``: a registered law's name; ``plots``:
    draw the flight's PNGs with the summary (False: `panelsweep report` draws them later)."""

    law: str = "dynamic"
    rate_hz: float = 50.0
    supervisor_hz: float = 20.0
    telemetry_hz: float = 4.0
    pitch_source: str = "attitude"
    home_slider: bool = True
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    limits: Limits | None = None
    plots: bool = True


@dataclass
class Service:
    """The parts of one flight's service, wired (see :func:`wire`). ``current[0]`` is the
    executor of the sortie under way (the tasks read it; a new sortie replaces it)."""

    plan: Plan
    mission: Mission
    vehicle: VehicleView
    hw: HardwareSet
    journal: Journal
    flight_dir: Path
    cfg: ServiceConfig
    log: ControlLog
    events: EventLog
    supervisor: Supervisor
    reactions: asyncio.Queue[Reaction]
    law: SliderLaw
    arm: ArmController
    published: SupervisorOutput
    resume_event: asyncio.Event | None
    operator: OperatorChannel | None = None
    current: list[MissionExecutor] = field(default_factory=list)
    #: this run's start on the flight's time axis (s; the logs' ``t``): a resumed flight's
    #: earlier runs logged before it (summary.continued_time)
    t_start: float = 0.0
    #: added to this run's clock in the logs (0 on a flight's first run)
    t_offset: float = 0.0
    #: the law's learnt trim file (companion.trim), what was loaded from it and why not
    trim_file: Path | None = None
    trim_loaded: dict[str, float] = field(default_factory=dict)
    trim_note: str = ""
    #: the scan step of the panels with a pose_uncertainty (companion/align.py), None: none
    aligner: PanelAligner | None = None

    def save_learnt(self) -> None:
        """Keep what the law learnt (companion.trim); logged, never raises."""
        if self.trim_file is None:
            return
        learnt = self.law.learnt()
        try:
            if save_learnt(self.trim_file, self.mission.airframe, self.law.name, learnt):
                self.events.write(asyncio.get_running_loop().time(), "trim_saved",
                                  file=str(self.trim_file), **learnt)
        except OSError as exc:
            self.events.write(asyncio.get_running_loop().time(), "trim_save_error",
                              file=str(self.trim_file), error=str(exc))

    def report(self, fault: Fault, detail: str) -> None:
        """A fault the executor found itself (the pre-clean accuracy check): counted, logged
        and sent like the supervisor's own."""
        r = self.supervisor.record(asyncio.get_running_loop().time(), fault, detail)
        self.vehicle.statustext(r.statustext(), int(r.severity))
        self.events.write(r.t, "supervisor", fault=r.fault.value, action=r.action.value,
                          severity=r.severity.name, message=r.message, cleared=False)

    def floor_violation(self, detail: str) -> None:
        """A set-point the altitude floor refused (companion.altitude): reported like a
        supervisor fault and queued, so the executor stows and aborts the panel."""
        r = self.supervisor.record(asyncio.get_running_loop().time(), Fault.SETPOINT_FLOOR,
                                   detail)
        self.vehicle.statustext(r.statustext(), int(r.severity))
        self.events.write(r.t, "supervisor", fault=r.fault.value, action=r.action.value,
                          severity=r.severity.name, message=r.message, cleared=False)
        self.reactions.put_nowait(r)

    def notify(self, text: str, severity: Severity) -> None:
        """A STATUSTEXT from the executor."""
        self.vehicle.statustext(text, int(severity))

    def new_executor(self) -> MissionExecutor:
        """The executor of a new sortie (it resumes from the journal)."""
        return MissionExecutor(self.plan, self.vehicle, self.arm, self.journal, self.reactions,
                               self.cfg.executor, notify=self.notify, event=self.events.write,
                               resume_event=self.resume_event,
                               supervisor_active=self.supervisor.is_active, report=self.report,
                               operator=None if self.operator is None else self.operator.queue,
                               align=self.aligner)

    def mission_state(self) -> MissionState:
        """What the ground-station commands are decided on (companion.gcs)."""
        ex = self.current[0]
        return MissionState(str(ex.status.phase), self.vehicle.in_control, ex.operator_paused)


def wire(*, plan: Plan, mission: Mission, vehicle: VehicleView, hw: HardwareSet,
         journal: Journal, flight_dir: Path, cfg: ServiceConfig,
         resume_event: asyncio.Event | None = None,
         operator: OperatorChannel | None = None, t_offset: float | None = None) -> Service:
    """Build the service's parts (the flight dir and its logs are created here). ``operator``:
    the channel of the operator's requests (``companion.gcs``: the ground station's commands,
    the CLI's signal handler); the service publishes the mission's state on it, the executor
    takes the requests from its queue, its parameters are applied to the running parts.
    ``t_offset``: added to this run's clock in the logs (None: a resumed flight's run follows
    its earlier runs' records, summary.continued_time; a first run 0)."""
    af = mission.airframe
    flight_dir.mkdir(parents=True, exist_ok=True)
    if not cfg.executor.press_m:
        # into the panel along its normal by the airframe's nominal press: with the
        # spring-loaded holder its mid travel, so an altitude error of a few centimetres either
        # way neither lifts the brush off nor rams it (airframe brush.nominal_press_m)
        cfg.executor.press_m = {str(p.id): af.brush.nominal_press_m for p in plan.panels}
    # a resumed flight (its journal has runs before this one) logs on after its earlier runs,
    # on one time axis; a flight's first run starts its logs empty
    resumed = journal.runs > 1
    try:
        now = asyncio.get_running_loop().time()
    except RuntimeError:   # wired outside a loop (unit tests): the clock starts at 0
        now = 0.0
    if t_offset is None:
        t_offset = continued_time(flight_dir, now) if resumed else 0.0
    log = ControlLog(flight_dir / "control.csv", append=resumed, t_offset=t_offset)
    events = EventLog(flight_dir / "events.jsonl", append=resumed, t_offset=t_offset)
    # the control rows up to a stroke are on disk when the journal says it is done
    journal.before_save.append(log.flush)
    limits = cfg.limits or Limits.for_airframe(af, max_position_accuracy_m=(
        cfg.executor.max_position_accuracy_m))
    # what the law learnt on this airframe in earlier sorties / runs, next to the journal
    trim_file = trim_path(journal.path.parent, af)
    learnt, trim_note = load_learnt(trim_file, af, resolve_law(cfg.law))
    law = make_law(cfg.law, af, LawSettings(loop_rate_hz=cfg.rate_hz, learnt=learnt))
    arm = ArmController(af, hw, vehicle, law=law, rate_hz=cfg.rate_hz, log=log,
                        pitch_source=cfg.pitch_source)
    # the nominal load the press gives along the panel normal (airframe brush model), for a
    # law that cancels its moment, eq (2c)
    arm.contact_loads = {
        str(p.id): ContactLoad(
            float(brush_normal_force(af, cfg.executor.press_m.get(str(p.id), 0.0))[0]),
            float(p.pose.tilt_rad))
        for p in plan.panels}
    scanned = {str(p.id) for p in mission.panels if p.pose_uncertainty is not None}
    if scanned and hw.holder is not None:
        # the holder at mid travel on the panels found by the scan (companion/press.py)
        arm.press = PressLoop(hw.holder, lambda pid: cfg.executor.press_m.get(pid, 0.0),
                              scanned, event=events.write)
    svc = Service(plan=plan, mission=mission, vehicle=vehicle, hw=hw, journal=journal,
                  flight_dir=flight_dir, cfg=cfg, log=log, events=events,
                  supervisor=Supervisor(limits), reactions=asyncio.Queue(), law=law, arm=arm,
                  published=SupervisorOutput(), resume_event=resume_event, operator=operator,
                  t_start=now + t_offset, t_offset=t_offset,
                  trim_file=trim_file, trim_loaded=learnt, trim_note=trim_note,
                  aligner=(PanelAligner(mission, hw.rangefinder, out_dir=flight_dir)
                           if scanned else None))
    svc.current.append(svc.new_executor())
    if isinstance(vehicle, AutopilotVehicle):  # the altitude floor's refusals reach the executor
        vehicle.on_floor_violation = svc.floor_violation
    if operator is not None:
        operator.attach(svc.mission_state)
        if operator.params is not None:
            bind_params(operator.params, svc)
    return svc


def bind_params(store: ParamStore, svc: Service) -> None:
    """Apply the companion's parameters (companion.params) to the running parts now and on every
    change (the ground station cannot change them while brushing: companion.gcs)."""
    cfg, arm = svc.cfg, svc.arm

    def apply(pid: str, v: float) -> None:
        if pid == "PS_SLD_KP":
            arm.pid.kp = v
        elif pid == "PS_SLD_KI":
            arm.pid.ki = v
        elif pid == "PS_SLD_KD":
            arm.pid.kd = v
        elif pid == "PS_DYN_OMEGA":
            svc.law.tune("omega", v)     # the dynamic law's outer-loop pole; others ignore it
        elif pid == "PS_PRESS_M":
            cfg.executor.press_m = {k: v for k in cfg.executor.press_m}
        elif pid == "PS_MAX_TILT_DEG":
            svc.supervisor.limits = dataclasses.replace(svc.supervisor.limits,
                                                        max_tilt_rad=math.radians(v))
        elif pid == "PS_MAX_POS_ERR":
            svc.supervisor.limits = dataclasses.replace(svc.supervisor.limits,
                                                        max_position_error_m=v)
        elif pid == "PS_AUTO_RESUME":
            cfg.executor.auto_resume = bool(v)

    for d in store.defs:
        apply(d.id, store[d.id])
    store.on_change(apply)
