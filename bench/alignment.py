"""Panels whose poses are only roughly known (issue 17): scan, fit, re-plan, over seeds.

    /work/venv/bin/python bench/alignment.py [--seeds N] [--json OUT] [--missions A.yaml ...]
                                             [--quick]   (rooftop-3, one seed) [--full-scan]

For every panel of the example missions (rooftop-3, row-12 by default) and every seed, the
true panel is the mission's moved by errors drawn up to 0.3 m (position, uniform in a ball),
3° (tilt) and 5° (azimuth); the companion's side is the mission's pose with that
``pose_uncertainty``. The pipeline run on it:

1. the scan (``mission.alignment.scan_pattern``, the flight's spacing; as the scan step
   flies it with ``AlignConfig.coarse_fine`` (on; ``--full-scan``: off): the first
   sweep of each direction at twice the speed over the whole window, each placing the other
   direction's later sweeps onto the panel it saw, the later sweeps trimmed to what their
   direction's coarse one saw) through the simulator's
   VL53L1X model (``sim_bridge.rangefinder``: beam, noise, range limits, dropouts, edges, a
   ground plane 0.3 m below the lowest corner), with the vehicle's own position error during
   the scan: the rays start where the vehicle believes it is, whose error wanders as a
   first-order Gauss-Markov process (RTK: 10 mm horizontal and 15 mm vertical RMS over a
   300 s correlation time, its multipath and atmosphere; plain GPS: 0.8 m and 1.0 m over
   120 s, an EKF on GPS alone); what the scan and the cleaning share of it cancels, what
   changes between them does not. The scan's search window is the pose's uncertainty and
   twice the vehicle's horizontal RMS in quadrature (``mission.replan.prior_pose``). The
   fit's errors are against the truth as the vehicle
   sees it (moved by the mean error during the scan): the panel-relative pose that counts;
2. the fit (``estimate_panel``, ``refusal``: a refused panel counts as not cleaned);
3. the re-plan on the estimate (``mission.replan.replan_panel``: eqs 15-19, W_c);
4. the cleaned fraction: the re-planned brush footprints (W_b × d_n along each stroke, from
   A's FK of the planned q_a) laid on the TRUE panel, each stroke moved by the vehicle's
   position error at its start time less the error the scan saw. This is geometry, not a
   flown simulation: the arm's pose correction and the press control would reduce the
   along-track part.

The ``exact_poses`` case: the true pose is the mission's (the uncertainty still stated, so the
scan runs): cleaned fraction and time per panel (plan + scan) / plan, the scan's time as the
scan step budgets what it adds to the panel (``AlignConfig.budget_s``, fitted to the flights:
the sweeps, the moves between them, the climb to transit altitude after them and the descent
to the first stroke's approach point).
Prints the table and with ``--json`` writes the issue's keys; ``holder_mid_travel_fraction``
is null: this bench flies nothing (the press control runs in the flight's loop,
``companion.press.PressLoop``, and is measured per stroke by the flights of
tests/companion/test_align.py, ``holder`` events).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from companion.align import AlignConfig, scan_geometry  # noqa: E402
from companion.executor import ExecutorConfig  # noqa: E402
from mission.alignment import (  # noqa: E402
    Beam,
    estimate_panel,
    fine_samples,
    plane_errors,
    refusal,
    scan_pattern,
    sweep_extent,
    sweep_positions,
)
from mission.cog import hexacopter_centre  # noqa: E402
from mission.kinematics import forward_kinematics  # noqa: E402
from mission.loader import PoseUncertainty, load_mission  # noqa: E402
from mission.planner import plan_mission  # noqa: E402
from mission.replan import prior_pose, replan_panel  # noqa: E402
from sim_bridge.rangefinder import VL53L1X_SHORT  # noqa: E402
from sim_bridge.world import Panel as TruePanel  # noqa: E402

__all__ = ["main", "run_case"]

UNCERTAINTY = PoseUncertainty(0.3, math.radians(3), math.radians(5))
# (horizontal RMS m, vertical RMS m, correlation time s) of the vehicle's position error
GNSS = {"rtk": (0.010, 0.015, 300.0), "plain_gps": (0.8, 1.0, 120.0)}
# the scan as the flight's scan step flies it (companion.align.AlignConfig): sweeps at
# speed_m_s with a reading every 1/rate_hz, so samples speed/rate apart
_AC = AlignConfig()
RATE_HZ = _AC.rate_hz
SPACING_M = min(_AC.speed_m_s, _AC.spacing_m * _AC.rate_hz) / RATE_HZ
LINES = _AC.lines
CROSS_LINES = _AC.cross_lines
SERPENTINE = _AC.serpentine
COARSE_FINE = _AC.coarse_fine   # --full-scan turns it off
APPROACH_CLEARANCE_M = ExecutorConfig().approach_clearance_m
OFFSET_PRIOR = True     # the per-sweep offsets tied by the vehicle's expected wander


def _coarse_then_fine(prior, O, D, sw, r, ranges_of):
    """The samples a coarse-then-fine scan takes, as ``companion.align`` flies it: the first
    sweep up the slope over the whole window (``coarse_speed`` x faster: every that-many-th
    sample, ``AlignConfig.speed_up``), the sweeps across moved onto the extent it saw, the
    first of them over the whole window (coarse), the later sweeps up moved onto the extent
    across it saw; every later sweep trimmed to its direction's extent and
    ``fine_margin_m``. ``ranges_of`` (indices, origins) -> ranges: the rangefinder read again
    for moved samples. Returns (origins, ranges, keep, the flight's order of the samples)."""
    O, r = O.copy(), r.copy()
    keep = np.ones(len(O), bool)
    standoff = 1.5 * prior.position_m + 0.15      # scan_pattern's (and the flight's)
    X, U, _ = prior.axes()
    ups, crosses = list(range(LINES)), list(range(LINES, LINES + CROSS_LINES))
    height = None
    for first, across in ((ups[0], False), (crosses[0], True)):
        ii = np.flatnonzero(sw == first)
        n = np.arange(ii.size)
        # one reading per 1/rate_hz at speed_up x the speed: every that-many-th sample
        fast = _AC.speed_up(prior.width_m if across else prior.length_m, standoff)
        keep[ii] = np.floor(n / fast) != np.floor((n - 1) / fast)
        P = O + r[:, None] * D
        ext = sweep_extent(prior, P[ii[keep[ii]]], across, height_m=height)
        if ext is None:
            continue
        height = ext[2]
        mine, other = (crosses, ups) if across else (ups, crosses)
        if mine[1:]:
            keep &= fine_samples(prior, O, D, sw, mine[1:], ext, across,
                                 margin_m=_AC.fine_margin_m)
        axis, size = (X, prior.width_m) if across else (U, prior.length_m)
        planned = size * (np.arange(len(other)) + 0.5) / len(other)
        for i, (j, v) in enumerate(zip(other, sweep_positions(ext, len(other)), strict=True)):
            if across and i == 0:
                continue            # the coarse sweep up, flown already
            jj = np.flatnonzero(sw == j)
            O[jj] += (v - planned[i]) * axis
            r[jj] = ranges_of(jj, O[jj])
    flown = [ups[0], crosses[0], *ups[1:], *crosses[1:]]
    order = np.concatenate([np.flatnonzero(sw == k) for k in flown])
    return O, r, keep, order


def _scan_s(sw, O, end=None) -> float:
    """The scan's time as the scan step budgets it (``AlignConfig.budget_s``: what the
    flights fly, the sweeps, the moves between them and, through ``end``, on to the first
    stroke's approach point); a coarse sweep's samples are fewer, each still 1/rate_hz."""
    return _AC.budget_s(sw, O, end, spacing_m=SPACING_M)


def _approach(mission, pp, prior) -> np.ndarray:
    """Where the vehicle goes after the scan, in the scan's origins' frame
    (``companion.align.scan_geometry``): up to transit altitude over the first stroke's hover
    point and down to its approach point (the executor's: ``approach_clearance_m`` above it).
    An unscanned panel flies that descent too, from its transit; the scan's own descent to the
    first sweep is the one not counted."""
    seg = pp.segments[0]
    q = np.asarray(seg.strokes[0].q_a[0], float)
    standoff = 1.5 * prior.position_m + 0.15
    *_, to_vehicle = scan_geometry(mission.airframe, q, float(seg.yaw_rad), prior, standoff,
                                   _AC.mount)
    above = np.asarray(seg.strokes[0].hover_ned_m, float) - [0.0, 0.0, APPROACH_CLEARANCE_M]
    transit = above.copy()
    transit[2] = min(above[2], -float(mission.cleaning.transit_alt_m))
    return np.array([transit, above]) - to_vehicle


def _gauss_markov(rng, t: np.ndarray, case: str) -> np.ndarray:
    """The vehicle's position error (len(t), 3) at times ``t`` (s, increasing), stationary."""
    sh, sv, tau = GNSS[case]
    sig = np.array([sh, sh, sv])
    out = np.empty((len(t), 3))
    e = rng.normal(0.0, 1.0, 3) * sig
    prev = t[0]
    for i, ti in enumerate(t):
        a = math.exp(-(ti - prev) / tau)
        e = a * e + math.sqrt(1 - a * a) * rng.normal(0.0, 1.0, 3) * sig
        out[i] = e
        prev = ti
    return out
BEAM = Beam(VL53L1X_SHORT.beam_half_angle_rad, VL53L1X_SHORT.min_signal_fraction)


def _brush_ned(af, pp, st) -> np.ndarray:
    pB = forward_kinematics(af, st.q_a).brush - hexacopter_centre(af)
    yaw = pp.segments[0].yaw_rad
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return st.hover_ned_m + pB[:, :1] * fwd + pB[:, 1:] * np.array([0, 0, 1.0])


def _cleaned(mission, pp, truth: TruePanel, drift_at) -> float:
    """Share of the true panel under the brush footprints, each stroke moved by the drift."""
    af = mission.airframe
    X, U, _ = (np.asarray(a) for a in truth._axes)
    c = np.asarray(truth.corner_ned)
    W_b, d_n = mission.cleaning.brush_width_m, af.brush.d_n_m
    gx, gu = np.meshgrid(np.linspace(0, truth.width_m, 61), np.linspace(0, truth.length_m, 61))
    covered = np.zeros(gx.shape, bool)
    t = 0.0
    for st in pp.strokes:
        b = _brush_ned(af, pp, st) + drift_at(t) - c
        t += float(st.duration_s)
        x, u = b @ X, b @ U
        covered |= ((np.abs(gx - x.mean()) <= W_b / 2) & (gu >= u.min() - d_n / 2)
                    & (gu <= u.max() + d_n / 2))
    return float(covered.mean())


def run_case(mission, case: str, seeds: int, exact: bool = False) -> dict:
    """Every panel of ``mission`` × ``seeds``: the rows of the table."""
    rows = []
    gnss = "rtk" if exact else case
    plan0 = {pp.id: pp for pp in plan_mission(mission).panels}
    for panel in mission.panels:
        panel = replace(panel, pose_uncertainty=UNCERTAINTY)
        # the search window: the pose's uncertainty and the vehicle's own (2 sigma horizontal)
        prior = prior_pose(panel, 2 * GNSS["rtk" if exact else case][0])
        for seed in range(seeds):
            rng = np.random.default_rng(zlib.crc32(f"{panel.id}/{seed}/{case}".encode()))
            if exact:
                dp, dt, da = np.zeros(3), 0.0, 0.0
            else:
                v = rng.normal(size=3)
                dp = v / np.linalg.norm(v) * 0.3 * rng.uniform() ** (1 / 3)
                dt, da = math.radians(rng.uniform(-3, 3)), math.radians(rng.uniform(-5, 5))
            truth = TruePanel(str(panel.id), tuple(panel.corner_ned_m + dp),
                              (panel.azimuth_rad + da) % (2 * math.pi), panel.tilt_rad + dt,
                              panel.width_m, panel.length_m)
            O, D, sw = scan_pattern(prior, spacing_m=SPACING_M, lines=LINES,
                                    cross_lines=CROSS_LINES, serpentine=SERPENTINE)
            # the budget the scan step plans with (AlignConfig.budget_s; the move on to the
            # first approach point is added to the time once the re-plan is known)
            t_scan = _scan_s(sw, O)
            plan_s = plan0[panel.id].duration_s
            # the vehicle's position error over the scan (samples spread over its duration)
            # and over the cleaning after it, one process
            t_all = np.concatenate([np.linspace(0.0, t_scan, len(O)),
                                    t_scan + np.linspace(0.0, 1.5 * plan_s, 400)])
            pos_err = _gauss_markov(rng, t_all, gnss)
            walk = pos_err[:len(O)]
            ground = float(max(truth.corner_ned[2], panel.corner_ned_m[2])) + 0.3
            r = VL53L1X_SHORT.ranges(O - walk, D, [truth], ground, rng)   # true origins
            standoff = 1.5 * prior.position_m + 0.15
            if COARSE_FINE and _AC.coarse_for(prior.width_m, prior.length_m, standoff):
                O, r, keep, order = _coarse_then_fine(
                    prior, O, D, sw, r, lambda jj, Oj, walk=walk, D=D, truth=truth,
                    ground=ground, rng=rng: VL53L1X_SHORT.ranges(Oj - walk[jj], D[jj], [truth],
                                                                 ground, rng))
                clean_t, clean_e = t_all[len(O):] - t_scan, pos_err[len(O):]
                order = order[keep[order]]           # flown, in the order flown
                t_sc = t_all[:len(O)][order]
                O, D, sw, r, walk = O[order], D[order], sw[order], r[order], walk[order]
                t_scan = _scan_s(sw, O)
                t_all = np.concatenate([t_sc, t_scan + clean_t])
                pos_err = np.concatenate([walk, clean_e])
            # the offsets' prior: the vehicle's vertical wander over the scan's duration
            sv, tau = GNSS[gnss][1], GNSS[gnss][2]
            wander = sv * math.sqrt(2 * (1 - math.exp(-t_scan / tau))) if OFFSET_PRIOR else None
            est = estimate_panel(prior, O, D, r, sw, beam=BEAM, sweep_offset_sigma_m=wander)
            why = refusal(est, prior)
            row = {"panel": panel.id, "seed": seed, "refused": why, "scan_s": t_scan,
                   "plan_s": plan0[panel.id].duration_s}
            if why is None:
                seen = walk.mean(axis=0)           # what the fit absorbed of the error
                err = plane_errors(est, np.asarray(truth.corner_ned) + seen, truth.azimuth_rad,
                                   truth.tilt_rad, truth.width_m, truth.length_m)
                pp = replan_panel(mission, panel, est)
                row.update(offset_m=abs(err["offset_m"]), tilt_deg=err["tilt_deg"],
                           corner_m=err["corner_m"], feasible=pp.feasible)
                if pp.feasible:
                    tc, ec = t_all[len(O):] - t_scan, pos_err[len(O):]

                    def drift_at(t, tc=tc, ec=ec, seen=seen):
                        k = min(int(np.searchsorted(tc, t)), len(tc) - 1)
                        return ec[k] - seen

                    row["cleaned"] = _cleaned(mission, pp, truth, drift_at)
                    row["plan_s"] = pp.duration_s
                    row["scan_s"] = _scan_s(sw, O, _approach(mission, pp, prior))
                    if exact:   # today: the mission's own plan, no scan, the same drift
                        row["cleaned_today"] = _cleaned(
                            mission, plan0[panel.id], truth,
                            lambda t, tc=tc, ec=ec: ec[min(int(np.searchsorted(tc, t)),
                                                           len(tc) - 1)])
                else:
                    row["cleaned"] = 0.0
                    row["refused"] = pp.reason
            else:
                row["cleaned"] = 0.0
            rows.append(row)
    return {"rows": rows}


def _summary(rows: list[dict], exact: bool) -> dict:
    ok = [r for r in rows if r["refused"] is None]
    out: dict = {"min_cleaned_fraction": min(r["cleaned"] for r in rows)}
    if exact:
        out["time_per_panel_ratio"] = max((r["plan_s"] + r["scan_s"]) / r["plan_s"]
                                          for r in rows)
        return out
    out.update(max_plane_offset_err_m=max((r["offset_m"] for r in ok), default=None),
               max_tilt_err_deg=max((r["tilt_deg"] for r in ok), default=None),
               holder_mid_travel_fraction=None)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--quick", action="store_true", help="rooftop-3 only, one seed")
    ap.add_argument("--full-scan", action="store_true",
                    help="every sweep over the whole window (AlignConfig.coarse_fine off; on by "
                         "default)")
    ap.add_argument("--missions", nargs="*", type=Path,
                    default=[ROOT / "examples" / "rooftop-3.yaml",
                             ROOT / "examples" / "row-12.yaml"])
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.missions = 1, [ROOT / "examples" / "rooftop-3.yaml"]
    global COARSE_FINE
    COARSE_FINE = COARSE_FINE and not args.full_scan
    t0 = time.process_time()
    missions = [load_mission(p) for p in args.missions]
    result: dict[str, dict] = {}
    detail: dict[str, list] = {}
    for case in ("rtk", "plain_gps", "exact_poses"):
        rows = []
        for m in missions:
            rows += run_case(m, "rtk" if case == "exact_poses" else case, args.seeds,
                             exact=case == "exact_poses")["rows"]
        result[case] = _summary(rows, case == "exact_poses")
        detail[case] = rows
    print(f"{'case':12} {'panels':>6} {'refused':>7} {'min clean':>9} {'mean clean':>10} "
          f"{'max off mm':>10} {'max tilt°':>9} {'max corner mm':>13} {'time ratio':>10}")
    for case, rows in detail.items():
        ok = [r for r in rows if r["refused"] is None]
        s = result[case]

        def f(v, scale=1.0, fmt="{:.1f}"):
            return "-" if v is None else fmt.format(v * scale)

        print(f"{case:12} {len(rows):6d} {len(rows) - len(ok):7d} "
              f"{s['min_cleaned_fraction']:9.3f} "
              f"{np.mean([r['cleaned'] for r in rows]):10.3f} "
              f"{f(max((r['offset_m'] for r in ok), default=None), 1000):>10} "
              f"{f(max((r['tilt_deg'] for r in ok), default=None), 1, '{:.2f}'):>9} "
              f"{f(max((r['corner_m'] for r in ok), default=None), 1000):>13} "
              f"{f(s.get('time_per_panel_ratio'), 1, '{:.3f}'):>10}")
        for r in rows:
            if r["refused"] is not None:
                print(f"  refused {r['panel']} seed {r['seed']}: {r['refused']}")
    print(f"(cleaned = geometric footprint of the re-planned strokes on the true panel with the "
          f"vehicle's drift; holder_mid_travel_fraction: needs a flight with press control; "
          f"{time.process_time() - t0:.0f} s CPU)")
    # the targets, each with what this run reached
    rtk, ex = result["rtk"], result["exact_poses"]
    checks = [
        ("rtk: >= 98 % cleaned on every panel", rtk["min_cleaned_fraction"], 0.98, ">="),
        ("rtk: plane offset within 1 cm", rtk["max_plane_offset_err_m"], 0.01, "<="),
        ("rtk: tilt within 1 deg", rtk["max_tilt_err_deg"], 1.0, "<="),
        ("rtk: holder mid half >= 95 % of every stroke", rtk["holder_mid_travel_fraction"],
         0.95, ">="),
        ("exact poses: coverage >= today's (min)", ex["min_cleaned_fraction"],
         min(r.get("cleaned_today", 1.0) for r in detail["exact_poses"]), ">="),
        ("exact poses: time per panel within 15 %", ex["time_per_panel_ratio"], 1.15, "<="),
    ]
    for what, got, want, op in checks:
        if got is None:
            verdict = "not measured here"
        else:
            ok = got >= want if op == ">=" else got <= want
            verdict = f"{'met' if ok else 'NOT met'} ({got:.4g} {op} {want:.4g})"
        print(f"target {what:46} {verdict}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
