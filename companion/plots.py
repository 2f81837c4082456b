"""Flight plots from a flight directory (the paper's Fig. 16-21, for a flight).

* ``timeseries.png``: pitch error (Fig. 17), slider set-point and position with the motor duty
  (Fig. 16), horizontal CoG shift in % of L_x* (Fig. 19), against time; each panel's time shaded
  and named, brushing shaded darker, each sortie's take-off marked. The pitch-error axis is
  scaled to the time over the panels (approach to retract): transit and take-off manoeuvres
  lean the vehicle by up to 25° on purpose and would flatten the part that matters; samples
  outside the axis are counted in a note, not drawn.
* ``brush_paths.png``: per panel, the cleaned area, the area the brush missed (red) and the
  brush contact path over the panel in its frame F_S.

Everything is redrawn from the files on disk (``panelsweep report FLIGHT_DIR``). The
``*_figure`` functions return the matplotlib figure (the tests read its axes); ``plot_*`` save
it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from companion.summary import coverage_grid, read_contact_csv, read_control_csv

__all__ = [
    "MISSED_COLOUR",
    "OVER_PANEL_PHASES",
    "brush_paths_figure",
    "plot_brush_paths",
    "plot_flight",
    "plot_timeseries",
    "timeseries_figure",
]

#: phases with the vehicle at a panel and the arm out: the pitch error that matters
OVER_PANEL_PHASES = ("approach", "settle", "clean", "reposition", "hold", "back_off", "retract")
#: the colour of the panel area the brush never touched
MISSED_COLOUR = "#d62728"
_CLEANED_COLOUR = "#9ecae1"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_flight(flight_dir: str | Path) -> list[Path]:
    """Draw every plot of ``flight_dir`` into it; returns the PNG paths written."""
    d = Path(flight_dir)
    log = read_control_csv(d / "control.csv")
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() \
        else {}
    from companion.summary import read_events

    events = read_events(d / "events.jsonl") if (d / "events.jsonl").exists() else []
    out = [plot_timeseries(log, summary, d / "timeseries.png", events)]
    contact = read_contact_csv(d / "contact.csv")
    if summary.get("panels"):
        out.append(plot_brush_paths(summary["panels"], contact, d / "brush_paths.png"))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of each run of True in ``mask``."""
    if mask.size == 0 or not np.any(mask):
        return []
    m = mask.astype(int)
    starts = np.flatnonzero(np.diff(np.concatenate([[0], m])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([m, [0]])) == -1)
    return list(zip(starts.tolist(), ends.tolist()))


def _pitch_limit_deg(err_deg: np.ndarray, over: np.ndarray) -> float:
    """Half-range of the pitch-error axis (deg): 1.25 x the 99.9th percentile of |e_θ| over the
    panels (at least 1°); all the data when the flight never reached a panel."""
    sel = np.isfinite(err_deg) & over
    if not np.any(sel):
        sel = np.isfinite(err_deg)
    if not np.any(sel):
        return 1.0
    return float(max(1.0, 1.25 * np.percentile(np.abs(err_deg[sel]), 99.9)))


def timeseries_figure(log: dict[str, np.ndarray], summary: dict[str, Any],
                      events: list[dict[str, Any]] | None = None) -> Any:
    """The timeseries figure (4 axes sharing time in s): pitch error (deg), slider d_c (cm),
    slider duty, CoG shift (% L_x*). ``events`` (events.jsonl): the take-offs are the executor's
    phase events (the control log names only the arm's phases)."""
    plt = _plt()
    t = log["t"]
    lx = float(summary.get("lx_star_m", 0.5848))
    phase = log["phase"]
    panel = log["panel"]
    over = np.isin(phase, OVER_PANEL_PHASES)
    clean = phase == "clean"
    fig, ax = plt.subplots(4, 1, figsize=(11, 9.5), sharex=True)
    # each panel's time (approach to retract) lightly, brushing darker, the id on top
    spans = [(s, e, str(panel[s])) for s, e in _runs(over & (panel != ""))]
    for a in ax:
        for s, e, _pid in spans:
            a.axvspan(t[s], t[e], color="0.93", lw=0)
        for s, e in _runs(clean):
            a.axvspan(t[s], t[e], color="0.80", lw=0)
    # sorties: every take-off (the first one included)
    takeoffs = [s for s, _e in _runs(phase == "takeoff")]
    ev_t = [float(e["t"]) for e in events or ()
            if e.get("kind") == "phase" and e.get("phase") == "takeoff"]
    if ev_t and t.size:
        takeoffs = sorted({int(min(np.searchsorted(t, x), t.size - 1)) for x in ev_t})
    last, prev_end = None, -1
    for s, e, pid in spans:
        # one label per visit, not per segment of the same visit; a take-off starts a new one
        if pid != last or any(prev_end < k < s for k in takeoffs):
            ax[0].annotate(pid, (t[s], 1.0), xycoords=("data", "axes fraction"),
                           parse_math=False,   # an id is a label, not mathtext
                           xytext=(2, -2), textcoords="offset points", va="top", fontsize=8)
        last, prev_end = pid, e
    for k, s in enumerate(takeoffs):
        for a in ax:
            a.axvline(t[s], color="k", lw=0.8, ls=":")
        ax[3].annotate(f"sortie {k + 1}", (t[s], 0.0), xycoords=("data", "axes fraction"),
                       xytext=(2, 2), textcoords="offset points", fontsize=8)
    # pitch error: over the panels in colour and setting the scale, elsewhere in grey
    err = np.degrees(log["pitch_err"])
    lim = _pitch_limit_deg(err, over)
    ax[0].plot(t, np.where(over, np.nan, err), lw=0.6, color="0.6",
               label="transit / take-off / return")
    ax[0].plot(t, np.where(over, err, np.nan), lw=0.8, color="C0", label="at a panel")
    ax[0].axhline(0.0, color="k", lw=0.5)
    ax[0].set_ylim(-lim, lim)
    outside = np.isfinite(err) & (np.abs(err) > lim)
    if np.any(outside):
        ax[0].text(0.99, 0.02, f"{int(outside.sum())} samples beyond ±{lim:.1f}° not shown "
                   f"(max |e_θ| {np.nanmax(np.abs(err)):.1f}°, "
                   f"{int((outside & ~over).sum())} of them away from the panels)",
                   transform=ax[0].transAxes, ha="right", va="bottom", fontsize=7, color="0.3")
    ax[0].set_ylabel("pitch error e_θ (deg)")
    ax[0].legend(loc="upper right", fontsize=8)
    # slider: measured under the set-point, the set-point dashed on top so it stays visible
    ax[1].plot(t, log["d_c"] * 100, lw=1.8, color="C2", alpha=0.8, label="measured d_c")
    ax[1].plot(t, log["d_c_sp"] * 100, lw=1.0, color="k", ls="--", zorder=3,
               label="set-point d_c,d")
    ax[1].set_ylabel("slider (cm)")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].plot(t, log["duty"], lw=0.6, color="C3")
    ax[2].set_ylabel("slider duty u_c")
    ax[3].plot(t, log["cog_x"] / lx * 100, lw=0.8, color="C4")
    ax[3].set_ylabel("CoG shift p̃_x (% L_x*)")
    clock = "simulated" if summary.get("sim") else "flight"
    ax[3].set_xlabel(f"time ({clock} s)")
    title = f"{summary.get('mission', '')}  law={summary.get('law', '?')}"
    fig.suptitle(title + "  (light: at a panel, dark: brushing, dotted: take-off)",
                 parse_math=False)   # the mission name is a label, not mathtext
    fig.tight_layout()
    return fig


def plot_timeseries(log: dict[str, np.ndarray], summary: dict[str, Any], path: Path,
                    events: list[dict[str, Any]] | None = None) -> Path:
    """Write :func:`timeseries_figure` to ``path``."""
    fig = timeseries_figure(log, summary, events)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def brush_paths_figure(panels: list[dict[str, Any]],
                       contact: dict[str, dict[str, np.ndarray]]) -> Any:
    """Per panel (one axis each, F_S in m): cleaned area (blue), missed area (red), the brush
    contact path (dark blue); the legend names them."""
    plt = _plt()
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n = max(1, len(panels))
    fig, axs = plt.subplots(1, n, figsize=(max(6.0, 3.2 * n + 1), 5.0), squeeze=False)
    cmap = ListedColormap([MISSED_COLOUR, _CLEANED_COLOUR])
    for a, p in zip(axs[0], panels):
        w, length = float(p["width_m"]), float(p["length_m"])
        ct = contact.get(p["id"])
        if ct is not None and ct["x_s"].size:
            pts = np.stack([ct["x_s"], ct["u_s"]], axis=1)
            grid, frac = coverage_grid(pts, ct["force"] > 0, w, length,
                                       float(p["brush_width_m"]),
                                       patch_m=float(p.get("brush_length_m", 0.01)))
        else:
            grid = np.zeros((max(1, round(length / 0.005)), max(1, round(w / 0.005))), bool)
            frac = 0.0
        a.imshow(grid.astype(float), origin="lower", extent=(0, w, 0, length), cmap=cmap,
                 vmin=0, vmax=1, interpolation="nearest")
        if ct is not None and ct["x_s"].size:
            on = ct["force"] > 0
            a.plot(np.where(on, ct["x_s"], np.nan), np.where(on, ct["u_s"], np.nan), lw=0.5,
                   color="#08306b")
        a.add_patch(plt.Rectangle((0, 0), w, length, fill=False, color="k", lw=1.2))
        cleaned = float(p.get("cleaned_fraction", frac))  # the summary's number when it has one
        a.set_title(f"{p['id']}: {cleaned * 100:.1f}% cleaned\n"
                    f"{(1 - cleaned) * 100:.1f}% missed ({p['status']})", fontsize=9,
                    parse_math=False)
        a.set_xlim(-0.05 * w - 0.05, 1.05 * w + 0.05)
        a.set_ylim(-0.05 * length - 0.05, 1.05 * length + 0.05)
        a.set_aspect("equal")
        a.set_xlabel("x_S (m)")
    axs[0][0].set_ylabel("u_S up the slope (m)")
    handles = [Patch(color=_CLEANED_COLOUR, label="cleaned"),
               Patch(color=MISSED_COLOUR, label="missed (never brushed)"),
               Line2D([], [], color="#08306b", lw=1, label="brush contact path")]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle("brush contact over each panel")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def plot_brush_paths(panels: list[dict[str, Any]], contact: dict[str, dict[str, np.ndarray]],
                     path: Path) -> Path:
    """Write :func:`brush_paths_figure` to ``path``."""
    fig = brush_paths_figure(panels, contact)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path
