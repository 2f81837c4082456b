"""One ``panelsweep fly`` run's settings (:class:`FlyConfig`), checked and turned into what
the service, the link and the file layout need; the exit codes of the command."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "EXIT_ALL_CLEANED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL_ERROR",
    "EXIT_NONE_CLEANED",
    "EXIT_SOME_NOT_CLEANED",
    "FlyConfig",
    "exit_code",
    "parse_faults",
    "parse_machine_error",
    "parse_sim_params",
    "refuse_nothing_to_clean",
]


#: ``panelsweep fly`` exit codes (README "Exit codes"); 2 is any bad input (mission.errors)
EXIT_ALL_CLEANED = 0


EXIT_INTERNAL_ERROR = 1


EXIT_BAD_INPUT = 2


EXIT_SOME_NOT_CLEANED = 3


EXIT_NONE_CLEANED = 4


def exit_code(summary: dict[str, Any]) -> int:
    """0 when every panel the run was asked to clean is cleaned, 4 when none is, 3 otherwise
    (some skipped, aborted or partial: the summary's statuses say which and why)."""
    panels = summary.get("panels") or []
    cleaned = sum(p.get("status") == "cleaned" for p in panels)
    if panels and cleaned == len(panels):
        return EXIT_ALL_CLEANED
    return EXIT_NONE_CLEANED if cleaned == 0 else EXIT_SOME_NOT_CLEANED


@dataclass
class FlyConfig:
    """Everything one ``panelsweep fly`` run needs (SI; see the options for meanings)."""

    mission: str
    sim: bool = False
    flavor: str | None = "arducopter"   # None: the HEARTBEAT's (fly --connect)
    law: str = "dynamic"
    connect: str | None = None
    hardware: str | None = None
    hardware_config: str | None = None
    physics_for_ardupilot: str | None = None
    takeoff_alt: float | None = None
    auto_resume: bool = False
    hover_trim: str = "auto"
    end: str = "rtl"
    on_device_fault: str = "rtl"
    rate: float = 50.0
    flight_dir: str | None = None
    journal: str | None = None
    fresh: bool = False
    gps_error_m: float = 0.02
    faults: list[str] = field(default_factory=list)
    seed: int = 0
    quiet: bool = False
    wind_ned: tuple[float, float, float] | None = None
    sorties: int | None = None          # None: as many as needed (while each one progresses)
    max_sim_s: float | None = None      # None: 1800 s + 3 x the plan's duration
    max_tilt_deg: float = 15.0
    max_position_error_m: float = 0.25
    panels: tuple[str, ...] = ()
    allow_airframe_path: bool = False
    connect_timeout_s: float = 30.0
    sim_endpoints: list[str] | None = None   # --sim: the simulator's URLs (first: the companion)
    gcs_sysids: tuple[int, ...] = (255,)
    params: str | None = None
    signing_key: str | None = None        # key file; the bytes are read once, never logged
    autopilot_sysid: int | None = None
    max_below_home_m: float = 10.0       # companion.altitude.MAX_BELOW_HOME_M
    max_above_home_m: float = 60.0       # companion.altitude.MAX_ABOVE_HOME_M
    sim_home_alt_m: float | None = None  # --sim: home AMSL (None: the mission origin's)
    machine_error: tuple[str, ...] = ()  # --sim: sim_bridge.machine_error presets / overrides
    plots: bool = True                   # False (--no-plots): no PNGs (`panelsweep report` draws)
    sim_params: tuple[str, ...] = ()     # --sim: the simulated autopilot's NAME=VALUE overrides

    @classmethod
    def from_args(cls, a: argparse.Namespace) -> FlyConfig:
        return cls(mission=a.mission, sim=a.sim,
                   flavor=a.flavor or ("arducopter" if a.sim else None), law=a.law,
                   connect=a.connect,
                   hardware=a.hardware, hardware_config=a.hardware_config,
                   physics_for_ardupilot=a.physics_for_ardupilot,
                   takeoff_alt=a.takeoff_alt, auto_resume=a.auto_resume, end=a.end,
                   hover_trim=a.hover_trim, on_device_fault=a.on_device_fault, rate=a.rate,
                   flight_dir=a.flight_dir,
                   journal=a.journal, fresh=a.fresh, gps_error_m=a.gps_error_m,
                   faults=list(a.fault), seed=a.seed, quiet=a.quiet, sorties=a.sorties,
                   max_tilt_deg=a.max_tilt_deg, max_position_error_m=a.max_position_error,
                   panels=tuple(x.strip() for x in a.panels.split(",") if x.strip()),
                   allow_airframe_path=a.allow_airframe_path,
                   gcs_sysids=tuple(a.gcs_sysid or (255,)), params=a.params,
                   connect_timeout_s=a.connect_timeout, signing_key=a.signing_key,
                   autopilot_sysid=a.autopilot_sysid,
                   max_below_home_m=a.max_below_home, max_above_home_m=a.max_above_home,
                   sim_home_alt_m=a.sim_home_alt,
                   machine_error=tuple(a.machine_error or ()), plots=not a.no_plots,
                   sim_params=tuple(a.sim_param or ()))


def parse_faults(cfg: FlyConfig) -> list[Any]:
    """Every ``--fault`` of ``cfg`` as a checked :class:`sim_bridge.faults.FaultSpec`; a bad one
    (or any without ``--sim``) raises PanelsweepError before anything is planned or flown."""
    from mission.errors import PanelsweepError
    from sim_bridge.faults import parse_fault_spec

    if cfg.faults and not cfg.sim:
        raise PanelsweepError(f"--fault = {cfg.faults[0]!r}: faults are injected into the "
                              "simulator only (--sim)")
    out = []
    for spec in cfg.faults:
        try:
            out.append(parse_fault_spec(spec))
        except ValueError as exc:
            raise PanelsweepError(f"--fault {exc}") from None
    return out


def parse_sim_params(cfg: FlyConfig) -> dict[str, float]:
    """``--sim-param`` of ``cfg`` as {NAME: value} for the simulated autopilot (the firmware's
    units, as a ground station shows them); a malformed item, a name the simulated ``flavor``
    does not have, a value that is not a finite number or any item without ``--sim`` raises
    PanelsweepError before anything is planned or flown."""
    import math

    from mission.errors import PanelsweepError
    from sim_bridge.params import arducopter_params, px4_params

    if cfg.sim_params and not cfg.sim:
        raise PanelsweepError(f"--sim-param = {cfg.sim_params[0]!r}: the simulated autopilot's "
                              "parameters exist with --sim only")
    names = {p.name for p in (px4_params() if cfg.flavor == "px4" else arducopter_params())}
    out: dict[str, float] = {}
    for item in cfg.sim_params:
        name, sep, value = item.partition("=")
        name = name.strip().upper()
        if not sep or not name:
            raise PanelsweepError(f"--sim-param {item!r}: expected NAME=VALUE")
        if name not in names:
            raise PanelsweepError(f"--sim-param {item!r}: the simulated {cfg.flavor} has no "
                                  f"parameter {name}")
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise PanelsweepError(f"--sim-param {item!r}: the value {value.strip()!r} is not a "
                                  "finite number")
        out[name] = v
    return out


def parse_machine_error(cfg: FlyConfig) -> Any:
    """``--machine-error`` of ``cfg`` as a :class:`sim_bridge.machine_error.MachineError`; a bad
    spec (or any without ``--sim``) raises PanelsweepError before anything is planned."""
    from mission.errors import PanelsweepError
    from sim_bridge.machine_error import machine_error

    if cfg.machine_error and not cfg.sim:
        raise PanelsweepError(f"--machine-error = {cfg.machine_error[0]!r}: the machine error "
                              "is the simulator's (--sim); a real machine has its own")
    return machine_error(cfg.machine_error)


def refuse_nothing_to_clean(mission: Any, plan: Any) -> None:
    """Raise PanelsweepError (exit 2, before anything connects or arms) when the plan cleans
    no panel: every one is not cleanable (its reason on one line each), so a take-off would
    fly for nothing."""
    from mission.errors import PanelsweepError

    if any(p.feasible for p in plan.panels):
        return
    lines = [f"{mission.source}: panels[{i}] {p.id!r}: not cleanable: {p.reason}"
             for i, p in enumerate(plan.panels)]
    raise PanelsweepError("\n".join([*lines, f"{mission.source}: no panel can be cleaned: "
                                      "not taking off"]))


def _service_config(cfg: FlyConfig, af: Any = None) -> Any:
    import math

    from companion.executor import HOVER_TRIM_GAIN_1_S, HOVER_TRIM_HOLD_S, ExecutorConfig
    from companion.service import ServiceConfig
    from companion.supervisor import Limits
    from mission.airframe import load_airframe

    af = load_airframe(None) if af is None else af
    limits = Limits.for_airframe(af, max_tilt_rad=math.radians(cfg.max_tilt_deg),
                                 max_position_error_m=cfg.max_position_error_m)
    executor = ExecutorConfig(
        takeoff_alt_m=cfg.takeoff_alt, auto_resume=cfg.auto_resume, end_action=cfg.end,
        on_device_fault=cfg.on_device_fault,
        hover_trim_gain_1_s=0.0 if cfg.hover_trim == "off" else HOVER_TRIM_GAIN_1_S,
        hover_trim_hold_s=HOVER_TRIM_HOLD_S.get(cfg.hover_trim, 1.0))
    return ServiceConfig(law=cfg.law, rate_hz=cfg.rate, limits=limits, executor=executor,
                         plots=cfg.plots)


def _link_options(cfg: FlyConfig) -> dict[str, Any]:
    """MavLink options of ``cfg``: the signing key's bytes (file checked: 32 bytes, mode 0600;
    a bad one is exit 2 before anything runs) and the autopilot's system id."""
    out: dict[str, Any] = {}
    if cfg.signing_key is not None:
        from companion.link import load_private_signing_key

        out["signing_key"] = load_private_signing_key(cfg.signing_key)
    if cfg.autopilot_sysid is not None:
        out["target_system"] = cfg.autopilot_sysid
    return out


def _open_flight(cfg: FlyConfig, mission: Any, plan: Any) -> tuple[Path, Any]:
    """The flight this run continues (companion.flightdir: found in the state directory by
    mission identity and plan digest, or the explicit ``--flight-dir``/``--journal``), its
    directory made and its journal opened; one line on stderr says what was found."""
    from companion.flightdir import open_flight
    from companion.params import default_state_dir

    return open_flight(mission_name=mission.name, plan=plan, sim=cfg.sim,
                       state_dir=default_state_dir(), flight_dir=cfg.flight_dir,
                       journal=cfg.journal, fresh=cfg.fresh)


def _run_offset(journal: Any, flight_dir: Path) -> float:
    """This run's clock offset in the flight's logs (now: the loop's clock): a resumed flight's
    run follows the earlier runs' records (companion.summary.continued_time), a first run 0."""
    import asyncio

    from companion.summary import continued_time

    if journal.runs <= 1:
        return 0.0
    return continued_time(flight_dir, asyncio.get_running_loop().time())


def _report_if_all_done(cfg: FlyConfig, mission: Any, plan: Any, flight_dir: Path,
                        journal: Any, contact_source: str) -> dict[str, Any] | None:
    """A resumed flight whose strokes were all done already (killed after its last panel, on
    the way home, before its summary): nothing to fly, only the summary of every run to write.
    None when there is something left to fly."""
    if not journal.complete:
        return None
    from companion.service.reporting import report

    summary = report(plan, mission, journal, flight_dir, law=cfg.law,
                     contact_writer=(lambda _p: None) if contact_source == "sim" else None,
                     contact_source=contact_source,
                     meta={"flavor": cfg.flavor, "sim": cfg.sim, "flown_this_run": False},
                     plots=cfg.plots)
    journal.mark_finished()
    return summary
