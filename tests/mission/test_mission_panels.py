"""Panel frame F_S, strokes (17), brush orientation (18), hover offsets (19), heading (Fig. 10)."""

import math

import numpy as np
import pytest

from mission.panels import (
    brush_on_panel_error,
    brush_orientation_S,
    hover_offsets_from_brush,
    panel_axes_ned,
    panel_surface_ned,
    panel_to_ned,
    stroke_count,
    stroke_u,
    stroke_x,
    target_psi_n,
    yaw_over_panel,
)


@pytest.mark.parametrize("W_S,W_b,n", [(0.65, 0.1, 7), (1.0, 0.1, 10), (0.1, 0.1, 1),
                                        (0.45, 0.1, 5), (0.101, 0.1, 2)])
def test_stroke_count_and_positions_follow_17(W_S, W_b, n):
    assert stroke_count(W_S, W_b) == n
    x = stroke_x(W_S, W_b)
    assert len(x) == n
    # the paper's decomposition W_S / W_b = n - 1 + (W_b - W_e) / W_b with W_e < W_b
    W_e = n * W_b - W_S
    assert 0 <= W_e < W_b + 1e-12
    if n > 1:
        i = np.arange(1, n + 1)
        np.testing.assert_allclose(x, W_b / 2 + (i - 1) * (W_b - W_e / (n - 1)))
    # the brush traverses the whole width: first edge at 0, last at W_S, no gaps
    assert x[0] - W_b / 2 == pytest.approx(0.0, abs=1e-12) or n == 1
    assert x[-1] + W_b / 2 == pytest.approx(W_S, abs=1e-12) or n == 1
    assert np.all(np.diff(x) <= W_b + 1e-12)


@pytest.mark.parametrize("W_S,W_b,o", [(0.65, 0.1, 0.03), (0.45, 0.1, 0.03), (1.0, 0.1, 0.02),
                                        (0.101, 0.1, 0.05), (0.65, 0.1, 0.099)])
def test_min_overlap_covers_a_cross_track_error_of_half_of_it(W_S, W_b, o):
    x = stroke_x(W_S, W_b, o)
    n = stroke_count(W_S, W_b, o)
    assert len(x) == n == max(1, math.ceil(W_S / (W_b - o) - 1e-9))
    # the smallest such n: one stroke fewer leaves an overlap below o somewhere
    if n > 1:
        assert (n - 1) * W_b - (W_S + o) < (n - 2) * o + 1e-12
        assert np.all(W_b - np.diff(x) >= o - 1e-12)          # neighbours overlap >= o
        # (17) on the strip [-o/2, W_S + o/2]: the W_e spread stays the mechanism
        assert x[0] - W_b / 2 == pytest.approx(-o / 2)
        assert x[-1] + W_b / 2 == pytest.approx(W_S + o / 2)
        np.testing.assert_allclose(np.diff(x), (W_S + o - W_b) / (n - 1))
    # every stroke displaced by up to o/2 either way (worst case: neighbours apart) still
    # covers the whole width
    grid = np.linspace(0, W_S, 2001)
    for sign in (1, -1):
        shifted = x + sign * (o / 2) * (-1) ** np.arange(n)
        cov = np.zeros_like(grid, bool)
        for xi in shifted:
            cov |= np.abs(grid - xi) <= W_b / 2 + 1e-12
        assert cov.all()
    # without the overlap the same displacement leaves a stripe (the reason for the setting)
    if W_S >= 3 * W_b and o >= 0.02:
        x0 = stroke_x(W_S, W_b)
        if len(x0) > 1:
            shifted = x0 + (o / 2) * (-1) ** np.arange(len(x0))
            cov = np.zeros_like(grid, bool)
            for xi in shifted:
                cov |= np.abs(grid - xi) <= W_b / 2
            assert not cov.all()


def test_min_overlap_zero_is_17_and_bad_values_refused():
    np.testing.assert_array_equal(stroke_x(0.65, 0.1, 0.0), stroke_x(0.65, 0.1))
    for bad in (-0.01, 0.1, 0.2, math.nan):
        with pytest.raises(ValueError, match="min_overlap_m"):
            stroke_x(0.65, 0.1, bad)


def test_stroke_u_odd_up_even_down():
    s = np.linspace(0, 1, 5)
    up = stroke_u(0.42, 0.14, s, up=True)
    down = stroke_u(0.42, 0.14, s, up=False)
    assert up[0] == pytest.approx(0.07) and up[-1] == pytest.approx(0.35)
    np.testing.assert_allclose(down, up[::-1])
    assert np.all(np.diff(up) > 0) and np.all(np.diff(down) < 0)


def test_brush_orientation_18_corrected():
    a = math.radians(25)
    R = brush_orientation_S(a)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # n along the slope, a the downward normal (MODEL-NOTES 13: minus (18)'s third column)
    np.testing.assert_allclose(R[:, 0], [0, math.cos(a), math.sin(a)])
    printed_third = np.array([0, -math.sin(a), math.cos(a)])
    np.testing.assert_allclose(R[:, 2], -printed_third)
    assert R[2, 2] < 0                                  # points down, into the panel
    assert target_psi_n(a) == pytest.approx(-a)


def test_panel_axes_south_facing_and_turned():
    R = panel_axes_ned(math.pi)                          # faces south
    np.testing.assert_allclose(R, [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-12)
    R = panel_axes_ned(math.radians(90))                 # faces east: rises to the west
    np.testing.assert_allclose(R[1], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(R[0], [1, 0, 0], atol=1e-12)   # X_S north
    for A in np.radians([0, 37, 180, 290]):
        R = panel_axes_ned(A)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        # F_S is right-handed: X_S x Y_S = Z_S (up)
        np.testing.assert_allclose(np.cross(R[0], R[1]), R[2], atol=1e-12)


def test_heading_is_psi_S_plus_half_pi():
    for A in np.radians([0, 45, 180, 250, 359]):
        psi_S = math.pi - A                              # paper, ENU counter-clockwise
        psi_enu = psi_S + math.pi / 2                    # Fig. 10
        yaw_ned = math.pi / 2 - psi_enu                  # ENU angle -> compass yaw
        d = (yaw_over_panel(A) - yaw_ned + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-12
        # and the hexacopter faces Y_S, up the slope
        R = panel_axes_ned(A)
        y = yaw_over_panel(A)
        np.testing.assert_allclose([math.cos(y), math.sin(y), 0], R[1], atol=1e-12)


def test_surface_points_and_corner():
    c = np.array([5.0, 3.0, -1.0])
    p = panel_surface_ned(c, math.pi, math.radians(30), 0.0, 0.0)
    np.testing.assert_allclose(p, c)
    top = panel_surface_ned(c, math.pi, math.radians(30), 1.0, 2.0)
    np.testing.assert_allclose(top, c + np.array([2 * math.cos(math.radians(30)), 1.0,
                                                  -2 * math.sin(math.radians(30))]))
    np.testing.assert_allclose(panel_to_ned(c, math.pi, [0, 0, 1]), c + np.array([0, 0, -1]))


def test_hover_offsets_inverse_and_19():
    rng = np.random.default_rng(3)
    centre = np.array([-0.05, -0.06])
    for _ in range(20):
        a = rng.uniform(0, 1.2)
        pM = rng.uniform([0.1, -0.1], [0.6, 0.5])
        u = rng.uniform(0.05, 1.5)
        dp = hover_offsets_from_brush(pM, u, a, centre)
        dist, u_back = brush_on_panel_error(dp, pM, a, centre)
        assert dist == pytest.approx(0.0, abs=1e-12)
        assert u_back == pytest.approx(u)
        # (19) with psi_S = 0 and p_M^B dropped: x^M = y(s) - dp_y, z^M(up) = z(s) - dp_z
        pB = pM - centre
        assert pB[0] == pytest.approx(u * math.cos(a) - dp[0])
        assert -pB[1] == pytest.approx(u * math.sin(a) - dp[1])
