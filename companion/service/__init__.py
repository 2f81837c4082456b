"""The companion service: the asyncio tasks of one flight, wired together.

Tasks (one per concern; the link's reader and heartbeat tasks belong to ``companion.link``):

* **control** - :class:`companion.loops.ArmController` at the fixed control rate;
* **executor** - :class:`companion.executor.MissionExecutor`, the mission state machine;
* **supervisor** - :func:`~companion.service.tasks.supervise`: builds an
  :class:`~companion.supervisor.Observation` from the control snapshot and the vehicle each
  period, runs the rules, acts at once where a period matters (slider stop, static hold) and
  queues the :class:`~companion.supervisor.Reaction` for the executor; every reaction is logged
  and sent as STATUSTEXT with its severity;
* **telemetry** - :func:`~companion.service.tasks.telemetry`: NAMED_VALUE_FLOAT of slider
  position, CoG offset and pitch error at a modest rate;
* **progress** - a callback for the CLI's live display.

Typed messages join them (companion/contracts.py): ``asyncio.Queue[Reaction]`` from the
supervisor to the executor, the :class:`~companion.loops.Snapshot` the control loop publishes
(read by the others, written by the loop alone), the :class:`~companion.contracts.CogEstimate`
the supervisor task publishes for telemetry, the executor's :class:`~companion.executor.Status`;
the executor commands the arm through :class:`~companion.contracts.ArmPort`, the supervisor task
through :class:`~companion.contracts.SafetyPort`, everyone reads the vehicle through
:class:`~companion.contracts.VehicleView`.

The package, one module per part of :func:`run_service`:

* ``wiring`` - :class:`ServiceConfig` and :func:`~companion.service.wiring.wire`: the parts of
  one flight built from the config (logs, law from the registry, control loop, supervisor rules,
  reaction queue, the executor of each sortie);
* ``tasks`` - the supervisor and telemetry tasks;
* ``sorties`` - the tasks started, the sortie loop (battery swaps between sorties), the stop;
* ``reporting`` - contact record, CoG column, ``summary.json``, plots;
* ``mavlink_vehicle`` - :class:`AutopilotVehicle`, the vehicle view over the MAVLink facade.

The service never imports the simulator: the command line (``companion/cli/fly/``) is the
composition root that hands it a vehicle and a machine, simulated or real.

Cancellation (Ctrl-C, systemd stop) leaves the hardware safe: the control task's ``finally``
stops the slider and brush, and the service closes every device (``HardwareSet.close``).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

from companion.contracts import VehicleView
from companion.executor import MissionExecutor, MissionResult
from companion.gcs import OperatorChannel
from companion.journal import Journal
from companion.service.mavlink_vehicle import AutopilotVehicle
from companion.service.reporting import write_report
from companion.service.sorties import ProgressTask, fly_sorties, shut_down, start_tasks
from companion.service.tasks import SupervisorOutput, supervise, telemetry
from companion.service.wiring import Service, ServiceConfig, wire
from hardware.interfaces import HardwareSet
from mission.loader import Mission
from mission.plan_io import Plan

__all__ = [
    "AutopilotVehicle",
    "FlightResult",
    "ProgressTask",
    "Service",
    "ServiceConfig",
    "SupervisorOutput",
    "VehicleView",
    "run_service",
    "supervise",
    "telemetry",
    "wire",
]


@dataclass
class FlightResult:
    """The flight's summary (as in summary.json), the last sortie's result and executor."""

    summary: dict[str, object]
    result: MissionResult
    executor: MissionExecutor


async def run_service(*, plan: Plan, mission: Mission, vehicle: VehicleView, hw: HardwareSet,
                      journal: Journal, flight_dir: Path, cfg: ServiceConfig,
                      contact_writer: Callable[[Path], None] | None = None,
                      contact_source: str = "estimate",
                      meta: dict[str, object] | None = None,
                      progress: ProgressTask | None = None,
                      resume_event: asyncio.Event | None = None,
                      between_sorties: Callable[[], Awaitable[bool]] | None = None,
                      max_sorties: int = 1,
                      operator: OperatorChannel | None = None,
                      t_offset: float | None = None) -> FlightResult:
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

    A resumed flight (the journal has earlier runs) appends to the flight's logs, this run's
    clock shifted by ``t_offset`` (None: just after the earlier runs' records), so the
    summary, coverage and plots are of every run. Once the flight is complete and its summary
    written the journal is marked finished: a new start is a new flight.
    """
    svc = wire(plan=plan, mission=mission, vehicle=vehicle, hw=hw, journal=journal,
               flight_dir=flight_dir, cfg=cfg, resume_event=resume_event, operator=operator,
               t_offset=t_offset)
    tasks: list[asyncio.Task[None]] = []
    try:
        await start_tasks(svc, tasks, progress)
        outcome = await fly_sorties(svc, tasks, between_sorties, max_sorties)
    finally:
        await shut_down(svc, tasks)
    summary = write_report(svc, outcome, contact_writer=contact_writer,
                           contact_source=contact_source, meta=meta)
    if summary.get("completed"):
        journal.mark_finished()
    return FlightResult(summary, outcome.result, svc.current[0])
