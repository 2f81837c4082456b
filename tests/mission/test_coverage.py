"""mission/coverage.py: the brush footprint model (W_b × d_n rectangle at the contact point)."""

from __future__ import annotations

import numpy as np
import pytest

from mission.coverage import coverage_grid


def test_stroke_up_the_slope_cleans_a_brush_wide_strip():
    # a stroke from u = 0.2 to 0.8 m at x = 0.3 m on a 0.6 × 1.0 m panel, brush 0.1 m wide,
    # contact patch 0.02 m: the strip is 0.1 × (0.6 + 0.02) m
    u = np.linspace(0.2, 0.8, 61)
    pts = np.stack([np.full_like(u, 0.3), u], axis=1)
    grid, frac = coverage_grid(pts, np.ones(u.size, bool), 0.6, 1.0, 0.1, patch_m=0.02)
    assert grid.shape == (200, 120)
    assert frac == pytest.approx(0.1 * 0.62 / 0.6, rel=0.03)
    cols = np.flatnonzero(grid.any(axis=0)) * 0.005 + 0.0025
    assert cols.min() == pytest.approx(0.25, abs=0.005) and cols.max() == pytest.approx(0.35,
                                                                                        abs=0.005)


def test_stroke_across_turns_the_footprint():
    x = np.linspace(0.1, 0.5, 41)
    pts = np.stack([x, np.full_like(x, 0.5)], axis=1)
    grid, frac = coverage_grid(pts, np.ones(x.size, bool), 0.6, 1.0, 0.1, patch_m=0.02)
    rows = np.flatnonzero(grid.any(axis=1))
    assert (rows.max() - rows.min() + 1) * 0.005 == pytest.approx(0.1, abs=0.01)
    assert frac == pytest.approx(0.1 * 0.42 / 0.6, rel=0.03)


def test_no_contact_and_gaps_clean_nothing_between():
    pts = np.array([[0.3, 0.1], [0.3, 0.9]])
    _, frac = coverage_grid(pts, np.zeros(2, bool), 0.6, 1.0, 0.1)
    assert frac == 0.0
    # two contact samples 0.8 m apart are not joined (max_gap_m): two patches only
    _, frac = coverage_grid(pts, np.ones(2, bool), 0.6, 1.0, 0.1, patch_m=0.02)
    assert frac == pytest.approx(2 * 0.1 * 0.02 / 0.6, rel=0.3)
