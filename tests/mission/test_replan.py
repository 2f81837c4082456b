"""The planner re-run on the estimated pose (issue 17): a panel that is not where the mission
says is scanned (the simulator's rangefinder model), found, and planned again; the new strokes
lie on the TRUE panel and cover it, where the mission's plan misses it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.alignment import estimate_panel, refusal, scan_pattern
from mission.cog import hexacopter_centre
from mission.kinematics import forward_kinematics
from mission.loader import mission_from_dict
from mission.planner import plan_mission
from mission.replan import estimated_panel, prior_pose, replan_panel
from sim_bridge.rangefinder import VL53L1X_SHORT
from sim_bridge.world import Panel as WorldPanel

MISSION = {"name": "t", "altitude_ref": "amsl", "origin": {"lat": 24.45, "lon": 54.37,
                                                          "alt_m": 12.0},
           "cleaning": {"transit_alt_m": 8},
           "pose_uncertainty": {"position_m": 0.3, "tilt_deg": 3, "azimuth_deg": 5},
           "panels": [{"id": "A", "corner": {"east_m": 1.0, "north_m": 2.0, "up_m": 0.3},
                       "azimuth_deg": 180, "tilt_deg": 20, "width_m": 0.65,
                       "length_m": 0.42}]}


def _brush_ned(m, pp, st):
    af = m.airframe
    pB = forward_kinematics(af, st.q_a).brush - hexacopter_centre(af)
    yaw = pp.segments[0].yaw_rad
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return st.hover_ned_m + pB[:, :1] * fwd + pB[:, 1:] * np.array([0, 0, 1.0])


def _on_truth(m, pp, truth):
    """(largest distance of any brush point from the true plane, m; covered share of the true
    panel by the brush footprints W_b x d_n, in the true panel frame)."""
    X, U, N = (np.asarray(a) for a in truth._axes)
    c = np.asarray(truth.corner_ned)
    W_b, d_n = m.cleaning.brush_width_m, m.airframe.brush.d_n_m
    gx, gu = np.meshgrid(np.linspace(0, truth.width_m, 41), np.linspace(0, truth.length_m, 41))
    covered = np.zeros(gx.shape, bool)
    worst = 0.0
    for st in pp.strokes:
        b = _brush_ned(m, pp, st) - c
        worst = max(worst, float(np.abs(b @ N).max()))
        x, u = b @ X, b @ U
        covered |= ((np.abs(gx - x.mean()) <= W_b / 2) & (gu >= u.min() - d_n / 2)
                    & (gu <= u.max() + d_n / 2))
    return worst, float(covered.mean())


@pytest.mark.parametrize("dpos,dtilt,daz", [((0.1, -0.2, -0.15), 2.5, -4.0),
                                            ((-0.2, 0.1, 0.1), -3.0, 5.0)])
def test_replanned_strokes_lie_on_the_true_panel_and_cover_it(dpos, dtilt, daz):
    m = mission_from_dict(MISSION)
    panel = m.panels[0]
    prior = prior_pose(panel)
    assert prior.position_m == 0.3 and prior.tilt_unc_rad == pytest.approx(math.radians(3))
    assert prior_pose(panel, 0.4).position_m == pytest.approx(0.5)   # 0.3 (+) 0.4
    truth = WorldPanel("A", tuple(panel.corner_ned_m + np.asarray(dpos)),
                       panel.azimuth_rad + math.radians(daz),
                       panel.tilt_rad + math.radians(dtilt), panel.width_m, panel.length_m)
    O, D, sw = scan_pattern(prior)
    r = VL53L1X_SHORT.ranges(O, D, [truth], 0.0, np.random.default_rng(5))
    est = estimate_panel(prior, O, D, r, sw)
    assert refusal(est, prior) is None
    pp = replan_panel(m, panel, est)
    assert pp.feasible, pp.reason
    assert pp.pose.tilt_rad == pytest.approx(est.tilt_rad)
    off, cov = _on_truth(m, pp, truth)
    assert off < 0.01, off           # the brush within 1 cm of the true surface everywhere
    assert cov >= 0.98, cov          # and the true panel covered
    # the mission's own plan, flown blind, misses the true panel by decimetres
    off0, cov0 = _on_truth(m, plan_mission(m).panels[0], truth)
    assert off0 > 0.05 and cov0 < cov


def test_an_estimate_the_workspace_cannot_clean_is_reported_with_the_reason():
    m = mission_from_dict(MISSION)
    panel = m.panels[0]
    prior = prior_pose(panel)
    O, D, sw = scan_pattern(prior)
    truth = WorldPanel("A", tuple(panel.corner_ned_m), panel.azimuth_rad, panel.tilt_rad,
                       panel.width_m, panel.length_m)
    est = estimate_panel(prior, O, D, VL53L1X_SHORT.ranges(O, D, [truth], 0.0,
                                                         np.random.default_rng(1)), sw)
    # an estimate far steeper than the arm can follow (the fit would refuse it: forced here)
    steep = estimated_panel(panel, est)
    from dataclasses import replace
    est2 = replace(est, tilt_rad=math.radians(74.0))
    pp = replan_panel(m, panel, est2)
    assert steep.pose_uncertainty is None and steep.id == "A"
    assert not pp.feasible and pp.reason.startswith("on the estimated pose: ")
