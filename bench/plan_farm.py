"""Plan a generated 10,000-panel solar farm; panels/s batched vs one panel at a time.

    /work/venv/bin/python bench/plan_farm.py [--panels 10000] [--scalar 40] [--quick]

The farm: blocks of rows of 60-cell modules (1.0 m x 1.7 m) on racks, south-facing ±10°, tilts
20/25/30° per block, 72-cell modules (1.0 x 2.0 m) in some blocks, terrain height varying
across the site. Batched = one ``plan_mission`` over the whole farm (chunks of 1024 panels: one
IK, one mask, one timing pass per chunk; the hover search shared by panels of the same tilt and
length). Scalar = ``plan_mission`` on a one-panel mission, panel after panel, for a random
subsample of ``--scalar`` panels (stated in the output); both share the airframe's rasterised
W_c, which is built once before either is timed (its build time is printed separately).
Two farms: the rows above (panels of one block share their geometry, hence their hover search
and arm path), and the same layout with every panel different (random tilt, length, azimuth:
the worst case). Peak RSS from ``resource.getrusage``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mission.loader import mission_from_dict
from mission.planner import plan_mission, workspace_field

__all__ = ["farm", "main", "rss_mb", "run", "varied"]

def farm(n: int, seed: int = 0) -> dict:
    """A mission dict of ``n`` panels laid out in blocks of 20 rows x 25 panels."""
    rng = np.random.default_rng(seed)
    panels = []
    per_row, rows_per_block = 25, 20
    k = 0
    block = 0
    while k < n:
        bx, by = (block % 5) * 30.0, (block // 5) * 60.0
        tilt = (20.0, 25.0, 30.0)[block % 3]
        L = 2.0 if block % 4 == 3 else 1.7
        az = 180.0 + (block % 5 - 2) * 5.0
        for r in range(rows_per_block):
            for c in range(per_row):
                if k >= n:
                    break
                e, no = bx + c * 1.02, by + r * 3.0
                up = 0.6 + 0.002 * e + 0.001 * no + rng.normal(0, 0.01)
                panels.append({"id": f"B{block:02d}R{r:02d}C{c:02d}",
                               "corner": {"east_m": e, "north_m": no, "up_m": round(up, 3)},
                               "azimuth_deg": az, "tilt_deg": tilt, "width_m": 1.0,
                               "length_m": L})
                k += 1
        block += 1
    return {"name": f"farm-{n}", "altitude_ref": "amsl",
            "origin": {"lat": 24.40, "lon": 54.50, "alt_m": 20.0},
            "cleaning": {"transit_alt_m": 8.0}, "panels": panels}


def varied(data: dict, seed: int = 2) -> dict:
    """The same layout with every panel different: tilt 10-40°, length 1.5-2.1 m, azimuth
    150-210° drawn at random (no two panels share a hover search or an arm path)."""
    rng = np.random.default_rng(seed)
    out = []
    for p in data["panels"]:
        out.append({**p, "tilt_deg": float(rng.uniform(10, 40)),
                    "length_m": float(rng.uniform(1.5, 2.1)),
                    "azimuth_deg": float(rng.uniform(150, 210))})
    return {**data, "name": data["name"] + "-varied", "panels": out}


def rss_mb() -> float:
    """Peak resident set size of this process so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(data: dict, n_scalar: int) -> None:
    """Plan the farm ``data`` batched and ``n_scalar`` of its panels one at a time; print
    panels/s of each, their ratio and the peak RSS."""
    t0 = time.perf_counter()
    m = mission_from_dict(data, source="generated")
    t_load = time.perf_counter() - t0
    print(f"{data['name']}: {len(m.panels)} panels, validated in {t_load:.2f} s")
    t0 = time.perf_counter()
    plan = plan_mission(m)
    t_batch = time.perf_counter() - t0
    n_ok = sum(p.feasible for p in plan.panels)
    strokes = sum(p.n_strokes for p in plan.panels)
    segs = sum(len(p.segments) for p in plan.panels)
    print(f"  batched: {len(plan.panels)} panels ({n_ok} feasible, {segs} segments, {strokes} "
          f"strokes, route of {len(plan.route)}) in {t_batch:.2f} s = "
          f"{len(plan.panels) / t_batch:.0f} panels/s; peak RSS {rss_mb():.0f} MB; "
          f"predicted mission {plan.duration_s / 3600:.0f} h")
    rng = np.random.default_rng(1)
    idx = rng.choice(len(m.panels), size=min(n_scalar, len(m.panels)), replace=False)
    t0 = time.perf_counter()
    for i in idx:
        one = mission_from_dict({**data, "panels": [data["panels"][i]]}, source="generated")
        p1 = plan_mission(one).panels[0]
        ref = plan.panel(p1.id)
        assert p1.n_strokes == ref.n_strokes and p1.feasible == ref.feasible
        if p1.feasible:
            assert np.array_equal(p1.strokes[0].q_a, ref.strokes[0].q_a)
    t_scalar = (time.perf_counter() - t0) / len(idx)
    per_batch = t_batch / len(plan.panels)
    print(f"  scalar path (one plan_mission call per panel, incl. its validation) on a random "
          f"subsample of {len(idx)} panels: {t_scalar * 1000:.1f} ms/panel = "
          f"{1 / t_scalar:.0f} panels/s")
    print(f"  ratio batched/scalar throughput: {t_scalar / per_batch:.1f}x "
          f"(identical plans checked on the subsample)")
    del plan


def main() -> None:
    """Command line: ``--panels N`` farm size, ``--scalar K`` panels planned one at a time."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--panels", type=int, default=10_000)
    ap.add_argument("--scalar", type=int, default=40, help="subsample planned one at a time")
    ap.add_argument("--no-varied", action="store_true", help="skip the all-different farm")
    ap.add_argument("--quick", action="store_true",
                    help="1,000 panels, 10 planned one at a time, the rows farm only")
    args = ap.parse_args()
    if args.quick:
        args.panels, args.scalar, args.no_varied = 1000, 10, True

    data = farm(args.panels)
    m = mission_from_dict({**data, "panels": data["panels"][:1]})
    t0 = time.perf_counter()
    workspace_field(m.airframe, m.cleaning.cog_bounds_m)
    print(f"W_c raster of {m.airframe.name} built once in {time.perf_counter() - t0:.2f} s "
          f"(shared by both paths); RSS {rss_mb():.0f} MB")
    run(data, args.scalar)
    if not args.no_varied:
        run(varied(data), args.scalar)
    print(f"peak RSS {rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
