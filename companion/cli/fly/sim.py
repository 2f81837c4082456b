"""``fly --sim``: the simulated world, autopilot and machine in this process, the service
driving them over MAVLink on the lockstep loop; faults injected at their simulated times."""

from __future__ import annotations

from typing import Any

from companion.cli.fly.battery import _swap_battery
from companion.cli.fly.config import (
    FlyConfig,
    _open_flight,
    _report_if_all_done,
    _run_offset,
    _service_config,
    parse_machine_error,
    parse_sim_params,
)
from companion.cli.fly.progress import _progress_task
from companion.cli.fly.wiring import _altitude_check, _connect, _ground_control, _operator, _Stop


async def _fly_sim(cfg: FlyConfig, mission: Any, plan: Any, show: bool,
                   world_hook: Any, faults: list[Any],
                   link_kw: dict[str, Any] | None = None) -> dict[str, Any]:
    import asyncio

    import numpy as np

    from companion.flightdir import ContactStream
    from companion.service import AutopilotVehicle, run_service
    from mission.geodesy import ned_to_geodetic
    from sim_bridge.server import start_sim
    from sim_bridge.sim_hw import sim_hardware
    from sim_bridge.world import World

    if cfg.takeoff_alt is None:  # nobody else arms a simulated vehicle: take off to transit
        cfg.takeoff_alt = float(plan.transit_alt_m)
    # the simulated machine may differ from the model; the companion keeps mission.airframe
    # (a bad preset is refused before the flight directory or its journal exist)
    err = parse_machine_error(cfg)
    flight_dir, journal = _open_flight(cfg, mission, plan)
    done = _report_if_all_done(cfg, mission, plan, flight_dir, journal, "sim")
    if done is not None:
        return done
    t_offset = _run_offset(journal, flight_dir)
    # home a few metres from the mission origin, so the frame mapping is really exercised
    lat, lon, alt = ned_to_geodetic(np.array([-3.0, -2.0, 0.0]), tuple(mission.origin))
    kw: dict[str, Any] = {"gps_error_m": cfg.gps_error_m, "seed": cfg.seed,
                          "origin": (float(lat), float(lon), float(alt))}
    if cfg.wind_ned is not None:
        kw["wind"] = cfg.wind_ned
    kw["machine_error"] = err
    world = World.from_mission(mission, home_alt_amsl_m=cfg.sim_home_alt_m, **kw)
    # the brush contact on disk as it happens: a stroke journalled as done has its contact
    # there too, whenever the process is killed (the summary of a resumed flight needs it)
    contact = ContactStream(world.arm, flight_dir / "contact.csv", append=journal.runs > 1,
                            t_offset=t_offset)
    journal.before_save.append(contact.flush)
    if world_hook is not None:
        world_hook(world)
    loop = asyncio.get_running_loop()
    for spec in faults:
        loop.call_at(spec.t, _inject, world, spec)
    channel = _operator(cfg, mission, flight_dir)
    stop = _Stop(channel, cfg.end)
    link_kw = link_kw or {}
    async with start_sim(cfg.flavor, endpoints=cfg.sim_endpoints or ["udpin:127.0.0.1:0"],
                         world=world, params=parse_sim_params(cfg),
                         signing_key=link_kw.get("signing_key")) as sim:
        port = sim.endpoints[0].address[1]
        link, ap, ground = await _connect(f"udpout://127.0.0.1:{port}", flight_dir, cfg.flavor,
                                          **link_kw)
        gc = _ground_control(cfg, link, ground, channel)
        stop.install()
        vehicle = AutopilotVehicle(ap, tuple(mission.origin),
                                   rotors=mission.airframe.hexacopter.rotors, ground=ground,
                               arm_length_m=mission.airframe.hexacopter.arm_length_m)
        await vehicle.start()
        hw = sim_hardware(world)

        async def swap_battery() -> bool:
            # the operator's pack change, on the ground and disarmed: a full pack in the
            # world, then the autopilot rebooted over MAVLink as the power cycle does (its
            # latched battery failsafe and consumed charge cleared, its EKF and streams
            # starting over); the companion waits for it to be back and ready
            return await _swap_battery(ap, ground, world.swap_battery)

        _altitude_check(cfg, ap, vehicle, mission)
        try:
            limit = (cfg.max_sim_s if cfg.max_sim_s is not None
                     else 1800.0 + 3.0 * float(plan.duration_s))
            res = await _bounded(limit, run_service(
                plan=plan, mission=mission, vehicle=vehicle, hw=hw, journal=journal,
                flight_dir=flight_dir, cfg=_service_config(cfg, mission.airframe),
                contact_writer=contact.flush,
                contact_source="sim",
                meta={"flavor": cfg.flavor, "sim": True, "gps_error_m": cfg.gps_error_m,
                      "seed": cfg.seed, "sim_energy_j": None,
                      "machine_error": list(err.names),
                      "motor_witness": vehicle.motor_witness_info()},
                progress=_progress_task(plan, sim=True) if show else None,
                between_sorties=swap_battery,
                max_sorties=cfg.sorties if cfg.sorties is not None else 10**6,
                operator=channel, t_offset=t_offset))
        finally:
            stop.remove()
            await gc.close()
            await vehicle.close()
            await ap.close()
            await ground.close()
            await link.close()
        s = res.summary
        if any(p.pose_uncertainty is not None for p in mission.panels):
            s["alignment"] = _alignment_vs_truth(mission, world, flight_dir)
            import json
            (flight_dir / "alignment.json").write_text(json.dumps(s["alignment"], indent=1))
        s["sim_energy_j"] = round(float(world.vehicle.state.energy_j), 1)
        s["sim_time_s"] = round(float(world.t), 2)
        stop.mark(s)
        return s


def _alignment_vs_truth(mission: Any, world: Any, flight_dir: Any) -> list[dict[str, Any]]:
    """Issue 17's per-panel report: each scan's estimate vs the mission's pose and, the world
    knowing where the panels really are, vs the truth (in the mission's frame: the world's
    panel moved back by the offset the world put the mission's panel at)."""
    import numpy as np

    from companion.align import truth_report
    from companion.summary import read_events
    from mission.geodesy import origin_amsl
    from sim_bridge.world import panels_from_mission

    m_origin = origin_amsl(tuple(mission.origin), mission.altitude_ref, world.origin[2])
    placed = {p.id: p for p in panels_from_mission(mission, world.origin, m_origin)}
    truth = {}
    for mp in mission.panels:
        wp = next((p for p in world.panels if p.id == str(mp.id)), None)
        if wp is None or str(mp.id) not in placed:
            continue
        shift = np.asarray(placed[str(mp.id)].corner_ned) - np.asarray(mp.corner_ned_m)
        truth[str(mp.id)] = (np.asarray(wp.corner_ned) - shift, wp.azimuth_rad, wp.tilt_rad,
                             wp.width_m, wp.length_m)
    return truth_report(read_events(flight_dir / "events.jsonl"), truth)


def _inject(world: Any, spec: Any) -> None:
    """Inject ``spec`` (checked beforehand) into the simulated world; should the world still
    refuse it, one log line says so (never an event-loop traceback mid-flight)."""
    import logging

    try:
        spec.inject(world.faults)
    except (ValueError, RuntimeError, AttributeError) as exc:
        logging.getLogger(__name__).error("--fault %s at %.1f s not injected: %s", spec.kind,
                                          spec.t, exc)


async def _bounded(limit_s: float, aw: Any) -> Any:
    """A simulated flight that has not ended after ``limit_s`` simulated seconds is stopped
    (the service cleans up on cancellation) and reported: it can only be a stuck mission."""
    import asyncio

    from mission.errors import PanelsweepError

    try:
        return await asyncio.wait_for(aw, limit_s)
    except TimeoutError:
        raise PanelsweepError(f"--sim: the flight did not end within {limit_s:.0f} s of "
                              "simulated time (see the flight dir's events.jsonl)") from None
