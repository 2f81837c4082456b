"""``fly --connect URL``: a real autopilot, the Pi's machine (or a simulated one: --hardware
sim, or the coupled plant served to ArduPilot SITL as its JSON physics)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from companion.cli.fly.config import (
    FlyConfig,
    _open_flight,
    _report_if_all_done,
    _run_offset,
    _service_config,
)
from companion.cli.fly.progress import _progress_task
from companion.cli.fly.wiring import (
    _altitude_check,
    _connect,
    _countdown,
    _ground_control,
    _operator,
    _Stop,
)


async def _fly_real(cfg: FlyConfig, mission: Any, plan: Any, show: bool,
                    link_kw: dict[str, Any] | None = None) -> dict[str, Any]:
    import asyncio
    import signal

    from companion.flightdir import ContactStream
    from companion.service import AutopilotVehicle, run_service
    from hardware.factory import open_hardware
    from hardware.interfaces import HardwareError
    from mission.errors import PanelsweepError
    from sim_bridge.sim_hw import standalone_sim_hardware

    if not cfg.connect:
        raise PanelsweepError("--connect = None: a real flight needs the autopilot link URL "
                              "(e.g. udpin://127.0.0.1:14551), or use --sim")
    backend = cfg.hardware or "pi"
    physics = None
    # the machine first: a missing library or device ends the run before anything else
    if cfg.physics_for_ardupilot is not None:
        if backend != "sim":
            raise PanelsweepError(f"--physics-for-ardupilot with --hardware {backend}: the "
                                  "simulated plant needs --hardware sim")
        from sim_bridge.ardupilot_json import parse_address, start_coupled_physics

        try:
            host, port = parse_address(cfg.physics_for_ardupilot)
            physics = await start_coupled_physics(mission, host, port)
        except (ValueError, OSError) as exc:
            raise PanelsweepError(f"--physics-for-ardupilot {cfg.physics_for_ardupilot}: "
                                  f"{exc}") from None
        hw = physics.hardware   # arm, slider, brush and IMU on the plant ArduPilot flies
    elif backend == "sim":
        hw = standalone_sim_hardware(mission.airframe)  # arm simulated, vehicle real
    else:
        try:
            hw = open_hardware(cfg.hardware_config, mission.airframe, backend="pi")
        except HardwareError as exc:
            raise HardwareError(f"--hardware {backend}: {exc} (without the machine: "
                                "--hardware sim)") from None
    created = not (cfg.flight_dir and Path(cfg.flight_dir).exists())
    flight_dir, journal = _open_flight(cfg, mission, plan)
    created = created and journal.runs == 1   # removed again if the autopilot never answers
    done = _report_if_all_done(cfg, mission, plan, flight_dir, journal,
                               "sim" if physics is not None else "estimate")
    if done is not None:
        hw.close()
        if physics is not None:
            physics.close()
        return done
    t_offset = _run_offset(journal, flight_dir)
    contact = None
    if physics is not None:   # the coupled plant's brush contact, streamed as under --sim
        contact = ContactStream(physics.world.arm, flight_dir / "contact.csv",
                                append=journal.runs > 1, t_offset=t_offset)
        journal.before_save.append(contact.flush)
    resume = asyncio.Event()
    loop = asyncio.get_running_loop()
    try:
        loop.add_signal_handler(signal.SIGUSR1, resume.set)  # operator: "resume"
    except (NotImplementedError, RuntimeError):
        pass
    waiting = asyncio.create_task(_countdown(cfg.connect, cfg.connect_timeout_s))
    try:
        link, ap, ground = await _connect(cfg.connect, flight_dir,
                                          None if cfg.flavor is None else cfg.flavor,
                                          cfg.connect_timeout_s, **(link_kw or {}))
    except BaseException:
        hw.close()   # no autopilot, no flight: leave the machine safe (run_service does later)
        if physics is not None:
            physics.close()
        if created:  # nothing flew: no flight directory (nor its new journal) left behind
            import shutil

            shutil.rmtree(flight_dir, ignore_errors=True)
            journal.path.unlink(missing_ok=True)
        raise
    finally:
        waiting.cancel()
    vehicle = AutopilotVehicle(ap, tuple(mission.origin),
                               rotors=mission.airframe.hexacopter.rotors, ground=ground,
                               arm_length_m=mission.airframe.hexacopter.arm_length_m)
    from hardware.pi.rangefinder import AutopilotRangefinder
    if isinstance(hw.rangefinder, AutopilotRangefinder):   # [rangefinder] source = autopilot
        ap.distance_listeners.append(hw.rangefinder.update)
    await vehicle.start()
    channel = _operator(cfg, mission, flight_dir)
    gc = _ground_control(cfg, link, ground, channel)
    stop = _Stop(channel, cfg.end)
    stop.install()
    _altitude_check(cfg, ap, vehicle, mission)
    try:
        res = await run_service(plan=plan, mission=mission, vehicle=vehicle, hw=hw,
                                journal=journal, flight_dir=flight_dir,
                                cfg=_service_config(cfg, mission.airframe),
                                contact_writer=None if contact is None else contact.flush,
                                contact_source="estimate" if physics is None else "sim",
                                meta={"flavor": str(ap.flavor), "sim": False,
                                      "physics": "ardupilot-json" if physics else None,
                                      "motor_witness": vehicle.motor_witness_info()},
                                progress=_progress_task(plan) if show else None,
                                resume_event=resume, operator=channel, t_offset=t_offset)
    finally:
        stop.remove()
        await gc.close()
        await vehicle.close()
        await ap.close()
        await ground.close()
        await link.close()
        if physics is not None:
            physics.close()
    stop.mark(res.summary)
    return res.summary
