"""Finding a panel from range samples (issue 17): synthetic scans of a panel whose true pose is
known, through the simulator's rangefinder model (beam width, noise, dropouts, the ground)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.alignment import (
    AlignmentError,
    Beam,
    FitLimits,
    PlaneFit,
    PriorPose,
    bloom,
    estimate_panel,
    find_edges,
    fine_samples,
    panel_runs,
    plane_errors,
    refusal,
    scan_pattern,
    sensor_rays_ned,
    sweep_extent,
)
from sim_bridge.rangefinder import VL53L1X_SHORT, RangefinderModel
from sim_bridge.world import Panel

W, L = 0.65, 0.42
PRIOR = PriorPose(np.array([2.0, 1.0, -0.3]), math.pi, math.radians(20), W, L, 0.3,
                  math.radians(3), math.radians(5))
BEAM = Beam(VL53L1X_SHORT.beam_half_angle_rad, VL53L1X_SHORT.min_signal_fraction)
IDEAL = RangefinderModel(noise_m=0.0, noise_per_m=0.0, resolution_m=1e-6,
                         beam_half_angle_rad=1e-4, dropout_p=0.0)


def _truth(dpos=(0.0, 0.0, 0.0), dtilt_deg=0.0, daz_deg=0.0, width=W, length=L):
    c = PRIOR.corner_ned + np.asarray(dpos, float)
    return Panel("A", tuple(c), PRIOR.azimuth_rad + math.radians(daz_deg),
                 PRIOR.tilt_rad + math.radians(dtilt_deg), width, length)


def _scan(truth, model=VL53L1X_SHORT, seed=0, prior=PRIOR, **pattern):
    O, D, sw = scan_pattern(prior, **pattern)
    r = model.ranges(O, D, [truth] if truth is not None else [], ground_down_m=0.0,
                     rng=np.random.default_rng(seed))
    return O, D, r, sw


def _errors(est, truth):
    return plane_errors(est, truth.corner_ned, truth.azimuth_rad, truth.tilt_rad,
                        truth.width_m, truth.length_m)


def test_an_ideal_sensor_finds_the_exact_pose():
    truth = _truth((0.12, -0.08, 0.05), 2.0, -3.0)
    O, D, r, sw = _scan(truth, IDEAL)
    est = estimate_panel(PRIOR, O, D, r, sw)
    assert refusal(est, PRIOR) is None
    e = _errors(est, truth)
    assert abs(e["offset_m"]) < 1e-4 and e["tilt_deg"] < 0.01 and e["azimuth_deg"] < 0.05
    # the edges: sample spacing 1 cm, the crossing's midpoint within half of it
    assert e["corner_m"] < 0.006
    assert est.width_m == pytest.approx(W, abs=0.01)
    assert est.length_m == pytest.approx(L, abs=0.01)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(dx=st.floats(-1, 1), dy=st.floats(-1, 1), dz=st.floats(-1, 1),
       r=st.floats(0, 0.3), dtilt=st.floats(-3, 3), daz=st.floats(-5, 5),
       seed=st.integers(0, 2**16))
def test_perturbed_poses_are_found_within_the_issues_targets_or_refused(dx, dy, dz, r, dtilt,
                                                                       daz, seed):
    v = np.array([dx, dy, dz])
    if np.linalg.norm(v) < 1e-6:
        v = np.array([1.0, 0, 0])
    truth = _truth(v / np.linalg.norm(v) * r, dtilt, daz)
    O, D, rr, sw = _scan(truth, seed=seed)
    est = estimate_panel(PRIOR, O, D, rr, sw, beam=BEAM)
    why = refusal(est, PRIOR)
    if why is None:
        e = _errors(est, truth)
        assert abs(e["offset_m"]) < 0.01, e      # issue 17: plane offset within 1 cm
        assert e["tilt_deg"] < 1.0, e             # and tilt within 1°
        assert e["corner_m"] < 0.02, e            # the edges put the corner within 2 cm
    else:
        assert isinstance(why, str) and why


def test_most_perturbed_scans_are_accepted():
    rng = np.random.default_rng(7)
    ok = 0
    for seed in range(30):
        v = rng.normal(size=3)
        truth = _truth(v / np.linalg.norm(v) * rng.uniform(0, 0.3), rng.uniform(-3, 3),
                       rng.uniform(-5, 5))
        O, D, r, sw = _scan(truth, seed=seed)
        ok += refusal(estimate_panel(PRIOR, O, D, r, sw, beam=BEAM), PRIOR) is None
    assert ok >= 27, ok   # measured 196/200 with this pattern (the rest refused with reasons)


def test_a_noisy_sensor_is_refused_for_its_residual():
    noisy = replace(VL53L1X_SHORT, noise_m=0.02)
    O, D, r, sw = _scan(_truth(), noisy)
    why = refusal(estimate_panel(PRIOR, O, D, r, sw), PRIOR)
    assert why is not None and ("residual" in why or "no plane" in why or "points" in why), why


def test_a_scan_that_sees_no_side_edge_is_refused():
    # the sweeps stop short of the panel's sides: only up-slope sweeps in the middle
    O, D, r, sw = _scan(_truth(), IDEAL)
    X = PRIOR.axes()[0]
    x = (O - PRIOR.corner_ned) @ X
    keep = (x > 0.15) & (x < W - 0.15)
    est = estimate_panel(PRIOR, O[keep], D[keep], r[keep], sw[keep])
    assert refusal(est, PRIOR) == "no side edge found (the cross-slope position is unknown)"
    assert refusal(est, PRIOR, FitLimits(need_side=False)) is None


def test_a_panel_of_another_size_is_refused_naming_both_sizes():
    O, D, r, sw = _scan(_truth(width=0.5), IDEAL)
    why = refusal(estimate_panel(PRIOR, O, D, r, sw), PRIOR)
    assert why is not None and why.startswith("measured width 0.50") and "0.650 m" in why, why


def test_no_panel_where_the_mission_says_is_refused():
    O, D, r, sw = _scan(None, IDEAL)          # only the ground (tilt 0, the prior says 20°)
    est = estimate_panel(PRIOR, O, D, r, sw)
    assert est is None
    assert "no plane found" in refusal(est, PRIOR)


def test_too_few_points_is_refused():
    O, D, r, sw = _scan(_truth(), IDEAL, spacing_m=0.06)
    why = refusal(estimate_panel(PRIOR, O, D, r, sw), PRIOR, FitLimits(min_points=60))
    assert why is not None and why.startswith("only "), why


def test_a_lone_dropout_is_not_an_edge():
    n = 40
    O = np.stack([np.linspace(0, 0.39, n), np.zeros(n), np.full(n, -1.0)], axis=1)
    D = np.tile([0.0, 0.0, 1.0], (n, 1))
    plane = PlaneFit(normal=np.array([0.0, 0.0, -1.0]), point=np.zeros(3),
                     inliers=np.ones(n, bool), rms_m=0.0)
    inl = plane.inliers.copy()
    inl[20] = False                          # a dropout mid-panel
    inl[33:] = False                         # the panel ends at x = 0.32..0.33
    hits = find_edges(O, D, np.zeros(n, int), replace(plane, inliers=inl))
    assert len(hits) == 1
    assert hits[0].point[0] == pytest.approx(0.325, abs=1e-9)
    assert hits[0].gap_m == pytest.approx(0.01, abs=1e-9)
    np.testing.assert_allclose(hits[0].step, [1, 0, 0], atol=1e-12)


def test_sensor_rays_follow_the_vehicle_pose():
    # heading east (yaw 90°), level: a sensor 0.5 m forward looking down-forward
    O, D = sensor_rays_ned([[1.0, 2.0, -3.0]], 0.0, 0.0, math.pi / 2, [0.5, 0.0, 0.1],
                           [1.0, 0.0, 1.0])
    np.testing.assert_allclose(O, [[1.0, 2.5, -2.9]], atol=1e-12)
    np.testing.assert_allclose(D, [[0.0, math.sqrt(0.5), math.sqrt(0.5)]], atol=1e-12)
    with pytest.raises(AlignmentError):
        sensor_rays_ned([[0, 0, 0]], 0, math.nan, 0, [0, 0, 0], [1, 0, 0])


def test_inputs_of_different_lengths_are_refused():
    O, D, r, sw = _scan(_truth(), IDEAL)
    with pytest.raises(AlignmentError):
        estimate_panel(PRIOR, O, D, r[:-1], sw)


def test_scan_duration_counts_samples_moves_and_settling():
    from mission.alignment import scan_duration_s
    O = np.array([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.02, 0.2, 0], [0.01, 0.2, 0.0]])
    sw = np.array([0, 0, 0, 1, 1])
    # 5 samples at 20 Hz, one move of 0.2 m at 0.2 m/s, one settle of 1 s
    assert scan_duration_s(sw, O) == pytest.approx(0.25 + 1.0 + 1.0)
    # each sweep's lag behind its ramp, and the moves after the last (up, then across)
    end = O[-1] + np.array([[0.0, 0.0, -0.4], [0.2, 0.0, -0.4]])
    assert scan_duration_s(sw, O, sweep_lag_s=0.5, end=end) == pytest.approx(
        0.25 + 2 * 0.5 + 1.0 + 1.0 + 3.0 + 1.0)
    assert scan_duration_s(sw, O, end=end, end_speed_m_s=0.6) == pytest.approx(
        0.25 + 1.0 + 1.0 + 1.0 + 1.0)
    with pytest.raises(AlignmentError):
        scan_duration_s(sw, O, sweep_lag_s=-1)
    with pytest.raises(AlignmentError):
        scan_duration_s(sw, O, rate_hz=0)


def test_bloom_of_a_disc_footprint():
    assert bloom(0.5) == pytest.approx(0.0, abs=1e-9)
    # (acos x - x sqrt(1 - x^2)) / pi = 0.2 at x = 0.4919
    assert bloom(0.2) == pytest.approx(0.4919, abs=1e-3)
    assert bloom(1e-6) == pytest.approx(1.0, abs=1e-3)


def test_edges_over_nothing_in_range_are_corrected_for_the_beams_bloom():
    # no ground at all: beyond the edges the beam sees nothing, the panel looks larger
    O, D, sw = scan_pattern(PRIOR)
    truth = _truth((0.05, 0.05, 0.0))
    quiet = replace(VL53L1X_SHORT, noise_m=0.0, noise_per_m=0.0, dropout_p=0.0)
    r = quiet.ranges(O, D, [truth], ground_down_m=None, rng=np.random.default_rng(0))
    raw = estimate_panel(PRIOR, O, D, r, sw)
    fixed = estimate_panel(PRIOR, O, D, r, sw, beam=BEAM)
    rho = 0.6 * math.tan(BEAM.half_angle_rad)        # footprint radius at the standoff
    assert raw.width_m - W > 0.5 * rho               # bloomed by about 2 x 0.53 rho
    # within the scan's 1 cm spacing and the 19-ray footprint's steps (the model's, not a disc)
    assert abs(fixed.width_m - W) < 0.02 and abs(fixed.length_m - L) < 0.02
    assert _errors(fixed, truth)["corner_m"] < 0.02


@pytest.mark.parametrize("dpos", [(0.0, 0.0, 0.0), (0.1, -0.15, 0.05)])
def test_a_coarse_sweep_says_where_the_panel_is_along_it(dpos):
    """The first sweep of each direction (coarse) gives the panel's extent along it, to trim
    the next ones (coarse-then-fine); the ground beyond the edges is not the panel."""
    truth = _truth(dpos, 2.0, 4.0)
    O, D, r, sw = _scan(truth, spacing_m=0.015, lines=2, cross_lines=2)   # as flown
    P = O + r[:, None] * D
    X, U, _ = PRIOR.axes()
    tc = np.asarray(truth.corner_ned) - PRIOR.corner_ned
    for k, across in ((0, False), (2, True)):
        got = sweep_extent(PRIOR, P[sw == k], across)
        assert got is not None
        lo, hi, height = got
        assert abs(height) < 0.12        # the panel's surface (moved 5-10 cm), not the ground
        if across:    # the true left/right edges along the cross sweep, about
            want = (tc @ X, tc @ X + W)
        else:
            want = (tc @ U, tc @ U + L)
        # the beam's footprint (~8 cm across at this standoff) blurs the ends
        assert abs(lo - want[0]) < 0.06 and abs(hi - want[1]) < 0.06, (k, got, want)
        # the next sweep of that direction keeps the found extent and 8 cm either side
        nxt = k + 1
        keep = fine_samples(PRIOR, O, D, sw, [nxt], got, across)
        assert keep[sw != nxt].all() and 0 < keep[sw == nxt].sum() < (sw == nxt).sum()
        Pn = (O + r[:, None] * D)[(sw == nxt) & keep]
        fine = sweep_extent(PRIOR, Pn, across)       # the trimmed sweep still sees it all
        assert fine is not None and abs(fine[0] - lo) < 0.05 and abs(fine[1] - hi) < 0.05
    # a coarse sweep across that saw only the ground beside the panel: not the panel when the
    # sweep up the slope saw the surface 0.3 m higher
    P = O + r[:, None] * D
    assert sweep_extent(PRIOR, P[sw == 2], True, height_m=height + 0.3) is None
    # a panel mostly outside the sweep: no clean run of its size, nothing to trim on
    far = _truth((0.0, 0.0, 0.0), 0.0, 0.0)
    O2, D2, sw2 = scan_pattern(replace(PRIOR, position_m=0.0), spacing_m=0.015, margin_m=0.0,
                               lines=2, cross_lines=2)
    half = (sw2 == 0) & (np.arange(sw2.size) < np.flatnonzero(sw2 == 0)[0] + 12)
    r2 = VL53L1X_SHORT.ranges(O2[half], D2[half], [far], ground_down_m=0.0,
                              rng=np.random.default_rng(1))
    assert sweep_extent(PRIOR, O2[half] + r2[:, None] * D2[half], False) is None


def test_a_coarse_sweep_across_takes_the_panel_not_the_ground_of_its_size_beside_it():
    """Across the slope the ground under a tilted panel runs level too: with the panel moved
    0.28 m along the sweep the ground before it is as long as the panel (0.66 m against
    0.65), and taken by length it placed the later sweeps off the panel (rooftop-3 R1 in
    bench/alignment.py --coarse-fine, refused). The piece nearest the sensor is the panel."""
    X, _U, _N = PRIOR.axes()
    truth = _truth(tuple(0.28 * X), 1.0, 2.0)
    O, D, sw = scan_pattern(PRIOR, spacing_m=0.0075, lines=2, cross_lines=2)
    ground = float(truth.corner_ned[2]) + 0.3
    r = VL53L1X_SHORT.ranges(O, D, [truth], ground, np.random.default_rng(0))
    P = O + r[:, None] * D
    got = sweep_extent(PRIOR, P[sw == 2], True)
    assert got is not None
    lo, hi, height = got
    assert abs(height) < 0.05 and abs(lo - 0.28) < 0.06 and abs(hi - 0.28 - W) < 0.06, got


def test_a_sweep_with_few_readings_inside_the_footprint_does_not_tilt_a_small_panel_away():
    """The tiny 0.30 x 0.25 m panel, moved 0.13 m up the slope: one sweep keeps only a couple
    of readings a footprint radius inside its run's ends; with its own offset they tilted the
    refit out of the prior's bounds ("no plane found", as a flight's scan was refused). The
    fit leaves such a sweep's interior out (MIN_SWEEP_INTERIOR) and falls back to the runs."""
    prior = PriorPose(np.array([2.0, 1.0, -0.3]), math.pi, math.radians(20), 0.30, 0.25, 0.3,
                      math.radians(3), math.radians(5))
    X, U, N = prior.axes()
    rng = np.random.default_rng(1)
    dx, du = rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15)
    c = prior.corner_ned + dx * X + du * U + rng.uniform(-0.05, 0.05) * N
    truth = Panel("A", tuple(c), math.pi + math.radians(rng.uniform(-4, 4)),
                  math.radians(20 + rng.uniform(-2, 2)), 0.30, 0.25)
    O, D, sw = scan_pattern(prior, spacing_m=0.0075, lines=2, cross_lines=2)
    # the vehicle's estimate wandering 1 cm between sweeps, 3 mm within
    walk = np.array([rng.normal(0, 0.01, 3) for _ in range(4)])[sw] + \
        rng.normal(0, 0.003, (len(O), 3))
    r = VL53L1X_SHORT.ranges(O - walk, D, [truth], ground_down_m=0.0, rng=rng)
    est = estimate_panel(prior, O, D, r, sw, beam=BEAM, sweep_offset_sigma_m=0.03)
    assert est is not None       # (refused, no plane, before)
    assert abs(math.degrees(est.tilt_rad - truth.tilt_rad)) < 1.0


def test_a_cluster_of_dropouts_on_the_panel_does_not_end_its_run():
    """Up to four readings missing in a row between inliers are bridged (row-12's 1.7 m panel
    was cut at 1.49 m by two: no end edge agreed, the panel refused); two readings off the
    plane still end the run, and so do five missing ones."""
    sw = np.zeros(30, int)
    inl = np.ones(30, bool)
    miss = np.zeros(30, bool)
    inl[10:13] = False
    miss[10:13] = True                      # three dropouts
    assert panel_runs(sw, inl, missing=miss).sum() == 27
    assert panel_runs(sw, inl).sum() == 17  # without knowing they are dropouts: cut
    off = inl.copy()
    off[20:22] = False                      # two readings off the plane (another surface)
    assert panel_runs(sw, off, missing=miss).sum() == 20 - 3
    inl5 = np.ones(30, bool)
    miss5 = np.zeros(30, bool)
    inl5[10:15] = False
    miss5[10:15] = True
    assert panel_runs(sw, inl5, missing=miss5).sum() == 15
