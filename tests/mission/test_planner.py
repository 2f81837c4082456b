"""The cleaning planner: brush on the panel, W_c, segments, timing, route, JSON, QGC."""

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from mission.cog import cog_shift_x, hexacopter_centre, static_law
from mission.kinematics import forward_kinematics
from mission.loader import load_mission, mission_from_dict
from mission.panels import panel_axes_ned, panel_surface_ned
from mission.plan_io import Plan
from mission.planner import L_x_star, plan_mission, route_order, time_scale
from mission.qgc import MAV_CMD_NAV_WAYPOINT, plan_to_qgc
from mission.workspace import workspace_masks

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def mission(panels, **cleaning):
    data = {"name": "t", "altitude_ref": "amsl",
            "origin": {"lat": 24.45, "lon": 54.37, "alt_m": 12.0},
            "cleaning": {"transit_alt_m": 8, **cleaning}, "panels": panels}
    return mission_from_dict(data)


_mission = mission


def panel(pid="A", east=1.0, north=2.0, up=0.3, az=180, tilt=20, w=0.65, L=0.42):
    return {"id": pid, "corner": {"east_m": east, "north_m": north, "up_m": up},
            "azimuth_deg": az, "tilt_deg": tilt, "width_m": w, "length_m": L}


@pytest.fixture(scope="module")
def rooftop():
    m = load_mission(EXAMPLES / "rooftop-3.yaml")
    return m, plan_mission(m)


@pytest.fixture(scope="module")
def row():
    m = load_mission(EXAMPLES / "row-12.yaml")
    return m, plan_mission(m)


def brush_world(m, pp, stroke):
    """Brush points of a stroke in mission NED from A's FK, the hover point and the yaw."""
    af = m.airframe
    fk = forward_kinematics(af, stroke.q_a)
    pB = fk.brush - hexacopter_centre(af)                 # F_B, x forward, z down
    yaw = pp.segments[0].yaw_rad
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return stroke.hover_ned_m + pB[:, :1] * fwd + pB[:, 1:] * np.array([0, 0, 1.0]), fk


def test_rooftop_plans_fully(rooftop):
    """With the auto 40 mm end overrun the 0.42 m panels need two segments (the longest stroke
    one hover point sweeps at 20° is ~0.30 m); with the paper's ends one segment does."""
    m, plan = rooftop
    assert m.cleaning.end_overrun_m == pytest.approx(0.040)
    assert [p.feasible for p in plan.panels] == [True, True, True]
    for p in plan.panels:
        assert len(p.segments) == 2
        assert p.margin_mm >= m.cleaning.min_margin_m * 1000 - 1e-9
        assert p.duration_s > 0 and 0 < p.max_cog_shift_pct < 100
    assert sorted(plan.route) == ["R1", "R2", "R3"]
    data = yaml.safe_load((EXAMPLES / "rooftop-3.yaml").read_text())
    data["cleaning"]["end_overrun_m"] = 0.0
    paper = plan_mission(mission_from_dict(data))
    assert [len(p.segments) for p in paper.panels] == [1, 1, 1]


@pytest.mark.parametrize("e", [0.0, 0.01, 0.03])
def test_strokes_run_past_the_ends_by_the_overrun(e):
    """The brush point travels u ∈ [d_n/2 − e, L_S − d_n/2 + e] (surface distance up the
    slope): the brush (d_n long along the slope) overhangs both edges by e."""
    m = mission([panel(L=0.42)], end_overrun_m=e)
    plan = plan_mission(m)
    pp = plan.panels[0]
    d_n = m.airframe.brush.d_n_m
    lo = min(float(seg.u_range_m[0]) for seg in pp.segments)
    hi = max(float(seg.u_range_m[1]) for seg in pp.segments)
    assert lo == pytest.approx(d_n / 2 - e, abs=1e-9)
    assert hi == pytest.approx(0.42 - d_n / 2 + e, abs=1e-9)
    ca = math.cos(math.radians(20))
    u = np.concatenate([st.brush_panel[:, 1] / ca for st in pp.strokes])
    assert u.min() == pytest.approx(d_n / 2 - e, abs=1e-6)
    assert u.max() == pytest.approx(0.42 - d_n / 2 + e, abs=1e-6)


def test_brush_lies_on_the_panel_along_every_stroke(rooftop, row):
    # MODEL-NOTES 13: the signs of (16)/(18) fixed once; checked through A's FK independently
    for m, plan in (rooftop, row):
        for pnl in m.panels:
            pp = plan.panel(pnl.id)
            R = panel_axes_ned(pnl.azimuth_rad)
            for st in pp.strokes:
                world, fk = brush_world(m, pp, st)
                rel = (world - pnl.corner_ned_m) @ R.T      # coordinates in F_S
                height = rel[:, 2] - rel[:, 1] * math.tan(pnl.tilt_rad)
                assert np.abs(height).max() < 1e-6          # on the panel plane
                assert np.all(rel[:, 0] >= -1e-9) and np.all(rel[:, 0] <= pnl.width_m + 1e-9)
                u = rel[:, 1] / math.cos(pnl.tilt_rad)
                assert u.min() >= -1e-9 and u.max() <= pnl.length_m + 1e-9
                np.testing.assert_allclose(rel[:, :2], st.brush_panel, atol=1e-6)
                expect = panel_surface_ned(pnl.corner_ned_m, pnl.azimuth_rad, pnl.tilt_rad,
                                           st.brush_panel[:, 0], u)
                np.testing.assert_allclose(world, expect, atol=1e-6)
                # the brush tilt error against the slope (psi_n target -alpha_S)
                err = np.abs(fk.psi_n + pnl.tilt_rad)
                assert math.degrees(err.max()) <= pp.max_tilt_error_deg + 1e-6
                assert pp.max_tilt_error_deg <= math.degrees(m.cleaning.max_brush_tilt_rad) + 0.3


def test_every_planned_configuration_is_in_Wc(rooftop, row):
    for m, plan in (rooftop, row):
        for pp in plan.panels:
            for st in pp.strokes:
                wm = workspace_masks(m.airframe, st.q_a)
                assert wm.Wc.all() and not wm.high_torque.any()


def test_strokes_cover_the_panel(rooftop, row):
    for m, plan in (rooftop, row):
        W_b, d_n = m.cleaning.brush_width_m, m.airframe.brush.d_n_m
        for pnl in m.panels:
            pp = plan.panel(pnl.id)
            X, U = np.meshgrid(np.linspace(0, pnl.width_m, 41), np.linspace(0, pnl.length_m, 41))
            covered = np.zeros(X.shape, bool)
            ca = math.cos(pnl.tilt_rad)
            for st in pp.strokes:
                x = st.brush_panel[0, 0]
                u = st.brush_panel[:, 1] / ca
                # brush footprint: W_b across, d_n along the slope centred on the brush point
                covered |= ((np.abs(X - x) <= W_b / 2 + 1e-9) & (U >= u.min() - d_n / 2 - 1e-9)
                            & (U <= u.max() + d_n / 2 + 1e-9))
            assert covered.all(), pnl.id


def test_long_panels_split_into_segments(row):
    m, plan = row
    pp = plan.panels[0]
    assert pp.feasible and len(pp.segments) >= 3
    d_n = m.airframe.brush.d_n_m
    u = [s.u_range_m for s in pp.segments]
    e = m.cleaning.end_overrun_m
    assert u[0][0] == pytest.approx(d_n / 2 - e)
    assert u[-1][1] == pytest.approx(1.7 - d_n / 2 + e)
    for a, b in itertools.pairwise(u):
        assert a[1] == pytest.approx(b[0])                 # contiguous
    # each segment hovers one segment length further up the slope (same x)
    ell = pp.stroke_length_m
    tilt = m.panels[0].tilt_rad
    for s0, s1 in itertools.pairwise(pp.segments):
        dp = np.subtract(s1.hover_offset_m, s0.hover_offset_m)
        np.testing.assert_allclose(dp, [ell * math.cos(tilt), ell * math.sin(tilt)], atol=1e-12)
    # alternate up/down over the whole panel (the arm path is continuous)
    dirs = [s.direction for s in pp.strokes]
    assert dirs == ["up" if i % 2 == 0 else "down" for i in range(len(dirs))]
    for a, b in itertools.pairwise(pp.strokes):
        np.testing.assert_allclose(a.q_a[-1], b.q_a[0])    # the arm waits where it stopped


def test_time_scaling_respects_slider_servo_and_cog(rooftop):
    m, plan = rooftop
    af, cl = m.airframe, m.cleaning
    v_sl = cl.slider_speed_fraction * af.slider.max_speed_m_s
    assert af.slider.max_speed_m_s * 1000 == pytest.approx(13.4, abs=0.05)
    w = math.radians(af.servo.max_speed_deg_s)
    lo, hi = cl.cog_bounds_m
    for pp in plan.panels:
        for st in pp.strokes:
            dt = np.diff(st.t)
            assert np.all(dt > 0)
            v = np.abs(np.diff(st.d_c)) / dt
            assert v.max() <= v_sl * 1.0001
            qd = np.diff(st.q_a, axis=0) / dt[:, None]
            assert np.abs(qd).max() <= w * 1.0001
            qdd = np.diff(qd, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
            assert np.abs(qdd).max() <= math.radians(af.servo.max_accel_deg_s2) * 1.05
            np.testing.assert_allclose(st.d_c, static_law(af, st.q_a), atol=1e-12)
            assert np.all((st.cog_shift_m >= lo - 1e-9) & (st.cog_shift_m <= hi + 1e-9))
            assert st.duration_s == pytest.approx(st.t[-1])
        # the slider is what limits these strokes ("On-During")
        st = pp.strokes[0]
        assert (np.abs(np.diff(st.d_c)) / np.diff(st.t)).max() >= 0.9 * v_sl
    shift = cog_shift_x(af, plan.panels[0].strokes[0].q_a, plan.panels[0].strokes[0].d_c)
    assert plan.panels[0].max_cog_shift_pct >= np.abs(shift).max() / L_x_star(af) * 100 - 1e-9


def test_L_x_star_from_section_VI(rooftop):
    m, _ = rooftop
    assert L_x_star(m.airframe) * 100 == pytest.approx(58.48, abs=0.01)


def test_slower_slider_and_stroke_speed_take_longer():
    fast = plan_mission(mission([panel()])).panels[0]
    slow = plan_mission(mission([panel()], slider_speed_fraction=0.4)).panels[0]
    assert slow.strokes[0].duration_s > 1.8 * fast.strokes[0].duration_s
    crawl = plan_mission(mission([panel()], stroke_speed_m_s=0.005)).panels[0]
    assert crawl.strokes[0].duration_s >= fast.stroke_length_m / 0.005


def test_time_scale_pure_limits():
    # a straight joint ramp: the servo speed bound gives a trapezoid of the right length
    N = 201
    q = np.stack([np.linspace(0, 1, N), np.zeros(N)], axis=-1)[None]
    d = np.zeros((1, N))
    t, v = time_scale(np.array([1.0 / (N - 1)]), q, d, np.ones((1, N)), np.zeros((1, N)),
                      omega_max=0.5, alpha_max=1.0, v_slider=1.0, lag_s=0.0, v_stroke=None)
    # rest to rest: 1 rad at 0.5 rad/s; half of 1 rad/s^2 for the path acceleration (the other
    # half is kept for the curvature term, zero here): 1 s up, 1 s cruise, 1 s down
    assert t[0, -1] == pytest.approx(3.0, rel=0.02)
    assert v.max() == pytest.approx(0.5)


def test_uncleanable_panel_reported_rest_plans():
    m = mission([panel("ok"), panel("steep", east=4.0, tilt=75, L=0.6)], max_brush_tilt_deg=15)
    plan = plan_mission(m)
    ok, steep = plan.panel("ok"), plan.panel("steep")
    assert ok.feasible and not steep.feasible
    assert steep.reason and "75.0° slope" in steep.reason
    assert plan.route == ["ok"] and not steep.segments
    back = Plan.from_json(plan.to_json())
    assert back == plan and back.panel("steep").reason == steep.reason


def test_fixed_hover_offsets_are_used_or_refused():
    # the paper's ends: one segment whatever the offsets, so the margins compare like for like
    def mission(panels, **kw):
        return _mission(panels, end_overrun_m=0.0, **kw)

    auto = plan_mission(mission([panel()])).panels[0]
    dy, dz = auto.segments[0].hover_offset_m
    fixed = plan_mission(mission([panel()], hover_offset_y_m=round(dy, 3),
                                 hover_offset_z_m=round(dz, 3))).panels[0]
    assert fixed.feasible
    assert fixed.segments[0].hover_offset_m == pytest.approx((round(dy, 3), round(dz, 3)),
                                                            abs=1e-9)
    assert fixed.margin_mm <= auto.margin_mm + 1.0         # auto maximises the margin
    # auto is a maximum: nudging the hover point in any direction does not increase the margin
    for ey, ez in ((0.01, 0), (-0.01, 0), (0, 0.01), (0, -0.01)):
        nb = plan_mission(mission([panel()], hover_offset_y_m=dy + ey,
                                  hover_offset_z_m=dz + ez)).panels[0]
        assert not nb.feasible or nb.margin_mm <= auto.margin_mm + 1.0
    bad = plan_mission(mission([panel()], hover_offset_y_m=2.0, hover_offset_z_m=2.0)).panels[0]
    assert not bad.feasible and "hover offsets" in bad.reason


def test_route_nearest_neighbour_and_2opt():
    rng = np.random.default_rng(0)
    ang = rng.permutation(np.linspace(0, 2 * np.pi, 24, endpoint=False))
    pts = np.stack([10 + 5 * np.cos(ang), 5 * np.sin(ang)], axis=-1)
    order = route_order(pts)
    assert sorted(order) == list(range(24))
    tour = np.vstack([[0, 0], pts[order], [0, 0]])
    length = np.hypot(*np.diff(tour, axis=0).T).sum()
    # the optimum visits the circle in angular order: perimeter-ish plus the two legs
    ring = np.vstack([pts[np.argsort(ang)]])
    best = np.hypot(*np.diff(np.vstack([ring, ring[:1]]), axis=0).T).sum()
    assert length <= best + 2 * 15.0 + 1e-6


def test_waypoints_transit_above_then_descend(rooftop):
    m, plan = rooftop
    w = plan.waypoints
    assert w[0].kind == "transit" and w[-1].kind == "home"
    for a, b in itertools.pairwise(w):
        if b.kind == "hover":
            assert a.kind == "transit"
            np.testing.assert_allclose(a.ned_m[:2], b.ned_m[:2])      # straight down
            assert a.ned_m[2] == pytest.approx(-m.cleaning.transit_alt_m)
            assert b.ned_m[2] > a.ned_m[2]
    assert [x.panel_id for x in w if x.kind == "hover"] == plan.route


def test_json_round_trip_identical(rooftop):
    _, plan = rooftop
    text = plan.to_json()
    back = Plan.from_json(text)
    assert back == plan
    assert back.to_json() == text
    s0, b0 = plan.panels[0].strokes[3], back.panels[0].strokes[3]
    assert np.array_equal(s0.q_a, b0.q_a) and np.array_equal(s0.t, b0.t)
    d = json.loads(text)["panels"][0]
    for key in ("id", "feasible", "reason", "segments", "strokes", "duration_s",
                "max_cog_shift_pct", "margin_mm", "profiles", "segment_plans"):
        assert key in d
    # 0.65 m panel, 0.10 m brush, auto overlap 2 x 15 mm: (0.65 + 0.03) strip, 10 strokes
    # (the paper's (17) without the overlap gives 7), in each of the 2 segments the auto
    # 40 mm end overrun needs
    cols = [seg["strokes"] for seg in d["segment_plans"]]
    assert [len(c["x_S_m"]) for c in cols] == [10, 10]
    assert d["strokes"] == 20 and d["segments"] == 2


def test_hover_lat_lon_match_ned(rooftop):
    import pymap3d

    m, plan = rooftop
    for st in plan.panels[2].strokes:
        ned = pymap3d.geodetic2ned(*st.hover_lla, *m.origin)
        np.testing.assert_allclose(ned, st.hover_ned_m, atol=1e-6)


def test_qgc_plan_structure(rooftop):
    m, plan = rooftop
    q = plan_to_qgc(plan)
    assert q["fileType"] == "Plan" and q["version"] == 1
    mi = q["mission"]
    assert mi["plannedHomePosition"] == list(m.origin)
    items = mi["items"]
    n_hover = sum(p.n_strokes for p in plan.panels if p.feasible)
    assert len(items) == len(plan.waypoints) - len(plan.route) + n_hover
    assert all(it["command"] == MAV_CMD_NAV_WAYPOINT and it["type"] == "SimpleItem"
               and it["frame"] == 3 for it in items)
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    first = plan.ordered_panels()[0].strokes[0]
    above, hov = items[1], items[2]
    assert above["params"][4:6] == pytest.approx(hov["params"][4:6], abs=1e-8)   # from above
    assert hov["params"][4:6] == [first.hover_lla[0], first.hover_lla[1]]
    assert hov["params"][6] == pytest.approx(first.hover_lla[2] - m.origin[2], abs=1e-3)
    assert hov["params"][0] == pytest.approx(first.duration_s, abs=0.01)
    assert items[0]["params"][6] == pytest.approx(m.cleaning.transit_alt_m, abs=1e-3)
    json.dumps(q)


def test_progress_callback_and_chunks():
    m = mission([panel("a"), panel("b", east=3.0), panel("c", east=5.0)])
    calls = []
    plan = plan_mission(m, progress=lambda done, total: calls.append((done, total)), chunk=2)
    assert calls == [(2, 3), (3, 3)]
    assert [p.id for p in plan.panels] == ["a", "b", "c"]
    one = plan_mission(m, chunk=1024)
    assert one == plan                          # chunking does not change the plan


def test_hover_points_satisfy_paper_eq19_in_earth_axes(rooftop):
    # (19) expresses Δp in F_E (east-north-up): Δp_x = sec ψ_S x_i − tan ψ_S Δp_y and
    # x_n(s) = y_i(s) + tan ψ_S x_i − sec ψ_S Δp_y (the brush ahead of the drone, in F_B once
    # p_M^B is restored, MODEL-NOTES 13); z_n(s) = z_i(s) − Δp_z (z up).
    from mission.geodesy import ned_to_enu

    m, plan = rooftop
    pnl = next(p for p in m.panels if p.id == "R3")          # azimuth 200°: ψ_S = −20°
    psi_S = pnl.psi_S_rad
    assert math.degrees(psi_S) == pytest.approx(-20.0)
    af = m.airframe
    for st in plan.panel("R3").strokes:
        dp = ned_to_enu(st.hover_ned_m - pnl.corner_ned_m)   # Δp in F_E
        x_i = st.x_S_m
        assert dp[0] == pytest.approx(x_i / math.cos(psi_S) - math.tan(psi_S) * dp[1], abs=1e-9)
        fk = forward_kinematics(af, st.q_a)
        pB = fk.brush - hexacopter_centre(af)
        y_i = st.brush_panel[:, 1]
        z_i = math.tan(pnl.tilt_rad) * y_i
        np.testing.assert_allclose(pB[:, 0], y_i + math.tan(psi_S) * x_i
                                   - dp[1] / math.cos(psi_S), atol=1e-6)
        np.testing.assert_allclose(-pB[:, 1], z_i - dp[2], atol=1e-6)
