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
    plane_errors,
    refusal,
    scan_pattern,
    sensor_rays_ned,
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
