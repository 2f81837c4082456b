"""The service's tasks started, the sortie loop, and the orderly stop.

A sortie is one executor run from take-off (or resume) to RTL / landing. After a low-battery RTL
with strokes left, ``between_sorties()`` (the simulator's battery swap) is awaited after the
landing and a new executor resumes from the journal; another sortie only while each one cleans
something (a pack that cannot finish one stroke would otherwise swap for ever).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass, field
from typing import Protocol

from companion.contracts import VehicleView
from companion.executor import MissionExecutor, MissionResult
from companion.loops import ArmController
from companion.service.tasks import supervise, telemetry
from companion.service.wiring import Service

__all__ = ["ProgressTask", "SortieOutcome", "fly_sorties", "shut_down", "start_tasks",
           "wait_landed"]


class ProgressTask(Protocol):
    """A live display (the CLI's): runs until cancelled, reading the current sortie's executor
    (``current[0]``, replaced for each sortie) and the control loop."""

    def __call__(self, current: list[MissionExecutor], arm: ArmController
                 ) -> Coroutine[None, None, None]: ...


@dataclass
class SortieOutcome:
    """How the sorties went: the last sortie's result, the strokes brushed this run (keys),
    the number of sorties flown."""

    result: MissionResult
    strokes_run: list[str] = field(default_factory=list)
    sorties: int = 0


async def start_tasks(svc: Service, tasks: list[asyncio.Task[None]],
                      progress: ProgressTask | None = None) -> None:
    """Home the slider (when asked), then start the control, supervisor, telemetry and
    progress tasks into ``tasks`` (so that :func:`shut_down` stops whatever was started)."""
    cfg = svc.cfg
    if cfg.home_slider:
        await svc.hw.slider.home()
    arm = svc.arm
    tasks.append(asyncio.create_task(arm.run(), name="control"))
    tasks.append(asyncio.create_task(
        supervise(svc.supervisor, svc.mission.airframe, lambda: arm.snap, arm, svc.vehicle,
                  svc.reactions, svc.events, 1.0 / cfg.supervisor_hz,
                  check_cog=svc.law.holds_cog,
                  executor_phase=lambda: svc.current[0].status.phase,
                  target=lambda: svc.current[0].intended_target(), published=svc.published,
                  accuracy=lambda: svc.current[0].accuracy_now()),
        name="supervisor"))
    tasks.append(asyncio.create_task(
        telemetry(lambda: arm.snap, svc.published, svc.vehicle, 1.0 / cfg.telemetry_hz),
        name="telemetry"))
    if progress is not None:
        tasks.append(asyncio.create_task(progress(svc.current, arm), name="progress"))


async def fly_sorties(svc: Service, tasks: list[asyncio.Task[None]],
                      between_sorties: Callable[[], Awaitable[bool]] | None = None,
                      max_sorties: int = 1) -> SortieOutcome:
    """Run executors, one per sortie, while the service's tasks run (module docstring). A
    service task that ends by itself is a bug: the mission stops and it is raised."""
    loop = asyncio.get_running_loop()
    plan, journal, events = svc.plan, svc.journal, svc.events
    events.write(loop.time(), "start", law=svc.cfg.law, journal=str(journal.path),
                 run=journal.runs, remaining=len(journal.remaining(plan)))
    if svc.trim_loaded or svc.trim_note != "none yet":
        events.write(loop.time(), "trim_loaded", file=str(svc.trim_file), note=svc.trim_note,
                     **svc.trim_loaded)
    strokes_run: list[str] = []
    sorties = 0
    while True:
        ex = svc.current[0]
        sorties += 1
        ex_task = asyncio.create_task(ex.run(), name="executor")
        done, _ = await asyncio.wait({ex_task, *tasks}, return_when=asyncio.FIRST_COMPLETED)
        if ex_task not in done:
            ex_task.cancel()
            bad = next(iter(done))
            try:
                await ex_task
            except (asyncio.CancelledError, Exception):
                pass
            exc = bad.exception() if not bad.cancelled() else None
            raise RuntimeError(f"service task {bad.get_name()} ended: {exc!r}") from exc
        result = ex_task.result()
        strokes_run += [str(k) for k in ex.strokes_run]
        out = SortieOutcome(result, strokes_run, sorties)
        # let the vehicle come home while the loop keeps logging (RTL / land)
        await wait_landed(svc.vehicle, timeout=svc.cfg.executor.goto_timeout_s * 2)
        svc.save_learnt()   # the next sortie (this run's or the next run's) starts with it
        if (result.completed or between_sorties is None or sorties >= max_sorties
                or result.ended_by != "rtl" or not journal.remaining(plan)
                or not ex.strokes_run):
            return out
        # another sortie (the simulator swaps the battery): resume from the journal
        events.write(loop.time(), "sortie_end", sortie=sorties, reason=result.ended_by)
        if not await between_sorties():
            return out
        while not svc.reactions.empty():
            svc.reactions.get_nowait()
        journal.runs += 1
        journal.save()
        svc.current[0] = svc.new_executor()
        events.write(loop.time(), "sortie_start", sortie=sorties + 1,
                     remaining=len(journal.remaining(plan)))


async def shut_down(svc: Service, tasks: list[asyncio.Task[None]]) -> None:
    """Stop every task (the control task's ``finally`` leaves the slider and brush off), close
    the control log, every device and the event log. Never raises."""
    loop = asyncio.get_running_loop()
    for t in tasks:
        t.cancel()
    try:
        svc.save_learnt()
    except Exception as exc:  # never raises: the report still gets written
        svc.events.write(loop.time(), "trim_save_error", error=str(exc))
    for t in tasks:
        try:
            await t
        except (asyncio.CancelledError, Exception):
            pass
    svc.log.close()
    try:
        svc.hw.close()
    except Exception as exc:
        svc.events.write(loop.time(), "hardware_close_error", error=str(exc))
    svc.events.write(loop.time(), "stop")
    svc.events.close()


async def wait_landed(vehicle: VehicleView, timeout: float) -> None:
    """Wait for the vehicle to disarm after RTL/land (bounded)."""
    loop = asyncio.get_running_loop()
    t_end = loop.time() + timeout
    while loop.time() < t_end and vehicle.link_ok:
        if vehicle.landed():
            return
        await asyncio.sleep(0.2)
