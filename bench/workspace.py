"""Benchmark: a 1000 x 1000 grid of q_a through FK + CoG + static law + constraints (A1-A3, W_c,
high torque), vectorised, against the same function called per point in a Python loop.

The loop is timed on a random subsample and extrapolated per point to the full grid (stated in
the output); both paths run in this one process, and the subsample's masks are checked equal.

    /work/venv/bin/python bench/workspace.py [--n 1000] [--sample 3000] [--airframe f550]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mission.airframe import load_airframe
from mission.workspace import config_grid, workspace_masks

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the timings and the speed-up ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="grid size per axis (default 1000)")
    ap.add_argument("--sample", type=int, default=3000, help="points timed in the loop")
    ap.add_argument("--airframe", default="f550")
    ap.add_argument("--repeat", type=int, default=3, help="vectorised runs (best is taken)")
    ap.add_argument("--quick", action="store_true", help="300 x 300 grid, 500 points, one run")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.sample, args.repeat = 300, 500, 1
    af = load_airframe(args.airframe)
    q = config_grid(af, args.n)
    flat = q.reshape(-1, 2)
    total = flat.shape[0]

    best = float("inf")
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        m = workspace_masks(af, q)
        best = min(best, time.perf_counter() - t0)
    wc = m.Wc.reshape(-1)

    rng = np.random.default_rng(0)
    idx = rng.choice(total, size=min(args.sample, total), replace=False)
    t0 = time.perf_counter()
    loop_wc = [bool(workspace_masks(af, flat[i]).Wc) for i in idx]
    t_loop = time.perf_counter() - t0
    per_point = t_loop / len(idx)
    t_loop_full = per_point * total
    agree = bool(np.array_equal(np.array(loop_wc), wc[idx]))

    print(f"airframe {af.name}: {args.n} x {args.n} = {total:,} configurations "
          f"(FK, CoG, static law, A1, A2, A3, W_c, J^T F torques)")
    print(f"vectorised : {best:8.3f} s   ({best / total * 1e6:.3f} us/point, best of "
          f"{args.repeat})")
    print(f"python loop: {t_loop_full:8.1f} s   (extrapolated: {per_point * 1e6:.1f} us/point "
          f"measured on {len(idx):,} random points in {t_loop:.2f} s)")
    print(f"ratio      : {t_loop_full / best:8.0f} x   (loop / vectorised)")
    print(f"subsample W_c masks agree: {agree}; W_c holds {wc.mean() * 100:.1f} % of the grid")
    return 0 if agree else 1


if __name__ == "__main__":
    raise SystemExit(main())
