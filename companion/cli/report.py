"""``panelsweep report FLIGHT_DIR``: redraw a flight's plots and print its summary."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report", help="redraw the plots of a flight directory and print its summary",
        description="Redraw timeseries.png (pitch error, slider, CoG shift) and brush_paths.png "
                    "from the files a flight wrote (control.csv, contact.csv, summary.json).")
    p.add_argument("flight_dir", metavar="FLIGHT_DIR")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object {\"summary\": the flight's summary or null, "
                        "\"plots\": [PNG paths written]} on stdout and nothing else")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from mission.errors import PanelsweepError

    d = Path(args.flight_dir)
    if not (d / "control.csv").exists():
        raise PanelsweepError(f"{d}: FLIGHT_DIR = {str(d)!r}: no control.csv there "
                              "(not a flight directory)")
    from companion.plots import plot_flight

    paths = plot_flight(d)
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() \
        else None
    if args.json:
        # stdout is one JSON document and nothing else, so `report --json DIR | jq` works: the
        # plots written go into it (and the flight's summary, null when it wrote none)
        print(json.dumps({"summary": summary, "plots": [str(p) for p in paths]}, indent=1))
        return 0
    if summary is not None:
        from companion.cli.fly import print_summary

        print_summary(summary)
    for p in paths:
        print(f"wrote {p}")
    return 0
