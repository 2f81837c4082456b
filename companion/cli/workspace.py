"""``panelsweep workspace``: the constrained workspace W_c of the arm (section III-B, Figs. 8-9).

Reports the area of W (brush points over Q_a = [0, 2π)²), of the servo range A1, of A1 ∩ A2 and
of W_c = A1 ∩ A2 ∩ A3, and the forward reach (largest brush x over W_c, F_M, mm). Areas and reach
are contour figures that converge with the grid (:func:`mission.workspace.region_area`); the
output names the grid and the W_c area's change against half that grid. The forward-reach gain
of the slider is given against both baselines: the arm with no rail and no counterweight, and
the same rail with the counterweight fixed at its start (the paper's uncompensated experiment).
``--fig8`` adds the paper's comparison (no slider / L_s = 800 / 400 mm, x_M = 0 / −50 mm, each
rail's CoG at its own middle) for the airframe's arm and masses. ``--plot`` writes the workspace
and configuration-space picture.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from companion.cli._args import finite

if TYPE_CHECKING:  # heavy imports only for type checkers: --help stays fast
    import numpy as np

    from mission.airframe import Airframe
    from mission.workspace import WorkspaceMasks, WorkspaceSummary

__all__ = ["plot_workspace", "register"]


def _grid(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--grid must be an integer, got {text!r}") from None
    if not 20 <= n <= 2000:
        raise argparse.ArgumentTypeError(f"--grid must be in [20, 2000], got {n}")
    return n


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``workspace`` to the panelsweep parser."""
    p = subparsers.add_parser("workspace", help="constrained workspace: areas, reach, plot",
                              description=__doc__)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--slider-length-mm", type=finite("--slider-length-mm", True), default=None,
                   metavar="N", help="slider length L_s, mm (default: the airframe's)")
    g.add_argument("--no-slider", action="store_true",
                   help="without the CoG compensation mechanism (rail and counterweight removed)")
    p.add_argument("--x-m-mm", type=finite("--x-m-mm"), default=None, metavar="N",
                   help="x_M: hexacopter centre in F_M, mm (default: the airframe's, -50)")
    p.add_argument("--eps-mm", type=finite("--eps-mm", True), default=None, metavar="N",
                   help="allowed CoG shift ±eps, mm (default: the airframe's, 20)")
    p.add_argument("--airframe", metavar="NAME|FILE", default=None,
                   help="airframe preset name (paper-bench, f550) or TOML file (default f550)")
    p.add_argument("--grid", type=_grid, default=400, metavar="N",
                   help="N x N grids: brush points for the contour areas and reach, servo "
                        "angles for the configuration fraction (default 400; --fig8 uses at "
                        "most 300)")
    p.add_argument("--fig8", action="store_true",
                   help="also compute the paper's Fig. 8 comparison (six cases)")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="write the workspace / configuration-space plot (PNG)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=_cmd_workspace)


def _cmd_workspace(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from companion.cli._args import check_output
    from mission.airframe import load_airframe
    from mission.workspace import (
        airframe_variant,
        config_grid,
        fig8_comparison,
        fig8_gains,
        region_area,
        workspace_masks,
        workspace_summary,
    )

    check_output("--plot", args.plot, ".png")
    af = load_airframe(args.airframe)
    L_s = None if args.slider_length_mm is None else args.slider_length_mm / 1000
    x_M = None if args.x_m_mm is None else args.x_m_mm / 1000
    eps = None if args.eps_mm is None else args.eps_mm / 1000
    slider = not args.no_slider
    comp = "slider" if slider else "none"
    variant = airframe_variant(af, L_s, x_M, eps)
    err = Console(stderr=True)
    steps = 2 + (2 if slider else 0) + (10 if args.fig8 else 0) + (1 if args.plot else 0)
    with Progress(console=err, transient=True, disable=args.json) as prog:
        task = prog.add_task("workspace", total=steps)
        summary = workspace_summary(af, args.grid, L_s, x_M, eps, slider=slider)
        prog.advance(task)
        half = region_area(variant, "Wc", max(args.grid // 2, 8), compensation=comp)
        prog.advance(task)
        base: dict = {}
        if slider:
            for name in ("none", "fixed-start"):
                prog.update(task, description=f"baseline {name}")
                base[name] = workspace_summary(af, args.grid, L_s, x_M, eps, compensation=name,
                                               full=False)
                prog.advance(task)
        fig8 = None
        if args.fig8:
            prog.update(task, description="Fig. 8 cases")
            fig8 = fig8_comparison(af, min(args.grid, 300), eps=eps,
                                   progress=lambda: prog.advance(task))
        polys: tuple = ()
        if args.plot:
            prog.update(task, description="plot")
            q = config_grid(variant, min(args.grid, 500))
            masks = workspace_masks(variant, q, slider=slider)
            polys = region_area(variant, "Wc", args.grid, compensation=comp).polygons
            plot_workspace(variant, q, masks, args.plot, summary.label, slider, polys)
            prog.advance(task)
    result: dict = {"airframe": af.name, **summary.to_dict()}
    change = (abs(summary.constrained_area_m2 - half.area_m2) / summary.constrained_area_m2
              if summary.constrained_area_m2 > 0 else None)
    result["convergence"] = {"grid_n": summary.grid_n, "half_grid_n": half.grid_n,
                             "W_c_area_half_grid_m2": half.area_m2,
                             "W_c_area_relative_change": change}
    if base:
        result["baselines"] = {
            "no_slider": _baseline(base["none"], "no rail, no counterweight"),
            "fixed_start": _baseline(base["fixed-start"], "counterweight fixed at the rail's "
                                     "start (d_c = L_c/2), the paper's experiment")}
        result["gain_vs_no_slider_mm"] = summary.forward_reach_mm - base["none"].forward_reach_mm
        result["gain_vs_fixed_start_mm"] = (summary.forward_reach_mm
                                            - base["fixed-start"].forward_reach_mm)
    if fig8 is not None:
        result["fig8"] = [r.to_dict() for r in fig8]
        result["fig8_gains"] = fig8_gains(fig8)
    if args.plot:
        result["plot"] = args.plot
    if args.json:
        import json
        print(json.dumps(_nan_to_none(result)))
        return 0
    _print_tables(Console(), af.name, summary, result, fig8, args.plot)
    return 0


def _baseline(s: WorkspaceSummary, what: str) -> dict:
    return {"what": what, "forward_reach_mm": s.forward_reach_mm,
            "constrained_area_m2": s.constrained_area_m2, "config_fraction": s.config_fraction,
            "grid_n": s.grid_n}


def _nan_to_none(obj):
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_nan_to_none(v) for v in obj]
    return obj


def _mm(v: float | None) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.0f} mm"


def _print_tables(con, name: str, s: WorkspaceSummary, result: dict,
                  fig8: list[WorkspaceSummary] | None, plot: str | None) -> None:
    from rich.table import Table

    from mission.workspace import fig8_gains

    slider = "none (no compensation)" if s.slider_length_m is None else \
        f"{s.slider_length_m * 1000:.0f} mm"
    t = Table(title=f"workspace — airframe {name}, slider {slider}, x_M = {s.x_M_m * 1000:.0f} "
                    f"mm, ε = ±{s.eps_m[1] * 1000:.0f} mm", show_header=True)
    t.add_column("quantity", style="bold")
    t.add_column("value", justify="right")
    t.add_row("W: brush points over Q_a = [0, 2π)²", f"{s.area_m2:.4f} m²")
    t.add_row("over the servo range A1", f"{s.servo_range_area_m2:.4f} m²")
    t.add_row("A1 ∩ A2 (links clear of the airframe)", f"{s.clear_area_m2:.4f} m²")
    t.add_row("W_c = A1 ∩ A2 ∩ A3 (CoG within ε)", f"{s.constrained_area_m2:.4f} m²")
    t.add_row("configurations of A1 inside A", f"{s.config_fraction * 100:.1f} %")
    t.add_row("forward reach (max brush x over W_c)", _mm(s.forward_reach_mm))
    t.add_row("forward reach without A3", _mm(s.reach_without_A3_mm))
    if "baselines" in result:
        b = result["baselines"]
        t.add_row("reach gain vs no rail, no counterweight",
                  f"{_mm(result['gain_vs_no_slider_mm'])} (from "
                  f"{_mm(b['no_slider']['forward_reach_mm'])})")
        t.add_row("reach gain vs counterweight fixed at the rail's start",
                  f"{_mm(result['gain_vs_fixed_start_mm'])} (from "
                  f"{_mm(b['fixed_start']['forward_reach_mm'])})")
    t.add_row("high-torque share of W_c (contact force)", f"{s.high_torque_fraction * 100:.1f} %")
    c = result["convergence"]
    ch = c["W_c_area_relative_change"]
    t.add_row("grid (contour areas)", f"{s.grid_n} × {s.grid_n} brush points, step "
              f"{s.step_m * 1000:.1f} mm; W_c area change vs {c['half_grid_n']}²: "
              + ("—" if ch is None else f"{ch * 100:.2f} %"))
    con.print(t)
    if fig8:
        f = Table(title="Fig. 8 comparison (same arm and masses; each rail's CoG mid-rail)")
        for col in ("case", "x_M", "W_c area", "A/A1", "forward reach"):
            f.add_column(col, justify="right")
        for r in fig8:
            f.add_row(r.label, f"{r.x_M_m * 1000:.0f} mm", f"{r.constrained_area_m2:.4f} m²",
                      f"{r.config_fraction * 100:.1f} %", _mm(r.forward_reach_mm))
        con.print(f)
        g = Table(title=f"forward-reach gain of the slider (grid {fig8[0].grid_n}²)")
        for col in ("rail", "x_M", "reach", "gain vs no rail/no counterweight",
                    "gain vs counterweight fixed at start"):
            g.add_column(col, justify="right")
        for r in fig8_gains(fig8):
            g.add_row(f"{r['slider_length_mm']} mm", f"{r['x_M_mm']} mm", _mm(r["reach_mm"]),
                      _mm(r["gain_vs_no_slider_mm"]), _mm(r["gain_vs_fixed_start_mm"]))
        con.print(g)
    if plot:
        con.print(f"plot written to {plot}")


def plot_workspace(af: Airframe, q: np.ndarray, masks: WorkspaceMasks, path: str,
                   label: str = "", slider: bool = True, polygons: tuple = ()) -> None:
    """Write a Fig. 8/9-style PNG: the workspace in F_M (left) and the configuration space in
    servo angles (right). Grey: A1 ∩ A2 only; blue: W_c; red: high torque inside W_c; black
    lines: the W_c contour the areas come from (``polygons``, m in F_M)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mission.errors import PanelsweepError
    from mission.kinematics import link_to_servo

    clear = masks.assembles & masks.A1 & masks.A2
    wc = masks.Wc
    high = wc & masks.high_torque
    fig, (ax, ac) = plt.subplots(1, 2, figsize=(12, 5.2))
    b = masks.brush * 1000
    ax.scatter(b[clear & ~wc][:, 0], -b[clear & ~wc][:, 1], s=0.3, c="0.8")
    ax.scatter(b[wc & ~high][:, 0], -b[wc & ~high][:, 1], s=0.3, c="tab:blue")
    ax.scatter(b[high][:, 0], -b[high][:, 1], s=0.3, c="tab:red")
    for poly in polygons:
        ax.plot(poly[:, 0] * 1000, -poly[:, 1] * 1000, "k-", lw=0.6)
    J = af.joint_positions * 1000
    ax.plot(J[:, 0], -J[:, 1], "ks", ms=5)
    ax.plot([0], [0], "k+", ms=10)
    low = J[0, 1] - af.base.h1_m * 1000
    ax.axhline(-low, color="k", lw=0.8, ls="--")
    ax.axvline(af.base.x_M_m * 1000, color="tab:green", lw=0.8, ls=":")
    ax.set_xlabel("x_M (mm, forward)")
    ax.set_ylabel("height −z_M (mm)")
    ax.set_aspect("equal")
    ax.set_title(f"{af.name}: workspace {label}, x_M = {af.base.x_M_m * 1000:.0f} mm, "
                 f"ε = ±{af.cog.eps_upper_m * 1000:.0f} mm", fontsize=10)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    handles = [Patch(color="0.8", label="A1 ∩ A2 (CoG out of bounds)"),
               Patch(color="tab:blue", label="W_c"),
               Patch(color="tab:red", label="high torque (|τ| > stall)"),
               Line2D([], [], color="k", marker="s", ls="", label="joints 1, 2"),
               Line2D([], [], color="k", ls="--", label="airframe lowest point"),
               Line2D([], [], color="tab:green", ls=":", label="CoG reference x_M")]
    ax.legend(handles=handles, loc="upper left", fontsize=7)
    cat = np.zeros(wc.shape)
    cat[clear] = 1
    cat[wc] = 2
    cat[high] = 3
    s = np.degrees(link_to_servo(q))
    extent = [s[..., 1].min(), s[..., 1].max(), s[..., 0].min(), s[..., 0].max()]
    from matplotlib.colors import ListedColormap
    ac.imshow(cat[::-1, ::-1] if s[0, 0, 0] > s[-1, 0, 0] else cat, origin="lower",
              extent=extent, cmap=ListedColormap(["white", "0.8", "tab:blue", "tab:red"]),
              vmin=0, vmax=3, interpolation="nearest", aspect="auto")
    ac.set_xlabel("servo q2 (deg)")
    ac.set_ylabel("servo q1 (deg)")
    ac.set_title("configuration space: white fails A2, grey fails A3, blue A, red high torque",
                 fontsize=9)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise PanelsweepError(f"--plot {path}: cannot write: {exc}") from None
    finally:
        plt.close(fig)
