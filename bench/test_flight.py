"""What one of the suite's test flights costs, and what the tests' low RTL saves: the tests'
tiny mission (tests/helpers/flights.py; default the two-stroke ``narrow`` panel) flown by
``panelsweep fly --sim`` in a child process, once with the simulated ArduCopter's default RTL
(climb to RTL_ALT 15 m, loiter RTL_LOIT_TIME 5 s over home, descend) and once with the tests'
``LOW_RTL`` (``--sim-param RTL_ALT=300 --sim-param RTL_LOIT_TIME=0``), side by side in one run:
simulated, wall and CPU seconds and their ratios. The flights are identical up to the
mission's end ("done"); the rest is the return and landing.

    nice -n 10 python bench/test_flight.py [--panels N] [--wide] [--json OUT] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from demo import measure

    from helpers.flights import low_rtl_args, tiny_mission

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--panels", type=int, default=1, help="panels of the tiny mission")
    ap.add_argument("--wide", action="store_true",
                    help="the tiny mission's full panels (5 and 3 strokes), not two-stroke ones")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    ap.add_argument("--quick", action="store_true",
                    help="as every bench takes it: this one is already the one-panel mission")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-test-flight-") as d:
        mission = tiny_mission(Path(d), a.panels, narrow=not a.wide).resolve()
        base = ["--takeoff-alt", "2", "--no-plots"]   # as tests/helpers/flights.fly flies it
        rows = {"default RTL": measure(mission, extra=base),
                "low RTL": measure(mission, extra=[*base, *low_rtl_args()])}
    print(f"tiny mission, {a.panels} panel(s), {'full' if a.wide else 'two-stroke'} panels:")
    for name, r in rows.items():
        print(f"  {name:12s} {r['sim_s']:7.1f} sim s {r['wall_s']:7.1f} wall s "
              f"{r['cpu_s']:7.1f} CPU s  cleaned {r['cleaned']}")
    d0, d1 = rows["default RTL"], rows["low RTL"]
    print(f"  low / default: sim {d1['sim_s'] / d0['sim_s']:.2f}x, "
          f"CPU {d1['cpu_s'] / d0['cpu_s']:.2f}x ({d0['cpu_s'] - d1['cpu_s']:.1f} CPU s less)")
    print(f"machine: {d0['machine']}; load average {d0['load_average'][0]} at the start, "
          f"{d1['load_average'][1]} at the end")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
