"""The simulated rangefinder (issue 17): range limits, beam width at a panel edge, noise,
resolution and dropouts, against the exact ray casts of ``centre_hits``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.rangefinder import VL53L1X_SHORT, RangefinderModel, centre_hits, footprint_dirs
from sim_bridge.world import Panel

FLAT = Panel("F", (0.0, 0.0, -0.5), math.pi, 0.0, 1.0, 1.0)   # level, 0.5 m above the ground
QUIET = replace(VL53L1X_SHORT, noise_m=0.0, noise_per_m=0.0, dropout_p=0.0, resolution_m=1e-6)


def _down_rays(xs, y=0.5, height=1.0):
    xs = np.asarray(xs, float)
    O = np.stack([np.full_like(xs, y), xs, np.full_like(xs, -height)], axis=1)
    return O, np.tile([0.0, 0.0, 1.0], (xs.size, 1))


def test_footprint_rays_lie_inside_the_cone():
    d = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    sub = footprint_dirs(d, math.radians(7.5))
    ang = np.degrees(np.arccos(np.clip(np.einsum("nkj,nj->nk", sub, d), -1, 1)))
    assert sub.shape == (2, 37, 3)
    assert ang.max() <= 7.5 and ang[:, 0].max() < 1e-6


def test_range_over_the_panel_and_over_the_ground():
    O, D = _down_rays([0.5, 1.5])                 # x east 0.5: on the panel; 1.5: off it
    r = QUIET.ranges(O, D, [FLAT], ground_down_m=0.0, rng=np.random.default_rng(0))
    # the footprint's mean path is the axis range within its cos: < 1 mm at 7.5°
    np.testing.assert_allclose(r, [0.5, 1.0], atol=1e-3)
    t, lab = centre_hits(O, D, [FLAT], 0.0)
    np.testing.assert_allclose(t, [0.5, 1.0]) and np.testing.assert_array_equal(lab, [0, 1])


def test_range_limits_give_no_reading():
    O, D = _down_rays([1.5], height=2.0)          # ground 2 m away: beyond 1.3 m
    assert np.isnan(QUIET.ranges(O, D, [FLAT], 0.0, np.random.default_rng(0))).all()
    O, D = _down_rays([0.5], height=0.52)         # 2 cm from the panel: below 4 cm
    assert np.isnan(QUIET.ranges(O, D, [FLAT], 0.0, np.random.default_rng(0))).all()


def test_an_edge_over_ground_in_range_switches_where_the_beam_centre_crosses_it():
    # the panel's edge x_E = 1.0 (east); footprint radius at 0.5 m: 6.6 cm
    xs = np.linspace(0.9, 1.1, 201)
    r = QUIET.ranges(*_down_rays(xs, height=1.0), [FLAT], 0.0, np.random.default_rng(0))
    on = np.abs(r - 0.5) < 0.005
    last = xs[on].max()
    assert last == pytest.approx(1.0, abs=0.004)


def test_an_edge_over_nothing_blooms_outwards_by_up_to_the_footprint():
    # no ground: off the panel nothing returns, so the panel is seen while >= 20 % of the
    # footprint is on it
    xs = np.linspace(0.9, 1.1, 201)
    r = QUIET.ranges(*_down_rays(xs, height=1.0), [FLAT], None, np.random.default_rng(0))
    last = xs[np.isfinite(r)].max()
    rho = 0.5 * math.tan(QUIET.beam_half_angle_rad)
    assert 1.0 + 0.2 * rho < last <= 1.0 + rho


def test_noise_resolution_and_dropouts():
    m = replace(VL53L1X_SHORT, dropout_p=0.1)
    O, D = _down_rays(np.full(4000, 0.5))
    r = m.ranges(O, D, [FLAT], 0.0, np.random.default_rng(3))
    assert abs(np.isnan(r).mean() - 0.1) < 0.015
    ok = r[np.isfinite(r)]
    sigma = m.noise_m + m.noise_per_m * 0.5
    assert np.std(ok) == pytest.approx(sigma, rel=0.1)
    np.testing.assert_allclose(ok * 1000, np.round(ok * 1000), atol=1e-6)   # whole mm
    assert abs(np.mean(ok) - 0.5) < 0.0005


def test_a_tilted_panel_range_matches_the_exact_ray_cast():
    p = Panel("T", (0.0, 0.0, -0.5), math.pi, math.radians(25), 1.0, 1.0)
    rng = np.random.default_rng(1)
    O = np.column_stack([rng.uniform(0.3, 0.6, 50), rng.uniform(0.3, 0.7, 50),
                         np.full(50, -1.4)])
    D = np.tile([0.0, 0.0, 1.0], (50, 1))
    t, lab = centre_hits(O, D, [p], 0.0)
    r = QUIET.ranges(O, D, [p], 0.0, rng)
    on = (lab == 0) & np.isfinite(r)
    assert on.sum() > 30
    np.testing.assert_allclose(r[on], t[on], atol=0.002)


def test_a_model_with_a_narrow_beam_reads_centimetres():
    from sim_bridge.rangefinder import AUTOPILOT_RANGEFINDER as ap
    assert isinstance(ap, RangefinderModel) and ap.resolution_m == 0.01
    O, D = _down_rays([1.5], height=3.0)
    r = replace(ap, noise_m=0, noise_per_m=0, dropout_p=0).ranges(
        O, D, [FLAT], 0.0, np.random.default_rng(0))
    assert r[0] == pytest.approx(3.0, abs=0.005)


# ---- the simulated devices (sim_bridge.sim_hw) ---------------------------------------------------

class _Clock:
    t = 0.0

    def __call__(self):
        return self.t


def _standalone_over(below_brush_m: float):
    from hardware.interfaces import HolderTravel, Rangefinder
    from sim_bridge.sim_hw import standalone_sim_hardware

    clock = _Clock()
    hw = standalone_sim_hardware(clock=clock)
    sa = hw.rangefinder.standalone
    sa.arm.base_pose = ((0.0, 0.0, -1.0), (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0))
    sa.sync()                                   # the plant's clock starts at 0
    clock.t = 0.5
    sa.sync()
    b = sa.arm.brush_ned
    # a level panel under the brush point, big enough to catch the beam wherever it points
    panel = Panel("P", (b[0] - 1.0, b[1] - 1.0, b[2] + below_brush_m), math.pi, 0.0, 2.0, 2.0)
    sa.arm.add_panel(panel)
    assert isinstance(hw.rangefinder, Rangefinder) and isinstance(hw.holder, HolderTravel)
    return hw, sa, clock


def test_sim_rangefinder_reads_the_panel_under_the_arm_at_its_rate():
    hw, sa, clock = _standalone_over(below_brush_m=0.15)
    rf = hw.rangefinder
    rf.model = replace(rf.model, noise_m=0.0, noise_per_m=0.0, dropout_p=0.0)
    o, d = rf.ray()
    expect = (sa.arm.panels[0].corner_ned[2] - o[2]) / d[2]   # to the level panel
    assert 0.04 < expect < 1.3
    clock.t = 0.6
    s = rf.read()
    assert s.range_m == pytest.approx(expect, abs=0.002) and s.t == pytest.approx(0.6)
    assert rf.read() is None                     # the next one after 50 ms
    clock.t = 0.66
    assert rf.read() is not None
    hw.close()
    with pytest.raises(Exception, match="after close"):
        rf.read()


def test_sim_holder_reads_the_plants_holder_deflection():
    from mission.compensation import brush_normal_force

    hw, sa, clock = _standalone_over(below_brush_m=0.15)
    h = hw.holder
    af = sa.arm.af
    assert h.travel_m == af.brush.mount_travel_m == 0.1          # the f550's holder
    assert h.read().compression_m == pytest.approx(0.0, abs=1e-3)     # off the panel
    # the panel raised so that the brush point is 40 mm below its surface: the plant's
    # static force, and the holder's deflection of brush_normal_force at that depth
    p = sa.arm.panels[0]
    sa.arm.panels[0] = Panel(p.id, (p.corner_ned[0], p.corner_ned[1], sa.arm.brush_ned[2] - 0.04),
                             p.azimuth_rad, p.tilt_rad, p.width_m, p.length_m)
    clock.t += 0.05
    f, s_expect = brush_normal_force(af, 0.04)
    s = h.read()
    assert s.compression_m == pytest.approx(float(s_expect), abs=1e-3)
    assert s.force_n == pytest.approx(float(f), abs=0.02)
