"""``panelsweep plan MISSION.yaml [--json OUT] [--plot OUT.png] [--qgc OUT.plan]``.

Validates the mission file (every problem on stderr, exit 2, nothing planned), plans it
(mission.planner) and prints a table per panel: strokes, segments, hover offsets Δp_y/Δp_z,
margin to W_c's boundary, predicted duration and max CoG shift (% of L_x*). ``--json`` writes
the full plan (``-`` for stdout), ``--plot`` a picture (route, panel strokes, and the workspace
with the brush path in the manipulator plane), ``--qgc`` a QGroundControl .plan of the route.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable
from typing import IO, TYPE_CHECKING, TypeVar

if TYPE_CHECKING:  # annotations only: --help stays fast
    from mission.loader import Mission
    from mission.plan_io import Plan
    from mission.planner import PlanOutline

T = TypeVar("T")

__all__ = ["MAX_PANEL_DETAILS", "plan_figure", "plot_plan", "register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``plan`` to the panelsweep parser."""
    from companion.cli._args import add_airframe_path_flag

    p = subparsers.add_parser(
        "plan", help="check a mission file and plan it (hover points, strokes, timing, route)",
        description="Validate MISSION.yaml, plan every panel (paper section IV-A4, eqs 15-19, "
                    "with segments for long panels and slider-limited timing) and print a "
                    "table per panel.")
    p.add_argument("mission", metavar="MISSION.yaml")
    p.add_argument("--json", metavar="OUT", help="write the plan as JSON ('-' for stdout)")
    p.add_argument("--plot", metavar="OUT.png", help="write a picture of the plan")
    p.add_argument("--qgc", metavar="OUT.plan", help="write a QGroundControl .plan of the route")
    p.add_argument("--firmware", choices=("arducopter", "px4"), default="arducopter",
                   help="firmware type written into the QGC file")
    add_airframe_path_flag(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import sys

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from companion.cli._args import check_output
    from companion.naming import shown
    from mission.loader import load_mission
    from mission.planner import PlanOutline, plan_mission, stream_plan

    check_output("--json", args.json)
    check_output("--plot", args.plot, ".png")
    check_output("--qgc", args.qgc, ".plan")
    mission = load_mission(args.mission, allow_airframe_path=args.allow_airframe_path)
    to_stdout = args.json == "-"
    out = sys.stderr if to_stdout else sys.stdout
    # a pipe or file gets a wide table rather than rich's 80-column default
    console = Console(file=out, width=None if out.isatty() else 130)
    n = len(mission.panels)
    with contextlib.ExitStack() as stack:
        progress = None
        if n > 200:
            prog = stack.enter_context(Progress(
                TextColumn("planning"), BarColumn(), MofNCompleteColumn(),
                console=Console(file=sys.stderr), transient=True))
            task = prog.add_task("plan", total=n)

            def progress(done: int, total: int) -> None:
                prog.update(task, completed=done)

        if args.plot or args.qgc:   # both draw on the whole plan
            plan = plan_mission(mission, progress=progress)
            if args.json:
                _write_json(args.json, plan.write)
            outline = PlanOutline(plan.mission, plan.airframe, plan.route, plan.waypoints,
                                  plan.duration_s, len(plan.panels),
                                  sum(p.feasible for p in plan.panels), plan.panels[:60])
        else:   # the plan streamed to its file: a farm's is never in memory whole
            plan = None
            if args.json:
                outline = _write_json(args.json, lambda f: stream_plan(mission, f, progress))
            else:
                outline = stream_plan(mission, None, progress)
    _table(console, mission, outline)
    if args.json and not to_stdout:
        console.print(f"wrote {shown(args.json)}")
    if args.qgc:
        from mission.qgc import write_qgc

        write_qgc(plan, args.qgc, args.firmware)
        console.print(f"wrote {shown(args.qgc)}")
    if args.plot:
        plot_plan(mission, plan, args.plot)
        console.print(f"wrote {shown(args.plot)}")
    return 0


def _write_json(dest: str, write: Callable[[IO[str]], T]) -> T:
    """``write(f)`` the plan's JSON to ``dest`` ('-': stdout); a file is written next to its
    place and moved there only when whole (a failed plan leaves no half-written file)."""
    import os
    import sys
    from pathlib import Path

    if dest == "-":
        return write(sys.stdout)
    path = Path(dest)
    part = path.with_name(path.name + ".part")
    try:
        with open(part, "w", encoding="utf-8") as f:
            out = write(f)
        os.replace(part, path)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    return out


def _table(console, mission, plan: PlanOutline) -> None:
    from rich.table import Table

    from companion.naming import shown

    # names, ids and reasons come from files: shown() escapes them (a '[/x]' is not markup)
    t = Table(title=f"{shown(mission.name)}: {len(plan.route)}/{plan.n_panels} panels "
                    f"planned, airframe {shown(plan.airframe)}, predicted "
                    f"{plan.duration_s / 60:.1f} min")
    for col in ("panel", "strokes", "segs", "Δp_y m", "Δp_z m", "margin mm", "tilt err°",
                "time s", "CoG %L_x*", "note"):
        t.add_column(col, justify="left" if col in ("panel", "note") else "right",
                     no_wrap=col != "note")
    rows = plan.first_panels[:60]
    for p in rows:
        if p.feasible:
            dy, dz = p.segments[0].hover_offset_m
            t.add_row(shown(p.id), str(p.n_strokes), str(len(p.segments)), f"{dy:.3f}", f"{dz:.3f}",
                      f"{p.margin_mm:.0f}", f"{p.max_tilt_error_deg:.1f}", f"{p.duration_s:.0f}",
                      f"{p.max_cog_shift_pct:.2f}", "")
        else:
            t.add_row(shown(p.id), "-", "-", "-", "-", "-", "-", "-", "-",
                      f"[red]not cleanable: {shown(p.reason, 400)}[/red]")
    console.print(t)
    if plan.n_panels > len(rows):
        bad = plan.n_panels - plan.n_feasible
        console.print(f"... {plan.n_panels - len(rows)} more panels not shown "
                      f"({bad} not cleanable in all)")


#: panels drawn in detail in plan.png; a farm's further panels are counted in a note
MAX_PANEL_DETAILS = 24


def plot_plan(mission: Mission, plan: Plan, path: str) -> None:
    """Write :func:`plan_figure` as a PNG."""
    import matplotlib.pyplot as plt

    fig = plan_figure(mission, plan)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plan_figure(mission: Mission, plan: Plan):  # -> matplotlib Figure (lazy import)
    """The plan picture: the route (top view), W_c with the brush path in the manipulator plane
    F_M (x forward, z down) for the first cleanable panel, and one detail per cleanable panel
    (up to :data:`MAX_PANEL_DETAILS`): its strokes in F_S with their direction, each stroke's
    brush footprint, and a legend."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from mission.cog import hexacopter_centre
    from mission.panels import panel_surface_ned
    from mission.planner import workspace_field

    feas = [p for p in plan.panels if p.feasible]
    shown = feas[:MAX_PANEL_DETAILS]
    ncol = max(1, min(6, len(shown)))
    nrow = math.ceil(len(shown) / ncol) if shown else 0
    fig = plt.figure(figsize=(max(12.0, 2.6 * ncol), 5.5 + 3.4 * nrow))
    gs = fig.add_gridspec(1 + nrow, 2 * ncol, height_ratios=[5.0] + [3.4] * nrow)
    # route, top view (east right, north up)
    a = fig.add_subplot(gs[0, :ncol])
    a.set_gid("route")
    for pnl in mission.panels:
        c = panel_surface_ned(pnl.corner_ned_m, pnl.azimuth_rad, pnl.tilt_rad,
                              np.array([0, pnl.width_m, pnl.width_m, 0, 0]),
                              np.array([0, 0, pnl.length_m, pnl.length_m, 0]))
        ok = plan.panel(pnl.id).feasible
        a.fill(c[:, 1], c[:, 0], color="tab:blue" if ok else "tab:red", alpha=0.35)
        if len(mission.panels) <= 60:
            a.annotate(str(pnl.id), (float(np.mean(c[:4, 1])), float(np.mean(c[:4, 0]))),
                       ha="center", va="center", fontsize=7,
                       parse_math=False)   # ids are labels, not mathtext ('$' must not crash)
    handles = [Patch(color="tab:blue", alpha=0.35, label="panel (planned)"),
               Patch(color="tab:red", alpha=0.35, label="panel (not cleanable)")]
    if plan.waypoints:
        w = np.stack([wp.ned_m for wp in plan.waypoints])
        a.plot(w[:, 1], w[:, 0], "-", color="0.3", lw=0.8)
        a.plot(0, 0, "k^")
        handles += [Line2D([], [], color="0.3", lw=0.8, label="route (transit)"),
                    Line2D([], [], color="k", marker="^", ls="", label="origin / home")]
    a.set_aspect("equal")
    a.set_xlabel("east m")
    a.set_ylabel("north m")
    a.set_title("route (top view)")
    a.legend(handles=handles, loc="best", fontsize=8)
    if not feas:
        a.text(0.5, 0.5, "no panel cleanable", ha="center", transform=a.transAxes)
        fig.tight_layout()
        return fig
    pp = feas[0]
    # manipulator plane: W_c of the kept configuration and the brush path
    a = fig.add_subplot(gs[0, ncol:])
    a.set_gid("workspace")
    fld = workspace_field(mission.airframe, mission.cleaning.cog_bounds_m)
    from mission.kinematics import IK_LABELS, forward_kinematics

    slot = [IK_LABELS[k] for k in fld.configs].index(pp.ik_config)
    pts = fld.points()
    a.contourf(pts[..., 0], pts[..., 1], fld.sdf[slot] * 1000, levels=[0, 10, 25, 50, 100, 400],
               cmap="Blues", alpha=0.8)
    a.contour(pts[..., 0], pts[..., 1], fld.sdf[slot], levels=[0], colors="k", linewidths=0.8)
    line = pp.arm_line_M
    a.plot(line[:, 0], line[:, 1], "r-", lw=2.5, label=f"brush path ({pp.id}, every stroke)")
    s0 = pp.strokes[0]
    J = mission.airframe.joint_positions
    for k, q in enumerate(s0.q_a[:: max(1, len(s0.q_a) // 4)]):
        fk = forward_kinematics(mission.airframe, q)
        el = fk.elbows
        a.plot([J[0, 0], el[0, 0], fk.tip[0], el[1, 0], J[1, 0]],
               [J[0, 1], el[0, 1], fk.tip[1], el[1, 1], J[1, 1]], "-", color="0.4", lw=0.8,
               label="arm links (stroke 1)" if k == 0 else None)
        a.plot([fk.tip[0], fk.brush[0]], [fk.tip[1], fk.brush[1]], "-", color="tab:orange",
               lw=2, label="brush" if k == 0 else None)
    hc = hexacopter_centre(mission.airframe)
    a.plot(hc[0], hc[1], "ks", label="hexacopter centre")
    a.invert_yaxis()
    a.set_aspect("equal")
    a.set_xlabel("x_M m (forward)")
    a.set_ylabel("z_M m (down)")
    a.set_title(f"W_c of {pp.id} (shade: margin mm), margin {pp.margin_mm:.0f} mm, "
                f"brush tilt ≤ {pp.max_tilt_error_deg:.0f}°", fontsize=9, parse_math=False)
    a.legend(loc="lower left", fontsize=7)
    # one detail per cleanable panel: strokes in F_S (x along the bottom edge, u up the slope)
    by_id = {str(p.id): p for p in mission.panels}
    W_b = plan.settings["brush_width_m"]
    for k, pp in enumerate(shown):
        pnl = by_id[str(pp.id)]
        a = fig.add_subplot(gs[1 + k // ncol, 2 * (k % ncol): 2 * (k % ncol) + 2])
        a.set_gid(f"panel:{pp.id}")
        a.add_patch(plt.Rectangle((0, 0), pnl.width_m, pnl.length_m, fc="lightsteelblue",
                                  ec="k", alpha=0.5))
        ca = np.cos(pnl.tilt_rad)
        for s in pp.strokes:
            x, u = s.brush_panel[:, 0], s.brush_panel[:, 1] / ca
            a.annotate("", xy=(x[-1], u[-1]), xytext=(x[0], u[0]),
                       arrowprops={"arrowstyle": "->", "lw": 0.8,
                                   "color": "tab:red" if s.direction == "up" else "tab:green"})
            a.add_patch(plt.Rectangle((x[0] - W_b / 2, min(u[0], u[-1])), W_b,
                                      abs(u[-1] - u[0]), fc="none", ec="0.5", lw=0.4, ls=":"))
        a.set_xlim(-0.05, pnl.width_m + 0.05)
        a.set_ylim(-0.1, pnl.length_m + 0.1)
        a.set_aspect("equal")
        a.tick_params(labelsize=7)
        a.set_title(f"{pp.id}: {pp.n_strokes} strokes, {len(pp.segments)} seg, "
                    f"{pp.duration_s / 60:.1f} min", fontsize=8, parse_math=False)
        if k % ncol == 0:
            a.set_ylabel("u m (up the slope)", fontsize=8)
        a.set_xlabel("x_S m", fontsize=8)
    stroke_handles = [Line2D([], [], color="tab:red", marker=">", label="up stroke (arrow: "
                             "brush direction)"),
                      Line2D([], [], color="tab:green", marker=">", label="down stroke"),
                      Patch(fc="none", ec="0.5", ls=":", label="brush footprint W_b"),
                      Patch(fc="lightsteelblue", ec="k", alpha=0.5, label="panel surface")]
    more = len(feas) - len(shown)
    fig.legend(handles=stroke_handles, loc="lower center", ncol=4, fontsize=8, frameon=False,
               title=(f"{more} more cleanable panels not drawn" if more else None),
               title_fontsize=8)
    fig.tight_layout(rect=(0, 0.05 if nrow else 0, 1, 1))
    return fig
