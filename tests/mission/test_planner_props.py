"""Property tests: every planned brush point is inside W_c, on the panel, and covers it."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.cog import hexacopter_centre
from mission.kinematics import forward_kinematics
from mission.loader import mission_from_dict
from mission.panels import panel_axes_ned
from mission.planner import plan_mission
from mission.workspace import workspace_masks

panels = st.fixed_dictionaries({
    "tilt": st.floats(0.0, 60.0),
    "az": st.floats(0.0, 359.9),
    "w": st.floats(0.1, 1.6),
    "L": st.floats(0.2, 2.0),
    "passes": st.integers(1, 2),
})


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=panels)
def test_every_planned_brush_point_is_inside_Wc_and_on_the_panel(p):
    data = {"name": "prop", "altitude_ref": "amsl",
            "origin": {"lat": 47.0, "lon": 8.0, "alt_m": 400.0},
            "cleaning": {"transit_alt_m": 10, "passes": p["passes"]},
            "panels": [{"id": "X", "corner": {"east_m": 3.0, "north_m": -2.0, "up_m": 0.5},
                        "azimuth_deg": p["az"], "tilt_deg": p["tilt"], "width_m": p["w"],
                        "length_m": p["L"]}]}
    m = mission_from_dict(data)
    af = m.airframe
    pp = plan_mission(m).panels[0]
    assert pp.feasible, pp.reason      # the f550 cleans any panel up to 60° in segments
    pnl = m.panels[0]
    R = panel_axes_ned(pnl.azimuth_rad)
    yaw = pp.segments[0].yaw_rad
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    W_b, d_n = m.cleaning.brush_width_m, af.brush.d_n_m
    X, U = np.meshgrid(np.linspace(0, pnl.width_m, 25), np.linspace(0, pnl.length_m, 25))
    covered = np.zeros(X.shape, bool)
    o = m.cleaning.min_overlap_m
    n_x = max(1, math.ceil(pnl.width_m / (W_b - o) - 1e-9))     # (17) on the strip W_S + o
    assert pp.n_strokes == len(pp.segments) * n_x * p["passes"]
    for s in pp.strokes:
        wm = workspace_masks(af, s.q_a)
        assert wm.Wc.all() and not wm.high_torque.any()
        fk = forward_kinematics(af, s.q_a)
        pB = fk.brush - hexacopter_centre(af)
        world = s.hover_ned_m + pB[:, :1] * fwd + pB[:, 1:] * np.array([0.0, 0.0, 1.0])
        rel = (world - pnl.corner_ned_m) @ R.T
        assert np.abs(rel[:, 2] - rel[:, 1] * math.tan(pnl.tilt_rad)).max() < 1e-6
        u = rel[:, 1] / math.cos(pnl.tilt_rad)
        covered |= ((np.abs(X - rel[0, 0]) <= W_b / 2 + 1e-9) & (U >= u.min() - d_n / 2 - 1e-9)
                    & (U <= u.max() + d_n / 2 + 1e-9))
        assert np.all(np.diff(s.t) > 0)
        assert (np.abs(np.diff(s.d_c)) / np.diff(s.t)).max() <= (
            m.cleaning.slider_speed_fraction * af.slider.max_speed_m_s * 1.0001)
    assert covered.all()
    assert pp.margin_mm >= m.cleaning.min_margin_m * 1000 - 1.0
