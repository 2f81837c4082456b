"""``panelsweep workspace``: the constrained workspace W_c of the arm (section III-B, Figs. 8-9).

Reports the area of W (brush points over Q_a = [0, 2π)²), of the servo range A1, of A1 ∩ A2 and
of W_c = A1 ∩ A2 ∩ A3, and the forward reach (largest brush x over W_c, F_M, mm). ``--fig8``
adds the paper's six-case comparison (no slider / L_s = 800 / 400 mm, x_M = 0 / −50 mm) for the
airframe's arm and masses. ``--plot`` writes the workspace and configuration-space picture.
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
    if not 20 <= n <= 3000:
        raise argparse.ArgumentTypeError(f"--grid must be in [20, 3000], got {n}")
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
    p.add_argument("--grid", type=_grid, default=600, metavar="N",
                   help="N x N grid of servo angles over A1 (default 600)")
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
        workspace_masks,
        workspace_summary,
    )

    check_output("--plot", args.plot, ".png")
    af = load_airframe(args.airframe)
    L_s = None if args.slider_length_mm is None else args.slider_length_mm / 1000
    x_M = None if args.x_m_mm is None else args.x_m_mm / 1000
    eps = None if args.eps_mm is None else args.eps_mm / 1000
    slider = not args.no_slider
    variant = airframe_variant(af, L_s, x_M, eps)
    err = Console(stderr=True)
    steps = 1 + (6 if args.fig8 else 0) + (1 if args.plot else 0)
    with Progress(console=err, transient=True, disable=args.json) as prog:
        task = prog.add_task("workspace", total=steps)
        summary = workspace_summary(af, args.grid, L_s, x_M, eps, slider=slider)
        prog.advance(task)
        fig8 = None
        if args.fig8:
            prog.update(task, description="Fig. 8 cases")
            fig8 = fig8_comparison(af, min(args.grid, 400), eps=eps,
                                   progress=lambda: prog.advance(task))
        if args.plot:
            prog.update(task, description="plot")
            q = config_grid(variant, min(args.grid, 500))
            masks = workspace_masks(variant, q, slider=slider)
            plot_workspace(variant, q, masks, args.plot, summary.label, slider)
            prog.advance(task)
    result = {"airframe": af.name, **summary.to_dict()}
    if fig8 is not None:
        result["fig8"] = [s.to_dict() for s in fig8]
    if args.plot:
        result["plot"] = args.plot
    if args.json:
        import json
        print(json.dumps(result))
        return 0
    _print_tables(Console(), af.name, summary, fig8, args.plot)
    return 0


def _mm(v: float | None) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.0f} mm"


def _print_tables(con, name: str, s: WorkspaceSummary, fig8: list[WorkspaceSummary] | None,
                  plot: str | None) -> None:
    from rich.table import Table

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
    t.add_row("high-torque share of W_c (contact force)", f"{s.high_torque_fraction * 100:.1f} %")
    t.add_row("grid / raster cell", f"{s.n} × {s.n}, {s.cell_m * 1000:.0f} mm")
    con.print(t)
    if fig8:
        f = Table(title="Fig. 8 comparison (same arm and masses)")
        for col in ("case", "x_M", "W_c area", "A/A1", "forward reach", "gain vs no slider"):
            f.add_column(col, justify="right")
        bare = {r.x_M_m: r.forward_reach_mm for r in fig8 if r.slider_length_m is None}
        for r in fig8:
            gain = r.forward_reach_mm - bare[r.x_M_m]
            f.add_row(r.label, f"{r.x_M_m * 1000:.0f} mm", f"{r.constrained_area_m2:.4f} m²",
                      f"{r.config_fraction * 100:.1f} %", _mm(r.forward_reach_mm),
                      "—" if r.slider_length_m is None else _mm(gain))
        con.print(f)
    if plot:
        con.print(f"plot written to {plot}")


def plot_workspace(af: Airframe, q: np.ndarray, masks: WorkspaceMasks, path: str,
                   label: str = "", slider: bool = True) -> None:
    """Write a Fig. 8/9-style PNG: the workspace in F_M (left) and the configuration space in
    servo angles (right). Grey: A1 ∩ A2 only; blue: W_c; red: high torque inside W_c."""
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
