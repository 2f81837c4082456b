"""Plan a generated solar farm: the CLI with and without ``--json``, batched vs per panel.

    /work/venv/bin/python bench/plan_farm.py [--panels 10000] [--scalar 40] [--quick]
        [--no-varied] [--baseline REV [--baseline-panels 200]]

The farm: blocks of rows of 60-cell modules (1.0 m x 1.7 m) on racks, south-facing ±10°, tilts
20/25/30° per block, 72-cell modules (1.0 x 2.0 m) in some blocks, terrain height varying
across the site.

1. ``panelsweep plan FARM.yaml`` and ``panelsweep plan FARM.yaml --json OUT``, each in a fresh
   process (start-up, YAML validation, planning, table, and the streamed JSON): wall and CPU
   seconds and the process's own peak RSS (``os.wait4``), printed side by side with the
   file's size per panel. Issue 12's target: 10,000 panels with ``--json`` in under 60 s and
   under 1 GB, at most 20 KB a panel (row-12's panels: tests/mission/test_plan_io.py).
   ``--baseline REV`` runs the same two commands against a git worktree of REV on
   ``--baseline-panels`` panels (REV's ``--json`` may need ~1 MB and ~6 MB of memory a panel)
   and prints them next to this tree's on as many panels.
2. In this process: batched = one ``plan_mission`` over the whole farm (chunks of 1024 panels:
   one IK, one mask, one timing pass per chunk; the hover search shared by panels of the same
   tilt and length); per panel = the planner's own path for one panel, ``plan_mission`` on a
   mission of that panel alone (its hover search, arm path, timing and route computed for it,
   nothing shared with other panels; the mission file's validation and the W_c raster, which
   both paths need once, are not in either time), on a random subsample of ``--scalar``
   panels, checked to give the batched plan's strokes. Two farms: the rows above (panels of
   one block share their geometry, hence their hover search and arm path), and the same layout
   with every panel different (random tilt, length, azimuth: the worst case).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mission.loader import mission_from_dict  # noqa: E402
from mission.planner import plan_mission, workspace_field  # noqa: E402

__all__ = ["cli_run", "farm", "main", "rss_mb", "run", "varied"]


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
    """Plan the farm ``data`` batched and ``n_scalar`` of its panels one at a time (the
    per-panel path); print panels/s of each and their ratio."""
    t0 = time.perf_counter()
    m = mission_from_dict(data, source="generated")
    t_load = time.perf_counter() - t0
    print(f"{data['name']}: {len(m.panels)} panels, validated in {t_load:.2f} s")
    t0, c0 = time.perf_counter(), time.process_time()
    plan = plan_mission(m)
    t_batch, c_batch = time.perf_counter() - t0, time.process_time() - c0
    n_ok = sum(p.feasible for p in plan.panels)
    strokes = sum(p.n_strokes for p in plan.panels)
    segs = sum(len(p.segments) for p in plan.panels)
    print(f"  batched: {len(plan.panels)} panels ({n_ok} feasible, {segs} segments, {strokes} "
          f"strokes, route of {len(plan.route)}) in {t_batch:.2f} s wall, {c_batch:.2f} s CPU "
          f"= {len(plan.panels) / c_batch:.0f} panels per CPU s; predicted mission "
          f"{plan.duration_s / 3600:.0f} h")
    rng = np.random.default_rng(1)
    idx = rng.choice(len(m.panels), size=min(n_scalar, len(m.panels)), replace=False)
    c0 = time.process_time()
    for i in idx:
        one = dataclasses.replace(m, panels=[m.panels[i]])
        p1 = plan_mission(one).panels[0]
        ref = plan.panel(p1.id)
        assert p1.n_strokes == ref.n_strokes and p1.feasible == ref.feasible
        if p1.feasible:
            assert np.array_equal(p1.strokes[0].q_a, ref.strokes[0].q_a)
    c_scalar = (time.process_time() - c0) / len(idx)
    per_batch = c_batch / len(plan.panels)
    print(f"  per panel (plan_mission on that panel alone) on a random subsample of {len(idx)} "
          f"panels: {c_scalar * 1000:.1f} ms CPU/panel = {1 / c_scalar:.0f} panels per CPU s;"
          f" batched {per_batch * 1000:.2f} ms CPU/panel")
    print(f"  ratio batched/per-panel throughput (CPU): {c_scalar / per_batch:.1f}x "
          f"(identical strokes checked on the subsample)")
    del plan


def cli_run(yaml_path: Path, json_out: Path | None, pythonpath: Path) -> dict:
    """``panelsweep plan YAML [--json OUT]`` in a fresh interpreter with ``pythonpath``: wall s,
    CPU s (user + system) and peak RSS MB of that process, the file's bytes."""
    argv = [sys.executable, "-m", "companion", "plan", str(yaml_path)]
    if json_out is not None:
        argv += ["--json", str(json_out)]
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    with tempfile.TemporaryFile() as err:   # a pipe could fill and stall the child
        t0 = time.perf_counter()
        p = subprocess.Popen(argv, cwd=pythonpath, env=env, stdout=subprocess.DEVNULL,
                             stderr=err)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(argv)} exited {p.returncode}: "
                               f"{err.read().decode()[-500:]}")
    return {"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "rss_mb": ru.ru_maxrss / 1024,
            "bytes": json_out.stat().st_size if json_out is not None else 0}


def _cli_table(label: str, n: int, rows: dict[str, dict]) -> None:
    print(f"{label}, {n} panels, one fresh process each:")
    print(f"  {'command':<34}{'wall s':>8}{'cpu s':>8}{'peak RSS MB':>13}{'file MB':>9}"
          f"{'KB/panel':>10}")
    for k, r in rows.items():
        mb = f"{r['bytes'] / 1e6:9.1f}{r['bytes'] / 1e3 / n:10.1f}" if r["bytes"] else ""
        print(f"  {k:<34}{r['wall_s']:8.1f}{r['cpu_s']:8.1f}{r['rss_mb']:13.0f}{mb}")


def _cli_pair(data: dict, d: Path, tree: Path) -> dict[str, dict]:
    y = d / f"{data['name']}.yaml"
    y.write_text(yaml.safe_dump(data, sort_keys=False))
    return {"plan": cli_run(y, None, tree),
            "plan --json": cli_run(y, d / f"{data['name']}.json", tree)}


def _baseline(rev: str, data: dict, d: Path) -> dict[str, dict]:
    wt = d / "baseline"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), rev],
                   check=True, capture_output=True)
    try:
        return _cli_pair(data, d, wt)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                       check=False, capture_output=True)


def main() -> None:
    """Command line: ``--panels N`` farm size, ``--scalar K`` panels planned one at a time,
    ``--baseline REV`` the CLI of REV side by side on ``--baseline-panels`` panels."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--panels", type=int, default=10_000)
    ap.add_argument("--scalar", type=int, default=40, help="subsample planned one at a time")
    ap.add_argument("--no-varied", action="store_true", help="skip the all-different farm")
    ap.add_argument("--no-cli", action="store_true", help="skip the CLI runs")
    ap.add_argument("--baseline", metavar="REV", help="also the CLI of this git revision")
    ap.add_argument("--baseline-panels", type=int, default=200, metavar="N")
    ap.add_argument("--quick", action="store_true",
                    help="1,000 panels, 10 planned one at a time, the rows farm only")
    args = ap.parse_args()
    if args.quick:
        args.panels, args.scalar, args.no_varied = 1000, 10, True

    data = farm(args.panels)
    if not args.no_cli:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            _cli_table("this tree", args.panels, _cli_pair(data, d, ROOT))
            if args.baseline:
                small = farm(args.baseline_panels)
                (d / "now").mkdir()
                now = _cli_pair(small, d / "now", ROOT)
                base = _baseline(args.baseline, small, d)
                _cli_table(f"baseline {args.baseline}", args.baseline_panels, base)
                _cli_table("this tree", args.baseline_panels, now)
                for k in now:
                    b, r = base[k], now[k]
                    size = (f", file {b['bytes'] / max(r['bytes'], 1):.0f}x smaller"
                            if r["bytes"] else "")
                    print(f"  {k}: {b['cpu_s'] / r['cpu_s']:.1f}x less CPU, "
                          f"{b['rss_mb'] / r['rss_mb']:.1f}x less peak memory{size}")
    m = mission_from_dict({**data, "panels": data["panels"][:1]})
    t0 = time.perf_counter()
    workspace_field(m.airframe, m.cleaning.cog_bounds_m)
    print(f"W_c raster of {m.airframe.name} built once in {time.perf_counter() - t0:.2f} s "
          f"(shared by both paths); RSS {rss_mb():.0f} MB")
    run(data, args.scalar)
    if not args.no_varied:
        run(varied(data), args.scalar)
    print(f"peak RSS of this process {rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
