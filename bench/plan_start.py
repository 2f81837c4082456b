"""CPU of one ``panelsweep plan MISSION`` process (what every ``plan`` and ``fly`` pays before its
first panel: imports, the airframe, the planner's W_c field, the plan) with the field's disk
cache (mission/fieldcache.py) off, cold (an empty cache directory: the field is built and
stored) and warm (loaded), side by side in one run, in fresh processes, alternating.

CPU is each child's user + system time (``getrusage(RUSAGE_CHILDREN)``), so the load of a shared
machine changes it much less than the wall time (both printed, with the load average).

    python bench/plan_start.py [MISSION.yaml] [--rounds 3] [--quick] [--json OUT]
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
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["main", "measure"]

MODES = ("off", "cold", "warm")


def measure(mission: Path, mode: str, cache: Path) -> tuple[float, float]:
    """(CPU s, wall s) of one fresh ``python -m companion plan MISSION`` with the cache
    ``mode``: off (PANELSWEEP_CACHE_DIR empty), cold (``cache`` emptied first), warm (as left)."""
    if mode == "cold":
        for p in (cache / "workspace-field").glob("*.npz"):
            p.unlink()
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "PANELSWEEP_CACHE_DIR": "" if mode == "off" else str(cache)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "companion", "plan", str(mission)], cwd=ROOT,
                       env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"plan_start: plan {mission} exited {r.returncode}: "
                         f"{r.stderr.strip().splitlines()[-1:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mission", nargs="?", type=Path, default=ROOT / "examples" / "rooftop-3.yaml")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one round")
    ap.add_argument("--json", type=Path, default=None, metavar="OUT")
    a = ap.parse_args(argv)
    rounds = 1 if a.quick else max(1, a.rounds)
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    wall: dict[str, list[float]] = {m: [] for m in MODES}
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-plan-start-") as d:
        for _ in range(rounds):
            for m in MODES:      # cold before warm in every round: warm reads cold's entry
                c, w = measure(a.mission, m, Path(d))
                cpu[m].append(c)
                wall[m].append(w)
    med = {m: sorted(v)[len(v) // 2] for m, v in cpu.items()}
    res: dict[str, Any] = {
        "mission": str(a.mission), "rounds": rounds,
        "cpu_s": {m: round(med[m], 3) for m in MODES},
        "wall_s": {m: round(sorted(v)[len(v) // 2], 3) for m, v in wall.items()},
        "warm_vs_off_cpu": round(med["warm"] / med["off"], 3),
        "saved_cpu_s": round(med["off"] - med["warm"], 3),
        "load_avg": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
                   f"{platform.python_version()}"}
    print(f"panelsweep plan {a.mission.name}: median of {rounds} fresh process(es) each")
    for m in MODES:
        print(f"  cache {m:<4}  CPU {res['cpu_s'][m]:6.2f} s   wall {res['wall_s'][m]:6.2f} s")
    print(f"  warm / off CPU {res['warm_vs_off_cpu']:.2f}x ({res['saved_cpu_s']:.2f} s saved a "
          f"process); load {res['load_avg'][0]} -> {res['load_avg'][1]}; {res['machine']}")
    if a.json is not None:
        a.json.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
