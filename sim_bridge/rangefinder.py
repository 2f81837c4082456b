"""The simulated rangefinder: a time-of-flight sensor's answer to a ray into the world (issue 17).

Pure numpy, the same model for the arm's sensor (``hardware.pi.rangefinder``'s VL53L1X) and the
autopilot's own (DISTANCE_SENSOR): what a real part does that matters to finding a panel.

- **Beam width**: the sensor sees a cone of half-angle ``beam_half_angle_rad``, sampled by
  :data:`SUB_RAYS` rays over its footprint (a centre ray and three rings, equal areas each).
  Each sub-ray hits the nearest surface (a panel rectangle, the ground plane) or nothing.
- **Which target is reported**: a ToF sensor reports the strongest peak of its return histogram;
  with surfaces of equal reflectivity that is the surface under the largest share of the
  footprint, reported at the mean depth along the axis of its sub-rays (over a flat surface
  that is the centre's), if its share is at least
  ``min_signal_fraction`` (else: no target). So a beam straddling a panel edge over a ground in
  range switches when its centre crosses the edge; over a ground out of range the panel is
  still reported while ``min_signal_fraction`` of the footprint is on it (the edge "blooms"
  outwards by up to the footprint radius).
- **Range limits**: sub-rays beyond ``max_range_m`` return nothing; a reported range below
  ``min_range_m`` or above ``max_range_m`` is no reading (the VL53L1X's range status).
- **Noise and resolution**: Gaussian, σ = ``noise_m`` + ``noise_per_m`` · range, quantised to
  ``resolution_m`` (1 mm: the VL53L1X's register unit).
- **Dropouts**: each reading is lost with probability ``dropout_p`` (a missed frame, sunlight).

A lost reading is NaN. Frames: NED, m; ``origins`` (N, 3) the sensor's optical centre, ``dirs``
(N, 3) its axis (normalised here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_bridge.world import Panel

__all__ = ["AUTOPILOT_RANGEFINDER", "SUB_RAYS", "VL53L1X_SHORT", "RangefinderModel",
           "centre_hits", "footprint_dirs"]

SUB_RAYS = 37
"""Rays sampling one beam: the centre and rings of 6, 12 and 18 (equal areas of a uniform
disc footprint, at 0.33, 0.59 and 0.87 of the cone's half-angle)."""


@dataclass(frozen=True)
class RangefinderModel:
    """One rangefinder's behaviour (see the module docstring). SI: m, rad."""

    min_range_m: float = 0.04
    max_range_m: float = 1.3
    noise_m: float = 0.0015
    noise_per_m: float = 0.002
    resolution_m: float = 0.001
    beam_half_angle_rad: float = math.radians(7.5)
    min_signal_fraction: float = 0.2
    dropout_p: float = 0.02

    def ranges(self, origins: np.ndarray, dirs: np.ndarray, panels: Sequence[Panel],
               ground_down_m: float | None, rng: np.random.Generator) -> np.ndarray:
        """Reported range along each sensor axis (N,), m; NaN for no reading.

        ``ground_down_m``: the ground (or roof) plane's NED down coordinate, None for none.
        """
        o = np.asarray(origins, float).reshape(-1, 3)
        d = np.asarray(dirs, float).reshape(-1, 3)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        sub = footprint_dirs(d, self.beam_half_angle_rad)            # (N, K, 3)
        t, label = _nearest(o, sub, panels, ground_down_m)            # (N, K)
        label = np.where(t <= self.max_range_m, label, -1)
        # depth along the sensor's axis: over a flat surface the footprint's mean depth is the
        # centre's (the sensor is calibrated to report the distance along its axis)
        t = t * np.einsum("nkj,nj->nk", sub, d)
        n, k = label.shape
        surfaces = len(panels) + 1                                    # panels, then the ground
        counts = np.zeros((n, surfaces), int)
        for s in range(surfaces):
            counts[:, s] = (label == s).sum(axis=1)
        best = counts.argmax(axis=1)
        share = counts[np.arange(n), best] / k
        on_best = label == best[:, None]
        with np.errstate(invalid="ignore"):
            r = np.where(on_best, t, 0.0).sum(axis=1) / on_best.sum(axis=1)
        r = np.where(share >= self.min_signal_fraction, r, np.nan)
        r = r + rng.normal(0.0, 1.0, n) * (self.noise_m + self.noise_per_m * np.nan_to_num(r))
        r = np.round(r / self.resolution_m) * self.resolution_m
        r[(r < self.min_range_m) | (r > self.max_range_m)] = np.nan
        r[rng.random(n) < self.dropout_p] = np.nan
        return r


VL53L1X_SHORT = RangefinderModel()
"""The arm's VL53L1X in short distance mode (to ~1.3 m) with its region of interest narrowed to
about a 15° cone; noise and dropouts of an indoor-bright to overcast scene."""

AUTOPILOT_RANGEFINDER = RangefinderModel(min_range_m=0.1, max_range_m=12.0, noise_m=0.01,
                                         noise_per_m=0.01, resolution_m=0.01,
                                         beam_half_angle_rad=math.radians(1.0),
                                         min_signal_fraction=0.3, dropout_p=0.02)
"""A downward LiDAR on the autopilot (TFmini-S class: cm resolution, a 2° beam), reported by
the autopilot as DISTANCE_SENSOR (cm)."""


def footprint_dirs(dirs: np.ndarray, half_angle_rad: float) -> np.ndarray:
    """The :data:`SUB_RAYS` unit directions (N, K, 3) sampling a cone about each axis (N, 3)."""
    d = np.asarray(dirs, float).reshape(-1, 3)
    # two unit vectors perpendicular to each axis
    helper = np.where(np.abs(d[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(d, e1)
    # a uniform disc cut into equal areas: the centre and rings of 6, 12, 18 rays, each ring at
    # the RMS radius of its annulus (so that the share of rays on a surface is its share of
    # the footprint's area, whichever way an edge runs)
    offs = [(0.0, 0.0)]
    inner = 1
    for k in (1, 2, 3):
        m = 6 * k
        r_in, r_out = math.sqrt(inner / SUB_RAYS), math.sqrt((inner + m) / SUB_RAYS)
        rad = math.sqrt(0.5 * (r_in ** 2 + r_out ** 2))
        for j in range(m):
            a = 2 * math.pi * (j + 0.5 * (k % 2)) / m
            offs.append((rad * math.cos(a), rad * math.sin(a)))
        inner += m
    tan = math.tan(half_angle_rad)
    out = np.stack([d + tan * (cx * e1 + cy * e2) for cx, cy in offs], axis=1)
    return out / np.linalg.norm(out, axis=2, keepdims=True)


def _nearest(o: np.ndarray, sub: np.ndarray, panels: Sequence[Panel],
             ground_down_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Path length (N, K) to the nearest surface along each sub-ray (inf: none) and its label
    (index of the panel, len(panels) for the ground, −1 for none)."""
    n, k, _ = sub.shape
    t_best = np.full((n, k), np.inf)
    label = np.full((n, k), -1, int)
    oo = o[:, None, :]
    for i, p in enumerate(panels):
        X, U, N = (np.asarray(a) for a in p._axes)
        c = np.asarray(p.corner_ned)
        den = sub @ N
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((c - oo) @ N) / den
        hit = oo + t[..., None] * sub - c
        x, u = hit @ X, hit @ U
        ok = (t > 0) & (x >= 0) & (x <= p.width_m) & (u >= 0) & (u <= p.length_m)
        better = ok & (t < t_best)
        t_best = np.where(better, t, t_best)
        label = np.where(better, i, label)
    if ground_down_m is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ground_down_m - oo[..., 2]) / sub[..., 2]
        better = (t > 0) & np.isfinite(t) & (t < t_best)
        t_best = np.where(better, t, t_best)
        label = np.where(better, len(panels), label)
    return t_best, label


def centre_hits(origins: np.ndarray, dirs: np.ndarray, panels: Sequence[Panel],
                ground_down_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The exact (noise-free, zero-width) range along each axis (N,) and what it hits (N,):
    the truth the tests compare the model and the fit with."""
    d = np.asarray(dirs, float).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    t, label = _nearest(np.asarray(origins, float).reshape(-1, 3), d[:, None, :], panels,
                        ground_down_m)
    return t[:, 0], label[:, 0]
