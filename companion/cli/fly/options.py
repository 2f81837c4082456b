"""``panelsweep fly``'s command line: its options and the command that runs them."""

from __future__ import annotations

import argparse

from companion.cli._args import add_airframe_path_flag, add_signing_key_option, finite, whole
from companion.cli.fly.config import FlyConfig, exit_code
from companion.cli.fly.printing import print_summary
from companion.cli.fly.run import fly_mission
from companion.laws import LAWS, law_choices

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fly", help="fly a mission: clean every panel (--sim: against the built-in simulator)",
        description="Fly MISSION.yaml: transit to each panel, clean its strokes with the CoG "
                    "compensation closed on the measured pitch, return. Progress is journalled "
                    "after every stroke, so a restarted service resumes where it stopped.")
    p.add_argument("mission", metavar="MISSION.yaml")
    p.add_argument("--sim", action="store_true",
                   help="run against the built-in simulated autopilot and machine (lockstep)")
    p.add_argument("--flavor", choices=("arducopter", "px4"), default=None,
                   help="autopilot firmware; default: --sim arducopter, --connect the one the "
                        "autopilot's HEARTBEAT names (a PX4 taken for ArduCopter never gets "
                        "ready: found against PX4 SITL)")
    p.add_argument("--law", choices=law_choices(), default="dynamic",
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
    p.add_argument("--hover-trim", choices=("auto", "on", "off"), nargs="?", const="on",
                   default="auto",
                   help="trim the hover set-point across the heading against an autopilot's "
                        "steady offset (companion/hover_trim.py; ArduCopter 4.7 SITL holds "
                        "GUIDED set-points ~25 mm off): auto (default) once a settle has held "
                        "still off the point for 5 s, on (the bare flag) after 1 s, off never")
    p.add_argument("--no-plots", action="store_true",
                   help="write the flight's files and summary without timeseries.png and "
                        "brush_paths.png (~2-4 s of CPU); `panelsweep report DIR` draws them")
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
                   help="where the logs go (default: the unfinished flight of this mission and "
                        "plan, else a new flights/<mission stem>-<time>; the stem is the name's "
                        "safe letters and a hash of it); its journal.json resumes it")
    p.add_argument("--journal", metavar="PATH", default=None,
                   help="progress journal (default: ~/.local/state/panelsweep/flights/<mission "
                        "stem>.<plan digest>[.sim].journal.json, found again by the same "
                        "mission and plan: the same command resumes an unfinished flight)")
    p.add_argument("--fresh", action="store_true",
                   help="start the mission over in a new flight (the default resumes it)")
    p.add_argument("--gps-error-m", type=finite("--gps-error-m", nonnegative=True),
                   default=0.02, metavar="X",
                   help="--sim: GPS position error of the simulated vehicle (default 0.02 m, "
                        "RTK grade; 2 m is plain GPS, which the supervisor refuses to clean on)")
    p.add_argument("--fault", action="append", default=[], metavar="T:KIND[:ARG]",
                   help="--sim: inject a fault at simulated time T s (e.g. 120:slider_jam, "
                        "90:pilot_mode_change:LOITER, 60:low_battery); repeatable")
    p.add_argument("--machine-error", action="append", default=[], metavar="NAME",
                   help="--sim: the simulated machine differs from the airframe the companion "
                        "plans with: brush+60g, rail-cog+15mm, pack-heavy, link-mass+20%%, "
                        "body-cog+8mm, wet-brush, or SECTION.KEY=VALUE / +=DELTA / *=FACTOR "
                        "(repeatable, applied in order; sim_bridge/machine_error.py)")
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
    p.add_argument("--sim-param", action="append", default=[], metavar="NAME=VALUE",
                   help="--sim: a parameter of the simulated autopilot set before it boots, "
                        "repeatable, as `panelsweep sim --param` (e.g. RTL_ALT=300: return "
                        "at 3 m instead of ArduCopter's default 15 m)")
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
    add_signing_key_option(p, "MAVLink 2 signing with this 32-byte key file (raw or 64 hex "
                              "digits, mode 0600): every frame out signed, unsigned or wrongly "
                              "signed frames in dropped and counted (--sim: the simulated "
                              "autopilot enforces it too)")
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
