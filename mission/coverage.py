"""The brush footprint model: which part of a panel a recorded brush contact path has cleaned.

One model for the flight summary (companion/summary.py) and the simulator's own
``coverage_fraction`` (sim_bridge/arm_plant.py). Frame: the panel frame F_S, x_S along the
panel's bottom edge from its bottom-left corner and u the distance up the slope along Y_S,
both m, on the panel surface.
The footprint at each contact point is a rectangle the brush width W_b wide across the stroke
(the brush lies across the arm plane) and the contact patch d_n long along it (the brush lies on
the panel along the slope, centred on the brush point, as the planner assumes: callers pass
``patch_m = d_n``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["coverage_grid"]


def coverage_grid(points_s: np.ndarray, in_contact: np.ndarray, width_m: float, length_m: float,
                  brush_width_m: float, cell_m: float = 0.005, patch_m: float = 0.01,
                  max_gap_m: float = 0.05) -> tuple[np.ndarray, float]:
    """Rasterise the brush footprint swept along the contact path over the panel.

    ``points_s`` (N, 2) brush contact points on the panel surface (x across the panel from its
    bottom-left corner, u up the slope, m: F_S's X_S and the surface distance along Y_S),
    ``in_contact`` (N,) bool. Consecutive contact samples closer than ``max_gap_m`` are joined
    and the path densified to ``patch_m / 2``. The brush lies across the stroke: each point
    marks a rectangle ``brush_width_m`` wide across its segment's main direction and
    ``patch_m`` long along it. Returns the (nu, nx) bool grid of cleaned cells (cell centres
    inside the footprint) and the cleaned fraction of the panel area W_S·L_S (0..1).
    """
    nx = max(1, round(width_m / cell_m))
    ny = max(1, round(length_m / cell_m))
    grid = np.zeros((ny, nx), dtype=bool)
    p = np.asarray(points_s, dtype=float).reshape(-1, 2)
    c = np.asarray(in_contact, dtype=bool).reshape(-1)
    if p.shape[0] != c.shape[0]:
        raise ValueError(f"points_s has {p.shape[0]} rows but in_contact {c.shape[0]}")
    if p.shape[0] == 0 or not np.any(c):
        return grid, 0.0
    dense, along_x = _densify(p, c, step=patch_m / 2, max_gap=max_gap_m)
    cx, cy = width_m / nx, length_m / ny
    half_w, half_p = brush_width_m / 2, patch_m / 2
    hx = np.where(along_x, half_p, half_w)
    hy = np.where(along_x, half_w, half_p)
    # index ranges of cells whose centre (i + 0.5) * cell lies inside each rectangle
    x0 = np.clip(np.ceil((dense[:, 0] - hx) / cx - 0.5), 0, nx).astype(int)
    x1 = np.clip(np.floor((dense[:, 0] + hx) / cx - 0.5) + 1, 0, nx).astype(int)
    y0 = np.clip(np.ceil((dense[:, 1] - hy) / cy - 0.5), 0, ny).astype(int)
    y1 = np.clip(np.floor((dense[:, 1] + hy) / cy - 0.5) + 1, 0, ny).astype(int)
    for a, b, u, v in zip(y0, y1, x0, x1):  # tiny slices: a rasteriser, not a math loop
        if b > a and v > u:
            grid[a:b, u:v] = True
    return grid, float(grid.mean())


def _densify(p: np.ndarray, contact: np.ndarray, step: float, max_gap: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Points along the joined contact segments at most ``step`` apart (M, 2), and for each
    whether its segment runs mainly along x (M,) bool (isolated points: along u)."""
    a, b = p[:-1], p[1:]
    join = contact[:-1] & contact[1:] & (np.linalg.norm(b - a, axis=1) <= max_gap)
    seg_a, seg_b = a[join], b[join]
    d = seg_b - seg_a
    n = np.maximum(1, np.ceil(np.linalg.norm(d, axis=1) / step).astype(int))
    # parameter values 0, 1/n, ..., (n-1)/n for each segment, vectorised with repeat
    idx = np.repeat(np.arange(n.size), n)
    frac = (np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    pts = seg_a[idx] + d[idx] * frac[:, None]
    along_x = np.abs(d[idx, 0]) > np.abs(d[idx, 1])
    # isolated contact points and segment ends take the direction of their neighbour if any
    dp = np.diff(p, axis=0)
    pt_dir = np.abs(dp[:, 0]) > np.abs(dp[:, 1])
    pt_dir = np.concatenate([pt_dir, pt_dir[-1:]]) if pt_dir.size else np.zeros(1, dtype=bool)
    lone, lone_dir = p[contact], pt_dir[contact]
    return (np.concatenate([pts, lone], axis=0), np.concatenate([along_x, lone_dir]))
