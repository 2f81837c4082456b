"""Wall and CPU time of the README's first command: ``panelsweep fly --sim MISSION`` (default
``examples/rooftop-3.yaml``, the demo) in a fresh process, with the simulated time it flew.

The flight runs as the README runs it (a child process of this script's Python, from this
checkout), so the figures include start-up, planning, the flight, its logs and plots. CPU is the
child's user + system time (``getrusage(RUSAGE_CHILDREN)``); on a machine shared with other work
the wall time grows with the load and the CPU time much less, so both are printed with the load
average. ``--quick`` flies the tests' one-panel tiny mission instead (tests/helpers/flights.py).

    python bench/demo.py [MISSION.yaml] [--panels IDS] [--quick] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["main", "measure"]


def measure(mission: Path, panels: str = "", extra: Sequence[str] = ()) -> dict[str, Any]:
    """Fly ``mission`` with ``panelsweep fly --sim`` (and the options ``extra``) in a child
    process; its wall, CPU and simulated seconds, and what it cleaned."""
    with tempfile.TemporaryDirectory(prefix="bench-demo-") as d:
        summary = Path(d) / "summary.json"
        cmd = [sys.executable, "-m", "companion", "fly", "--sim", str(mission), "--quiet",
               "--flight-dir", str(Path(d) / "flight"), "--summary", str(summary)]
        if panels:
            cmd += ["--panels", panels]
        cmd += list(extra)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_STATE_HOME": str(Path(d) / "state")}
        load0 = os.getloadavg()[0]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=d, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if r.returncode != 0:
            raise SystemExit(f"bench/demo.py: the flight failed (exit {r.returncode}): "
                             f"{r.stderr[-2000:]}")
        s = json.loads(summary.read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    sim = float(s["sim_time_s"])
    return {"mission": mission.name, "panels": panels or "all",
            "sim_s": round(sim, 1), "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "rtf_wall": round(sim / wall, 2), "rtf_cpu": round(sim / cpu, 2),
            "panels_cleaned": s["panels_cleaned"],
            "cleaned": {p["id"]: p["cleaned_fraction"] for p in s["panels"]},
            "load_average": [round(load0, 1), round(os.getloadavg()[0], 1)],
            "machine": (f"{platform.machine()}, {os.cpu_count()} CPUs, Python "
                        f"{platform.python_version()}")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mission", nargs="?", type=Path, default=ROOT / "examples" / "rooftop-3.yaml")
    ap.add_argument("--panels", default="", metavar="ID[,ID...]", help="fly only these panels")
    ap.add_argument("--quick", action="store_true",
                    help="the tests' one-panel tiny mission instead of MISSION")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-demo-mission-") as d:
        mission = a.mission
        if a.quick:
            sys.path.insert(0, str(ROOT / "tests"))
            from helpers.flights import tiny_mission

            mission = tiny_mission(Path(d))
        res = measure(mission.resolve(), a.panels)
    print(f"fly --sim {res['mission']} (panels {res['panels']}): {res['sim_s'] / 60:.1f} "
          f"simulated min in {res['wall_s'] / 60:.1f} wall min, {res['cpu_s'] / 60:.1f} CPU min "
          f"(rtf_wall {res['rtf_wall']:.2f}x, rtf_cpu {res['rtf_cpu']:.2f}x); "
          f"{res['panels_cleaned']} panels cleaned")
    print(f"machine: {res['machine']}; load average {res['load_average'][0]} at the start, "
          f"{res['load_average'][1]} at the end")
    if a.json:
        a.json.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
