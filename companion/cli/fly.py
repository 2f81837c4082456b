"""``panelsweep fly MISSION.yaml``: fly a mission and clean its panels.

With ``--sim`` the simulated autopilot and machine (sim_bridge) run in the same process on the
lockstep virtual-time loop, so the whole mission flies faster than real time; without it the
service connects to a real autopilot (``--connect``) and drives the real hardware.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.cli._args import add_airframe_path_flag, finite, whole
from companion.laws import LAWS, law_names

__all__ = [
    "EXIT_ALL_CLEANED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL_ERROR",
    "EXIT_NONE_CLEANED",
    "EXIT_SOME_NOT_CLEANED",
    "FlyConfig",
    "exit_code",
    "fly_mission",
    "parse_faults",
    "print_summary",
    "progress_line",
    "reboot_autopilot",
    "refuse_nothing_to_clean",
    "register",
]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fly", help="fly a mission: clean every panel (--sim: against the built-in simulator)",
        description="Fly MISSION.yaml: transit to each panel, clean its strokes with the CoG "
                    "compensation closed on the measured pitch, return. Progress is journalled "
                    "after every stroke, so a restarted service resumes where it stopped.")
    p.add_argument("mission", metavar="MISSION.yaml")
    p.add_argument("--sim", action="store_true",
                   help="run against the built-in simulated autopilot and machine (lockstep)")
    p.add_argument("--flavor", choices=("arducopter", "px4"), default="arducopter")
    p.add_argument("--law", choices=law_names(), default="dynamic",
                   help="slider set-point law: " + "; ".join(f"{n}: {c.help}"
                                                              for n, c in LAWS.items()))
    p.add_argument("--connect", metavar="URL", default=None,
                   help="autopilot link, e.g. serial:///dev/serial0:921600, udpin://0.0.0.0:14550"
                        ", tcp://127.0.0.1:5760 (default with --sim: a loopback UDP port)")
    p.add_argument("--hardware", choices=("pi", "sim"), default=None,
                   help="machine backend (default: sim with --sim, pi otherwise)")
    p.add_argument("--hardware-config", metavar="TOML", default=None,
                   help="pin map for --hardware pi")
    p.add_argument("--physics-for-ardupilot", metavar="[HOST][:PORT]", nargs="?",
                   const="127.0.0.1:9002", default=None,
                   help="with --hardware sim and --connect to an ArduPilot SITL started with "
                        "--model JSON: this process serves the coupled plant (vehicle, arm, "
                        "slider, brush contact) as SITL's physics on UDP HOST:PORT (default "
                        "127.0.0.1:9002), so ArduPilot flies the machine the companion drives")
    p.add_argument("--takeoff-alt", type=finite("--takeoff-alt", positive=True),
                   metavar="M", default=None,
                   help="arm and take off to M metres first (sim and test flights)")
    p.add_argument("--auto-resume", action="store_true",
                   help="resume by itself when the pilot hands control back")
    p.add_argument("--end", choices=("rtl", "land"), default="rtl",
                   help="what to do after the last panel (default rtl)")
    p.add_argument("--on-device-fault", choices=("rtl", "land", "continue"), default="rtl",
                   help="after a slider fault aborted a panel and stays: end the cleaning with "
                        "RTL (default) or LAND; continue = go on with the next panel anyway")
    p.add_argument("--rate", type=finite("--rate", positive=True), default=50.0, metavar="HZ",
                   help="control loop rate (default 50 Hz)")
    p.add_argument("--summary", metavar="OUT.json", default=None,
                   help="also write the summary JSON here")
    p.add_argument("--flight-dir", metavar="DIR", default=None,
                   help="where the logs go (default flights/<mission stem>-<time>; the stem is the "
                        "name's safe letters and a hash of it)")
    p.add_argument("--journal", metavar="PATH", default=None,
                   help="progress journal (default: in the flight dir with --sim, else "
                        "~/.local/state/panelsweep/<mission stem>.journal.json)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing journal")
    p.add_argument("--gps-error-m", type=finite("--gps-error-m", nonnegative=True),
                   default=0.02, metavar="X",
                   help="--sim: GPS position error of the simulated vehicle (default 0.02 m, "
                        "RTK grade; 2 m is plain GPS, which the supervisor refuses to clean on)")
    p.add_argument("--fault", action="append", default=[], metavar="T:KIND[:ARG]",
                   help="--sim: inject a fault at simulated time T s (e.g. 120:slider_jam, "
                        "90:pilot_mode_change:LOITER, 60:low_battery); repeatable")
    p.add_argument("--panels", default="", metavar="ID[,ID...]",
                   help="fly only these panels of the mission (default: all)")
    p.add_argument("--seed", type=int, default=0, help="--sim: random seed of the simulator")
    p.add_argument("--sorties", type=whole("--sorties"), default=None, metavar="N",
                   help="--sim: up to N sorties (default: as many as the mission needs, while "
                        "each one cleans something): after a low-battery RTL the simulated pack "
                        "is swapped on the ground and the mission resumes from the journal")
    p.add_argument("--max-tilt-deg", type=finite("--max-tilt-deg", positive=True),
                   default=15.0, metavar="DEG",
                   help="supervisor: tilt bound with the arm out (default 15)")
    p.add_argument("--max-position-error",
                   type=finite("--max-position-error", positive=True), default=0.25, metavar="M",
                   help="supervisor: position error bound near a panel (default 0.25 m)")
    p.add_argument("--max-below-home", type=finite("--max-below-home", nonnegative=True),
                   default=10.0, metavar="M",
                   help="altitude check before arming: refuse panels more than M m below the "
                        "autopilot's home (default 10)")
    p.add_argument("--max-above-home", type=finite("--max-above-home", positive=True),
                   default=60.0, metavar="M",
                   help="altitude check before arming: refuse panel tops or a transit height "
                        "more than M m above the autopilot's home (default 60)")
    p.add_argument("--sim-home-alt", type=finite("--sim-home-alt"), default=None, metavar="M",
                   help="--sim: the simulated vehicle's home at M m AMSL instead of the "
                        "mission origin's altitude (a home that disagrees with the mission)")
    p.add_argument("--quiet", action="store_true", help="no live progress display")
    add_airframe_path_flag(p)
    p.add_argument("--connect-timeout", type=finite("--connect-timeout", positive=True),
                   default=30.0, metavar="S",
                   help="wait this long for the autopilot's heartbeat (default 30 s)")
    p.add_argument("--gcs-sysid", type=whole("--gcs-sysid"), action="append", default=None,
                   metavar="N", help="a ground station system id the companion obeys "
                                     "(repeatable; default 255, QGroundControl's and MAVProxy's)")
    p.add_argument("--params", metavar="JSON", default=None,
                   help="the companion's parameters set from the ground station (default: "
                        "params.json in the flight dir with --sim, else in "
                        "~/.local/state/panelsweep/)")
    p.add_argument("--signing-key", metavar="FILE", default=None,
                   help="MAVLink 2 signing with this 32-byte key file (raw or 64 hex digits, "
                        "mode 0600): every frame out signed, unsigned or wrongly signed frames "
                        "in dropped and counted (--sim: the simulated autopilot enforces it too)")
    p.add_argument("--autopilot-sysid", type=whole("--autopilot-sysid"), default=None,
                   metavar="N", help="the autopilot's MAVLink system id (default: the first "
                   "heartbeat with an autopilot type locks the link onto its sender)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    cfg = FlyConfig.from_args(args)
    summary = fly_mission(cfg)
    if args.summary:   # first: a summary the terminal cannot show is still written
        Path(args.summary).write_text(json.dumps(summary, indent=1) + "\n")
    print_summary(summary)
    if summary.get("stopped_by"):
        import signal

        return 128 + int(signal.Signals[summary["stopped_by"]])   # 143 SIGTERM, 130 SIGINT
    return exit_code(summary)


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
    flavor: str = "arducopter"
    law: str = "dynamic"
    connect: str | None = None
    hardware: str | None = None
    hardware_config: str | None = None
    physics_for_ardupilot: str | None = None
    takeoff_alt: float | None = None
    auto_resume: bool = False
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

    @classmethod
    def from_args(cls, a: argparse.Namespace) -> FlyConfig:
        return cls(mission=a.mission, sim=a.sim, flavor=a.flavor, law=a.law, connect=a.connect,
                   hardware=a.hardware, hardware_config=a.hardware_config,
                   physics_for_ardupilot=a.physics_for_ardupilot,
                   takeoff_alt=a.takeoff_alt, auto_resume=a.auto_resume, end=a.end,
                   on_device_fault=a.on_device_fault, rate=a.rate, flight_dir=a.flight_dir,
                   journal=a.journal, fresh=a.fresh, gps_error_m=a.gps_error_m,
                   faults=list(a.fault), seed=a.seed, quiet=a.quiet, sorties=a.sorties,
                   max_tilt_deg=a.max_tilt_deg, max_position_error_m=a.max_position_error,
                   panels=tuple(x.strip() for x in a.panels.split(",") if x.strip()),
                   allow_airframe_path=a.allow_airframe_path,
                   gcs_sysids=tuple(a.gcs_sysid or (255,)), params=a.params,
                   connect_timeout_s=a.connect_timeout, signing_key=a.signing_key,
                   autopilot_sysid=a.autopilot_sysid,
                   max_below_home_m=a.max_below_home, max_above_home_m=a.max_above_home,
                   sim_home_alt_m=a.sim_home_alt)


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


def _inject(world: Any, spec: Any) -> None:
    """Inject ``spec`` (checked beforehand) into the simulated world; should the world still
    refuse it, one log line says so (never an event-loop traceback mid-flight)."""
    import logging

    try:
        spec.inject(world.faults)
    except (ValueError, RuntimeError, AttributeError) as exc:
        logging.getLogger(__name__).error("--fault %s at %.1f s not injected: %s", spec.kind,
                                          spec.t, exc)


def _flight_dir(cfg: FlyConfig, mission_name: str) -> Path:
    import time

    from companion.naming import file_stem

    if cfg.flight_dir:
        return Path(cfg.flight_dir)
    stamp = time.strftime("%Y%m%d-%H%M%S")  # a name for people, not a clock for the loop
    # the name is a label, never a path (issue 13): '../x', '/etc', NUL, 10^4 characters
    return Path("flights") / f"{file_stem(mission_name)}-{stamp}"


def _journal_path(cfg: FlyConfig, flight_dir: Path, mission_name: str) -> Path:
    import os

    from companion.naming import file_stem

    if cfg.journal:
        return Path(cfg.journal)
    if cfg.sim:
        return flight_dir / "journal.json"
    state = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local" / "state"))
    return state / "panelsweep" / f"{file_stem(mission_name)}.journal.json"


def _operator(cfg: FlyConfig, mission: Any, flight_dir: Path) -> Any:
    """The operator channel with the companion's parameters (companion.params): defaults from
    this run's settings, values the ground station set before from ``params.json``."""
    from companion.gcs import OperatorChannel
    from companion.params import ParamStore, default_params, default_state_dir

    b = mission.airframe.brush
    deepest = (b.mount_preload_n / b.contact_stiffness_n_m + b.mount_travel_m if b.compliant
               else b.contact_force_n / b.contact_stiffness_n_m)
    path = Path(cfg.params) if cfg.params else (
        flight_dir / "params.json" if cfg.sim else default_state_dir() / "params.json")
    store = ParamStore(default_params(b.nominal_press_m, deepest, max_tilt_deg=cfg.max_tilt_deg,
                                      max_position_error_m=cfg.max_position_error_m,
                                      auto_resume=cfg.auto_resume), path)
    return OperatorChannel(store)


def _ground_control(cfg: FlyConfig, link: Any, ground: Any, channel: Any) -> Any:
    """Commands and parameters from the allowed ground stations (companion.gcs), started."""
    from companion.gcs import GroundControl

    gc = GroundControl(link, channel.state, channel.queue, allowed_systems=cfg.gcs_sysids,
                       params=channel.params, notify=lambda text, sev: ground.statustext(text, sev))
    gc.start()
    return gc


class _Stop:
    """SIGTERM (systemd's stop) and SIGINT (Ctrl-C) end the flight like the operator's abort:
    brush off, arm stowed, then the ``--end`` action; the summary is written, marked
    incomplete. A second signal cancels at once (the service still leaves the machine safe)."""

    def __init__(self, channel: Any, how: str):
        self.channel = channel
        self.how = how
        self.signal: int | None = None
        self._task: Any = None

    def install(self) -> None:
        import asyncio
        import signal

        loop = asyncio.get_running_loop()
        self._task = asyncio.current_task()
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                loop.add_signal_handler(sig, self._on_signal, sig)
            except (NotImplementedError, RuntimeError, ValueError):
                pass

    def remove(self) -> None:
        import asyncio
        import signal

        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                loop.remove_signal_handler(sig)
            except (NotImplementedError, RuntimeError, ValueError):
                pass

    def _on_signal(self, sig: int) -> None:
        import asyncio
        import signal
        import sys

        from companion.gcs import OperatorCommand, Request

        name = signal.Signals(sig).name
        if self.signal is not None:
            sys.stderr.write(f"panelsweep: {name} again: stopping now\n")
            if self._task is not None:
                self._task.cancel()
            return
        self.signal = sig
        sys.stderr.write(f"panelsweep: {name}: stowing the arm, then {self.how}; the summary "
                         "follows (again to stop at once)\n")
        self.channel.queue.put_nowait(OperatorCommand(
            Request.ABORT, asyncio.get_running_loop().time(), (0, 0), how=self.how,
            reason=f"stopped by {name}"))

    def mark(self, summary: dict[str, Any]) -> None:
        """Mark the summary (and its file) as ended by the signal."""
        import json
        import signal

        if self.signal is None:
            return
        from companion.journal import atomic_write_text

        summary["completed"] = False
        summary["incomplete"] = True
        summary["stopped_by"] = signal.Signals(self.signal).name
        if summary.get("flight_dir"):
            atomic_write_text(Path(summary["flight_dir"]) / "summary.json",
                              json.dumps(summary, indent=1) + "\n")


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

    from companion.executor import ExecutorConfig
    from companion.service import ServiceConfig
    from companion.supervisor import Limits
    from mission.airframe import load_airframe

    af = load_airframe(None) if af is None else af
    limits = Limits.for_airframe(af, max_tilt_rad=math.radians(cfg.max_tilt_deg),
                                 max_position_error_m=cfg.max_position_error_m)
    return ServiceConfig(law=cfg.law, rate_hz=cfg.rate, limits=limits, executor=ExecutorConfig(
        takeoff_alt_m=cfg.takeoff_alt, auto_resume=cfg.auto_resume, end_action=cfg.end,
        on_device_fault=cfg.on_device_fault))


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


async def _connect(url: str, flight_dir: Path, flavor: str | None,
                   timeout_s: float = 30.0, **link_kw: Any) -> tuple[Any, Any, Any]:
    from companion.link import MavLink
    from companion.telemetry import GroundStation
    from companion.vehicle import Autopilot

    link = await MavLink.connect(url, tlog=flight_dir / "flight.tlog",
                                 wait_heartbeat_s=timeout_s, **link_kw)
    ground = GroundStation(link)
    ground.start()
    ap = Autopilot(link, flavor=flavor, notify=lambda text, sev: ground.statustext(text, sev))
    await ap.start(timeout=timeout_s)
    return link, ap, ground


async def _countdown(url: str, total_s: float, every_s: float = 5.0) -> None:
    """Tell the operator at once what the service waits for, and how long is left."""
    import asyncio
    import sys

    sys.stderr.write(f"panelsweep: waiting for the autopilot's heartbeat on {url} "
                     f"({total_s:.0f} s)\n")
    sys.stderr.flush()
    left = total_s
    while left > every_s:
        await asyncio.sleep(every_s)
        left -= every_s
        sys.stderr.write(f"panelsweep: still waiting for {url}: {left:.0f} s left\n")
        sys.stderr.flush()


async def _fly_sim(cfg: FlyConfig, mission: Any, plan: Any, show: bool,
                   world_hook: Any, faults: list[Any],
                   link_kw: dict[str, Any] | None = None) -> dict[str, Any]:
    import asyncio

    import numpy as np

    from companion.journal import Journal
    from companion.service import AutopilotVehicle, run_service
    from mission.geodesy import ned_to_geodetic
    from sim_bridge.server import start_sim
    from sim_bridge.sim_hw import sim_hardware
    from sim_bridge.world import World

    if cfg.takeoff_alt is None:  # nobody else arms a simulated vehicle: take off to transit
        cfg.takeoff_alt = float(plan.transit_alt_m)
    flight_dir = _flight_dir(cfg, mission.name)
    flight_dir.mkdir(parents=True, exist_ok=True)
    journal = Journal.open(_journal_path(cfg, flight_dir, mission.name), plan, mission.name,
                           fresh=cfg.fresh)
    # home a few metres from the mission origin, so the frame mapping is really exercised
    lat, lon, alt = ned_to_geodetic(np.array([-3.0, -2.0, 0.0]), tuple(mission.origin))
    kw: dict[str, Any] = {"gps_error_m": cfg.gps_error_m, "seed": cfg.seed,
                          "origin": (float(lat), float(lon), float(alt))}
    if cfg.wind_ned is not None:
        kw["wind"] = cfg.wind_ned
    world = World.from_mission(mission, home_alt_amsl_m=cfg.sim_home_alt_m, **kw)
    if world_hook is not None:
        world_hook(world)
    loop = asyncio.get_running_loop()
    for spec in faults:
        loop.call_at(spec.t, _inject, world, spec)
    channel = _operator(cfg, mission, flight_dir)
    stop = _Stop(channel, cfg.end)
    link_kw = link_kw or {}
    async with start_sim(cfg.flavor, endpoints=cfg.sim_endpoints or ["udpin:127.0.0.1:0"],
                         world=world, signing_key=link_kw.get("signing_key")) as sim:
        port = sim.endpoints[0].address[1]
        link, ap, ground = await _connect(f"udpout://127.0.0.1:{port}", flight_dir, cfg.flavor,
                                          **link_kw)
        gc = _ground_control(cfg, link, ground, channel)
        stop.install()
        vehicle = AutopilotVehicle(ap, tuple(mission.origin),
                                   rotors=mission.airframe.hexacopter.rotors, ground=ground)
        await vehicle.start()
        hw = sim_hardware(world)

        def contact(path: Path) -> None:
            _write_sim_contact(world, path)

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
                contact_writer=contact,
                contact_source="sim",
                meta={"flavor": cfg.flavor, "sim": True, "gps_error_m": cfg.gps_error_m,
                      "seed": cfg.seed, "sim_energy_j": None},
                progress=_progress_task(plan, sim=True) if show else None,
                between_sorties=swap_battery,
                max_sorties=cfg.sorties if cfg.sorties is not None else 10**6,
                operator=channel))
        finally:
            stop.remove()
            await gc.close()
            await vehicle.close()
            await ap.close()
            await ground.close()
            await link.close()
        s = res.summary
        s["sim_energy_j"] = round(float(world.vehicle.state.energy_j), 1)
        s["sim_time_s"] = round(float(world.t), 2)
        stop.mark(s)
        return s


async def _swap_battery(ap: Any, ground: Any, fit_pack: Any, *,
                        disarm_timeout_s: float = 30.0) -> bool:
    """Between sorties: wait until the vehicle is disarmed (it has landed), ``fit_pack()`` (the
    fresh pack; raises RuntimeError when refused), reboot the autopilot and wait until it is
    back and ready. False (with a STATUSTEXT) when the swap could not be done."""
    import asyncio
    import logging

    log = logging.getLogger(__name__)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + disarm_timeout_s
    while ap.armed and loop.time() < deadline:
        await asyncio.sleep(0.25)
    try:
        if ap.armed:
            raise RuntimeError(f"still armed {disarm_timeout_s:.0f} s after the landing")
        fit_pack()
    except RuntimeError as exc:
        log.warning("battery swap: %s", exc)
        ground.statustext(f"PS battery swap refused: {exc}"[:50], 4)
        return False
    await reboot_autopilot(ap)
    ground.statustext("PS battery swapped, autopilot ready", 6)
    return True


async def reboot_autopilot(ap: Any, *, boot_timeout_s: float = 30.0,
                           ready_timeout_s: float = 120.0) -> float:
    """Reboot the autopilot (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, param1 = 1) and wait until the
    new boot is ready to fly; returns the loop time (s) of its first heartbeat.

    A reboot forgets everything in RAM, so the companion cannot trust what it knew: it waits
    for the heartbeat to stop (the ACK comes before the reboot) and to come back, asks for
    its message intervals again (a rebooted autopilot streams nothing it was not asked for),
    and waits for telemetry newer than the boot: battery, GPS, home (set again once the EKF
    has a position) and, on ArduCopter, the EKF's absolute position (EKF_STATUS_REPORT), PX4 a
    global position. ``ap``: a :class:`companion.vehicle.Autopilot`. Raises PanelsweepError
    when the autopilot refuses, does not go down, or is not back and ready in time.
    """
    import asyncio

    from pymavlink.dialects.v20 import ardupilotmega as mav

    from companion.link import CommandError
    from mission.errors import PanelsweepError

    loop = asyncio.get_running_loop()
    try:
        await ap.link.command_long(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, [1, 0, 0, 0, 0, 0, 0],
                                   timeout=1.0, retries=2)
    except CommandError as exc:
        raise PanelsweepError(f"autopilot reboot refused: {exc}") from None
    # down: no heartbeat for two periods; then back: a heartbeat after that
    deadline = loop.time() + boot_timeout_s
    while ap.heartbeat_t is not None and loop.time() - ap.heartbeat_t < 2.5:
        if loop.time() > deadline:
            raise PanelsweepError("autopilot reboot: it acknowledged but never went down "
                                  f"(heartbeat for {boot_timeout_s:.0f} s)")
        await asyncio.sleep(0.1)
    t_down = loop.time()
    while ap.heartbeat_t is None or ap.heartbeat_t <= t_down:
        if loop.time() > deadline:
            raise PanelsweepError(f"autopilot reboot: no heartbeat {boot_timeout_s:.0f} s "
                                  "after the reboot command")
        await asyncio.sleep(0.1)
    t_boot = float(ap.heartbeat_t)
    await ap.request_message_intervals()
    names = ["battery", "gps", "home"] + (["ekf"] if str(ap.flavor) == "arducopter"
                                          else ["global_position"])

    def stale() -> list[str]:
        tm = ap.telemetry
        out = [n for n in names if getattr(tm, n) is None or getattr(tm, n).t < t_boot]
        if "ekf" not in out and "ekf" in names and not tm.ekf.pos_horiz_abs:
            out.append("ekf")
        return out

    deadline = loop.time() + ready_timeout_s
    next_ask = loop.time()
    while missing := stale():
        if loop.time() > deadline:
            raise PanelsweepError(f"autopilot reboot: not ready {ready_timeout_s:.0f} s after "
                                  f"the boot (waiting for {', '.join(missing)})")
        if "home" in missing and loop.time() >= next_ask:
            next_ask = loop.time() + 2.0   # home is sent once set; ask too, it may be lost
            try:
                await ap.link.command_long(mav.MAV_CMD_REQUEST_MESSAGE,
                                           [mav.MAVLINK_MSG_ID_HOME_POSITION], timeout=1.0,
                                           retries=0)
            except CommandError:
                pass
        await asyncio.sleep(0.25)
    return t_boot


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


def _write_sim_contact(world: Any, path: Path) -> None:
    """The simulated brush contact record -> contact.csv (force 0 where the brush was not
    spinning: only brushing counts as cleaning)."""
    import csv

    from companion.summary import CONTACT_COLUMNS

    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CONTACT_COLUMNS)
        for pid in world.arm.contact_panels():
            cp = world.arm.contact_path(pid)
            force = cp["force"] * (cp["duty"] > 0)
            for t, x, u, fn in zip(cp["t"], cp["x_s"], cp["y_s"], force):
                w.writerow([f"{t:.3f}", pid, f"{x:.4f}", f"{u:.4f}", f"{fn:.3f}"])


async def _fly_real(cfg: FlyConfig, mission: Any, plan: Any, show: bool,
                    link_kw: dict[str, Any] | None = None) -> dict[str, Any]:
    import asyncio
    import signal

    from companion.journal import Journal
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
    flight_dir = _flight_dir(cfg, mission.name)
    created = not flight_dir.exists()   # removed again if the autopilot never answers
    flight_dir.mkdir(parents=True, exist_ok=True)
    journal = Journal.open(_journal_path(cfg, flight_dir, mission.name), plan, mission.name,
                           fresh=cfg.fresh)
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
        if created:  # nothing flew: no flight directory left behind
            import shutil

            shutil.rmtree(flight_dir, ignore_errors=True)
        raise
    finally:
        waiting.cancel()
    vehicle = AutopilotVehicle(ap, tuple(mission.origin),
                               rotors=mission.airframe.hexacopter.rotors, ground=ground)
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
                                contact_writer=None if physics is None else (
                                    lambda path: _write_sim_contact(physics.world, path)),
                                contact_source="estimate" if physics is None else "sim",
                                meta={"flavor": cfg.flavor, "sim": False,
                                      "physics": "ardupilot-json" if physics else None},
                                progress=_progress_task(plan) if show else None,
                                resume_event=resume, operator=channel)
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


def _altitude_check(cfg: FlyConfig, ap: Any, vehicle: Any, mission: Any) -> None:
    """Before arming: the mission's altitudes against the autopilot's home, and the run-time
    set-point floor (companion.altitude), run by the vehicle once it is ready (the executor's
    wait, before any take-off); AltitudeRefused ends the run with exit 2, the service leaving
    the machine safe on its way out."""
    import functools

    from companion.altitude import preflight_altitudes

    vehicle.before_arming = functools.partial(
        preflight_altitudes, ap, vehicle, mission, max_below_home_m=cfg.max_below_home_m,
        max_above_home_m=cfg.max_above_home_m)


def _progress_task(plan: Any, sim: bool = False) -> Any:
    """A coroutine factory for run_service: on a terminal a rich live display; through a pipe
    or into the journal (systemd) one line per phase change and per stroke done
    (:func:`progress_line`), so the log tells what happened when."""
    import sys

    if not sys.stdout.isatty():
        return _progress_lines(sim)

    async def run(cur: list[Any], arm: Any) -> None:
        import asyncio
        import math

        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn


        prog = Progress(TextColumn("{task.description}"), BarColumn(),
                        TextColumn("{task.completed}/{task.total}"),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                        refresh_per_second=4)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with prog:
            st = cur[0].status
            panels = prog.add_task("panels", total=max(1, st.panels_total), info="")
            strokes = prog.add_task("strokes", total=max(1, st.strokes_total), info="")
            sorties = _SortieCounter()
            while True:
                ex = cur[0]
                st = ex.status
                s = arm.snap
                pitch = math.degrees(s.pitch) if s.pitch is not None else float("nan")
                n = sorties.of(ex)
                prog.update(panels, total=max(1, st.panels_total), completed=_panels_over(ex),
                            info=f"sortie {n}: {_phase_label(ex)}")
                clock = "sim" if sim else "flight"
                prog.update(strokes, total=max(1, st.strokes_total), completed=st.strokes_done,
                            info=f"stroke {st.stroke or '-'}  pitch {pitch:+.2f} deg  slider "
                                 f"{s.d_c * 100:.1f} cm  law {s.law}  "
                                 f"{clock} t={loop.time() - t0:.0f}s")
                await asyncio.sleep(0.5)

    return run


class _SortieCounter:
    """Sortie number of an executor (run_service makes one per sortie)."""

    def __init__(self) -> None:
        self._seen: list[int] = []

    def of(self, ex: Any) -> int:
        if not self._seen or self._seen[-1] != id(ex):
            self._seen.append(id(ex))
        return len(self._seen)


def _panels_over(ex: Any) -> int:
    """Panels finished (any status) in this run: the journal's across sorties and this
    executor's own (a new sortie's executor starts empty)."""
    over = set(ex.journal.panels) | {k for k, v in ex.result.panel_status.items()
                                     if v.get("status") != "pending"}
    return len(over)


def _phase_label(ex: Any) -> str:
    """'panel R2 (clean)', 'takeoff', or, once a sortie has landed after a low-battery RTL with
    strokes left, 'landed: battery swap'."""
    st = ex.status
    phase = str(st.phase)
    if phase == "done" and ex.result.ended_by == "rtl" and not ex.result.completed:
        return "landed: battery swap"
    if st.panel and phase not in ("wait_vehicle", "takeoff", "return", "done"):
        from companion.naming import shown  # a panel id from a file: printable, bounded

        return f"panel {shown(st.panel)} ({phase})"
    return phase


def progress_line(*, sortie: int, label: str, panels_over: int, panels_total: int,
                  strokes_done: int, strokes_total: int, stroke: str, t_loop: float,
                  t_wall: float, sim: bool, pitch_deg: float, slider_cm: float) -> str:
    """One non-terminal progress line; simulated and wall time labelled as such."""
    clock = f"sim {t_loop:.1f} s, wall {t_wall:.1f} s" if sim else f"flight {t_loop:.1f} s"
    return (f"[{clock}] sortie {sortie}: {label}; panels {panels_over}/{panels_total}, "
            f"strokes {strokes_done}/{strokes_total}"
            + (f" (stroke {stroke})" if stroke else "")
            + f"; pitch {pitch_deg:+.2f} deg, slider {slider_cm:.1f} cm")


def _progress_lines(sim: bool) -> Any:
    async def run(cur: list[Any], arm: Any) -> None:
        import asyncio
        import math
        import sys
        import time

        loop = asyncio.get_running_loop()
        t0, w0 = loop.time(), time.monotonic()
        sorties = _SortieCounter()
        last: tuple[Any, ...] | None = None
        while True:
            ex = cur[0]
            st = ex.status
            n = sorties.of(ex)
            label = _phase_label(ex)
            key = (n, label, st.strokes_done)
            if key != last:
                last = key
                s = arm.snap
                sys.stdout.write(progress_line(
                    sortie=n, label=label, panels_over=_panels_over(ex),
                    panels_total=st.panels_total, strokes_done=st.strokes_done,
                    strokes_total=st.strokes_total, stroke=st.stroke,
                    t_loop=loop.time() - t0, t_wall=time.monotonic() - w0, sim=sim,
                    pitch_deg=math.degrees(s.pitch) if s.pitch is not None else math.nan,
                    slider_cm=s.d_c * 100) + "\n")
                sys.stdout.flush()
            await asyncio.sleep(0.2)

    return run


def print_summary(summary: dict[str, Any]) -> None:
    """The flight summary as a rich table (per panel) and a few overall lines."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from companion.naming import shown

    con = Console()
    # two-line headers and no outer edge: the table fits an 80-column terminal; every text
    # from a file (mission name, panel ids, reasons) is escaped: it is not markup
    tab = Table(title=f"panelsweep: {shown(summary.get('mission', ''))}  "
                      f"(law {shown(summary.get('law', '?'))}, "
                      f"{shown(summary.get('flavor', ''))})",
                box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for col in ("panel", "status", "clean\n%", "stroke", "e_θmax\n°", "e_θrms\n°",
                "CoGmax\n%Lx*", "CoGavg\n%Lx*", "time\ns", "energy\nkJ"):
        tab.add_column(col, justify="right" if col not in ("panel", "status") else "left",
                       no_wrap=True)
    reasons: dict[str, list[str]] = {}   # reason -> panel ids: each reason printed once
    for p in summary.get("panels", []):
        if p.get("reason"):
            reasons.setdefault(shown(p["reason"], 400), []).append(shown(p["id"]))
        tab.add_row(shown(p["id"]), shown(p["status"]), f"{p['cleaned_fraction'] * 100:.1f}",
                    f"{p.get('strokes_done', 0)}/{p.get('strokes_planned', 0)}",
                    f"{p['max_pitch_err_deg']:.2f}", f"{p['rms_pitch_err_deg']:.2f}",
                    f"{p['max_cog_shift_pct']:.2f}", f"{p['mean_cog_shift_pct']:.2f}",
                    f"{p['duration_s']:.0f}", f"{p['energy_j'] / 1000:.1f}")
    con.print(tab)
    for reason, ids in reasons.items():
        con.print(f"{', '.join(ids)}: {reason}")
    faults = summary.get("faults") or {}
    panels = summary.get("panels", [])
    by_status: dict[str, int] = {}
    for p in panels:   # the words of the table's status column, counted
        st = shown(p["status"])
        by_status[st] = by_status.get(st, 0) + 1
    con.print(f"panels: {', '.join(f'{n} {st}' for st, n in by_status.items()) or 'none'}"
              f" (of {len(panels)})")
    con.print("faults: " + (", ".join(f"{shown(k)} x{shown(v)}" for k, v in faults.items())
                            or "none"))
    if "flight_time_s" in summary:
        clock = "simulated" if summary.get("sim") else "wall clock"
        over = summary.get("pitch_err_over", "brushing")
        pitch = ("no panel reached" if over == "none" else
                 f"{summary.get('rms_pitch_err_deg', 0):.3f} deg RMS, "
                 f"{summary.get('max_pitch_err_deg', 0):.2f} max "
                 f"({'while brushing' if over == 'brushing' else 'at the panels'})")
        con.print(f"flight {summary['flight_time_s']:.0f} s ({clock}), cleaning "
                  f"{summary.get('cleaning_time_s', 0):.0f} s, energy "
                  f"{summary.get('energy_j', 0) / 1000:.1f} kJ")
        con.print(f"pitch error {pitch}")
        by = summary.get("time_by_phase_s") or {}
        if "plan_duration_s" in summary and by:
            # the plan's estimate is one sortie of strokes, steps and transits: say where the
            # flown time went so the two can be compared
            parts = " + ".join(f"{v:.0f} {k}" for k, v in
                               sorted(by.items(), key=lambda kv: -kv[1]))
            con.print(f"time: planned {summary['plan_duration_s']:.0f} s (one sortie, no "
                      f"waits); flown {summary['flight_time_s']:.0f} s in "
                      f"{summary.get('sorties', 1)} sortie(s) = {parts}")
    if summary.get("flight_dir"):
        con.print(f"logs and plots: {shown(summary['flight_dir'], 400)}")
