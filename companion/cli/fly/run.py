"""Plan a mission and fly it, on the simulator (lockstep, in this process) or against a real
autopilot: the one entry point both backends share."""

from __future__ import annotations

from typing import Any

from companion.cli.fly.config import (
    FlyConfig,
    _link_options,
    parse_faults,
    parse_machine_error,
    parse_sim_params,
    refuse_nothing_to_clean,
)
from companion.cli.fly.real import _fly_real
from companion.cli.fly.sim import _fly_sim

__all__ = ["fly_mission"]


def fly_mission(cfg: FlyConfig, *, progress: bool | None = None,
                world_hook: Any = None) -> dict[str, Any]:
    """Plan and fly ``cfg.mission``; returns the summary dict (also in the flight dir).

    With ``cfg.sim`` everything runs on the lockstep virtual-time loop in this process.
    ``world_hook(world)`` (sim only) is called once the simulated world exists (tests use it
    to inject faults at chosen moments).
    """
    from mission.loader import load_mission, select_panels
    from mission.planner import plan_mission

    if cfg.sim and cfg.physics_for_ardupilot is not None:
        from mission.errors import PanelsweepError

        raise PanelsweepError("--physics-for-ardupilot with --sim: the built-in autopilot flies "
                              "its own plant; the JSON physics is for --connect to ArduPilot "
                              "SITL (--model JSON)")
    faults = parse_faults(cfg)   # refused before anything is planned, connected or written
    parse_machine_error(cfg)
    parse_sim_params(cfg)
    link_kw = _link_options(cfg)
    mission = select_panels(load_mission(cfg.mission,
                                         allow_airframe_path=cfg.allow_airframe_path),
                            cfg.panels)
    plan = plan_mission(mission)
    refuse_nothing_to_clean(mission, plan)
    show = (not cfg.quiet) if progress is None else progress
    if cfg.sim:
        from sim_bridge.clock import run_lockstep

        return run_lockstep(_fly_sim(cfg, mission, plan, show, world_hook, faults, link_kw))
    import asyncio

    return asyncio.run(_fly_real(cfg, mission, plan, show, link_kw))
