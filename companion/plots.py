"""Flight plots from a flight directory (the paper's Fig. 16-21, for a flight).

* ``timeseries.png``: pitch error (Fig. 17), slider set-point and position with the motor duty
  (Fig. 16), horizontal CoG shift in % of L_x* (Fig. 19), against time; cleaning shaded.
* ``brush_paths.png``: per panel, the cleaned cells and the brush contact path over the panel
  in its frame F_S.

Everything is redrawn from the files on disk (``panelsweep report FLIGHT_DIR``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from companion.summary import coverage_grid, read_contact_csv, read_control_csv

__all__ = ["plot_brush_paths", "plot_flight", "plot_timeseries"]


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
    out = [plot_timeseries(log, summary, d / "timeseries.png")]
    contact = read_contact_csv(d / "contact.csv")
    if summary.get("panels"):
        out.append(plot_brush_paths(summary["panels"], contact, d / "brush_paths.png"))
    return out


def plot_timeseries(log: dict[str, np.ndarray], summary: dict[str, Any], path: Path) -> Path:
    """Pitch error (deg), slider d_c (cm) and duty, CoG shift (% L_x*) against time (s)."""
    plt = _plt()
    t = log["t"]
    lx = float(summary.get("lx_star_m", 0.5848))
    fig, ax = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    clean = log["phase"] == "clean"
    for a in ax:
        _shade(a, t, clean)
    ax[0].plot(t, np.degrees(log["pitch_err"]), lw=0.8, color="C0")
    ax[0].set_ylabel("pitch error e_θ (deg)")
    ax[1].plot(t, log["d_c_sp"] * 100, lw=0.8, color="C1", label="set-point d_c,d")
    ax[1].plot(t, log["d_c"] * 100, lw=0.8, color="C2", label="measured d_c")
    ax[1].set_ylabel("slider (cm)")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].plot(t, log["duty"], lw=0.6, color="C3")
    ax[2].set_ylabel("slider duty u_c")
    ax[3].plot(t, log["cog_x"] / lx * 100, lw=0.8, color="C4")
    ax[3].set_ylabel("CoG shift p̃_x (% L_x*)")
    ax[3].set_xlabel("time (s)")
    title = f"{summary.get('mission', '')}  law={summary.get('law', '?')}"
    fig.suptitle(title + "  (shaded: brushing)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_brush_paths(panels: list[dict[str, Any]], contact: dict[str, dict[str, np.ndarray]],
                     path: Path) -> Path:
    """Per panel: cleaned cells (grey) and the brush contact path (blue) in F_S (m)."""
    plt = _plt()
    n = max(1, len(panels))
    fig, axs = plt.subplots(1, n, figsize=(3.2 * n + 1, 4.5), squeeze=False)
    for a, p in zip(axs[0], panels):
        w, length = float(p["width_m"]), float(p["length_m"])
        ct = contact.get(p["id"])
        a.add_patch(plt.Rectangle((0, 0), w, length, fill=False, color="k", lw=1.2))
        if ct is not None and ct["x_s"].size:
            pts = np.stack([ct["x_s"], ct["u_s"]], axis=1)
            grid, _frac = coverage_grid(pts, ct["force"] > 0, w, length,
                                        float(p["brush_width_m"]),
                                        patch_m=float(p.get("brush_length_m", 0.01)))
            a.imshow(grid, origin="lower", extent=(0, w, 0, length), cmap="Greys", vmin=0,
                     vmax=2.5, alpha=0.9)
            on = ct["force"] > 0
            a.plot(np.where(on, ct["x_s"], np.nan), np.where(on, ct["u_s"], np.nan), lw=0.7,
                   color="C0")
        a.set_title(f"{p['id']}: {p.get('cleaned_fraction', 0) * 100:.1f}% ({p['status']})",
                    fontsize=9)
        a.set_xlim(-0.05 * w - 0.05, 1.05 * w + 0.05)
        a.set_ylim(-0.05 * length - 0.05, 1.05 * length + 0.05)
        a.set_aspect("equal")
        a.set_xlabel("x_S (m)")
    axs[0][0].set_ylabel("y_S (m)")
    fig.suptitle("brush contact path over each panel (grey: cleaned)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray) -> None:
    if t.size < 2 or not np.any(mask):
        return
    m = mask.astype(int)
    starts = np.flatnonzero(np.diff(np.concatenate([[0], m])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([m, [0]])) == -1)
    for s, e in zip(starts, ends):
        ax.axvspan(t[s], t[e], color="0.9", lw=0)
