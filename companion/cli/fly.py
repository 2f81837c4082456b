"""``panelsweep fly MISSION.yaml``: fly a mission and clean its panels.

With ``--sim`` the simulated autopilot and machine (sim_bridge) run in the same process on the
lockstep virtual-time loop, so the whole mission flies faster than real time; without it the
service connects to a real autopilot (``--connect``) and drives the real hardware.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["print_summary", "register"]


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
    p.add_argument("--law", choices=("dynamic", "static", "off"), default="dynamic",
                   help="slider set-point law (dynamic while hovering over a panel, static "
                        "elsewhere; off = no compensation)")
    p.add_argument("--connect", metavar="URL", default=None,
                   help="autopilot link, e.g. serial:///dev/serial0:921600, udpin://0.0.0.0:14550"
                        ", tcp://127.0.0.1:5760 (default with --sim: a loopback UDP port)")
    p.add_argument("--hardware", choices=("pi", "sim"), default=None,
                   help="machine backend (default: sim with --sim, pi otherwise)")
    p.add_argument("--hardware-config", metavar="TOML", default=None,
                   help="pin map for --hardware pi")
    p.add_argument("--takeoff-alt", type=float, metavar="M", default=None,
                   help="arm and take off to M metres first (sim and test flights)")
    p.add_argument("--auto-resume", action="store_true",
                   help="resume by itself when the pilot hands control back")
    p.add_argument("--end", choices=("rtl", "land"), default="rtl",
                   help="what to do after the last panel (default rtl)")
    p.add_argument("--on-device-fault", choices=("continue", "land"), default="continue",
                   help="after a slider fault aborts a panel: go on with the next or land")
    p.add_argument("--rate", type=float, default=50.0, metavar="HZ",
                   help="control loop rate (default 50 Hz)")
    p.add_argument("--summary", metavar="OUT.json", default=None,
                   help="also write the summary JSON here")
    p.add_argument("--flight-dir", metavar="DIR", default=None,
                   help="where the logs go (default flights/<mission>-<time>)")
    p.add_argument("--journal", metavar="PATH", default=None,
                   help="progress journal (default: in the flight dir with --sim, else "
                        "~/.local/state/panelsweep/<mission>.journal.json)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing journal")
    p.add_argument("--gps-error-m", type=float, default=0.02, metavar="X",
                   help="--sim: GPS position error of the simulated vehicle (default 0.02 m, "
                        "RTK grade; 2 m is plain GPS, which the supervisor refuses to clean on)")
    p.add_argument("--fault", action="append", default=[], metavar="T:KIND[:ARG]",
                   help="--sim: inject a fault at simulated time T s (e.g. 120:slider_jam, "
                        "90:pilot_mode_change:LOITER, 60:low_battery); repeatable")
    p.add_argument("--seed", type=int, default=0, help="--sim: random seed of the simulator")
    p.add_argument("--quiet", action="store_true", help="no live progress display")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from companion.service import FlyConfig, fly

    cfg = FlyConfig.from_args(args)
    summary = fly(cfg)
    print_summary(summary)
    if args.summary:
        Path(args.summary).write_text(json.dumps(summary, indent=1) + "\n")
    return 0 if summary.get("completed", True) else 1


def print_summary(summary: dict[str, Any]) -> None:
    """The flight summary as a rich table (per panel) and a few overall lines."""
    from rich.console import Console
    from rich.table import Table

    con = Console()
    tab = Table(title=f"panelsweep: {summary.get('mission', '')}  "
                      f"(law {summary.get('law', '?')}, {summary.get('flavor', '')})")
    for col in ("panel", "status", "cleaned", "strokes", "max e_θ°", "rms e_θ°", "max CoG %",
                "mean CoG %", "time s", "energy kJ"):
        tab.add_column(col, justify="right" if col not in ("panel", "status") else "left")
    for p in summary.get("panels", []):
        status = p["status"] + (f" ({p['reason']})" if p.get("reason") else "")
        tab.add_row(p["id"], status, f"{p['cleaned_fraction'] * 100:.1f}%",
                    f"{p.get('strokes_done', 0)}/{p.get('strokes_planned', 0)}",
                    f"{p['max_pitch_err_deg']:.2f}", f"{p['rms_pitch_err_deg']:.2f}",
                    f"{p['max_cog_shift_pct']:.2f}", f"{p['mean_cog_shift_pct']:.2f}",
                    f"{p['duration_s']:.0f}", f"{p['energy_j'] / 1000:.1f}")
    con.print(tab)
    faults = summary.get("faults") or {}
    con.print(f"panels cleaned {summary.get('panels_cleaned', 0)}, skipped "
              f"{summary.get('panels_skipped', 0)}"
              + "".join(f"; {k}: {v}" for k, v in (summary.get("skipped") or {}).items()))
    con.print("faults: " + (", ".join(f"{k} x{v}" for k, v in faults.items()) or "none"))
    if "flight_time_s" in summary:
        con.print(f"flight {summary['flight_time_s']:.0f} s (simulated), cleaning "
                  f"{summary.get('cleaning_time_s', 0):.0f} s, energy "
                  f"{summary.get('energy_j', 0) / 1000:.1f} kJ, RMS pitch error "
                  f"{summary.get('rms_pitch_err_deg', 0):.3f} deg")
    if summary.get("flight_dir"):
        con.print(f"logs and plots: {summary['flight_dir']}")
