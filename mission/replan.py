"""The planner re-run on the panel as found (issue 17): eqs 15-19 on the estimated pose.

A panel whose pose the mission knows only roughly (``pose_uncertainty``) is scanned at the
approach and its pose estimated (:mod:`mission.alignment`); this module turns the mission's
panel into the prior the fit needs (:func:`prior_pose`), the estimate back into a mission
panel (:func:`estimated_panel`: the same id, size and line, the estimated corner, azimuth and
tilt), and plans it again (:func:`replan_panel`): the strokes (17), the hover points (19) in
the estimated F_S, the workspace check against W_c and the time scaling, exactly as the first
plan was made. A panel that the estimate makes uncleanable (W_c has no stroke for its slope)
comes back ``feasible=False`` with the planner's reason.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mission.alignment import PanelEstimate, PriorPose
from mission.loader import Mission, Panel
from mission.plan_io import PanelPlan
from mission.planner import plan_mission

__all__ = ["estimated_panel", "prior_pose", "replan_panel"]


def prior_pose(panel: Panel, vehicle_accuracy_m: float = 0.0) -> PriorPose:
    """What the mission says of ``panel`` and how well (its ``pose_uncertainty``; none: exact),
    as :class:`mission.alignment.PriorPose` (SI, mission-local NED).

    ``vehicle_accuracy_m``: how far the vehicle's own position may be off (the autopilot's
    stated accuracy, e.g. GPS_RAW_INT h_acc/v_acc): the scan looks for the panel where the
    vehicle believes it is, so the search window is the pose's uncertainty and the vehicle's
    added in quadrature (independent errors).
    """
    pu = panel.pose_uncertainty
    pos = pu.position_m if pu is not None else 0.0
    return PriorPose(corner_ned=np.asarray(panel.corner_ned_m, float).copy(),
                     azimuth_rad=float(panel.azimuth_rad), tilt_rad=float(panel.tilt_rad),
                     width_m=float(panel.width_m), length_m=float(panel.length_m),
                     position_m=float(np.hypot(pos, vehicle_accuracy_m)),
                     tilt_unc_rad=pu.tilt_rad if pu is not None else 0.0,
                     azimuth_unc_rad=pu.azimuth_rad if pu is not None else 0.0)


def estimated_panel(panel: Panel, est: PanelEstimate) -> Panel:
    """``panel`` at the estimated pose (corner NED m, azimuth and tilt rad); its size stays the
    mission's, its pose is now known (``pose_uncertainty`` None)."""
    return replace(panel, corner_ned_m=np.asarray(est.corner_ned, float).copy(),
                   azimuth_rad=float(est.azimuth_rad), tilt_rad=float(est.tilt_rad),
                   pose_uncertainty=None)


def replan_panel(mission: Mission, panel: Panel, est: PanelEstimate) -> PanelPlan:
    """The plan of ``panel`` on its estimated pose (eqs 15-19, the workspace check, the time
    scaling: :func:`mission.planner.plan_mission` on a one-panel mission)."""
    plan = plan_mission(replace(mission, panels=[estimated_panel(panel, est)]))
    pp = plan.panels[0]
    if not pp.feasible:
        pp.reason = f"on the estimated pose: {pp.reason}"
    return pp
