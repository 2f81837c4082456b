"""Workspace constraints A1-A3, W_c, high-torque flag, and the Fig. 8 comparison."""

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.cog import slider_limits, static_slider_setpoint
from mission.errors import KinematicsError
from mission.jacobians import brush_jacobian
from mission.kinematics import PAPER_BRANCH, forward_kinematics, inverse_kinematics, servo_to_link
from mission.workspace import (
    FIG8_CASES,
    _filled_area,
    airframe_variant,
    clearance_mask,
    config_fraction,
    config_grid,
    explain_infeasible,
    fig8_comparison,
    fig8_gains,
    joint_torques,
    polygon_area,
    rail_cog_for_length,
    region_area,
    region_margin,
    servo_range_mask,
    workspace_masks,
    workspace_summary,
)

AF = load_airframe("paper-bench")
F550 = load_airframe("f550")
Q0 = servo_to_link(np.radians([105.0, 115.0]))


def test_servo_range_a1():
    q = servo_to_link(np.radians([[0, 0], [180, 180], [90, 90], [-1, 90], [90, 181]]))
    assert list(servo_range_mask(AF, q)) == [True, True, True, False, False]


def test_clearance_a2_corrected_eq3():
    grid = config_grid(AF, 60)
    a2 = clearance_mask(AF, grid)
    fk = forward_kinematics(AF, grid)
    J = AF.joint_positions
    L = AF.link_lengths
    lowest = -0.0671   # the hexacopter's lowest point in F_M (z down), both joints agree
    el1_z = J[0, 1] + L[0] * np.sin(fk.q[..., 0])
    el2_z = J[1, 1] + L[1] * np.sin(fk.q[..., 1])
    tip_z = fk.tip[..., 1]
    expect = (np.minimum(el1_z, tip_z) > lowest + 1e-4) & (np.minimum(el2_z, tip_z) > lowest + 1e-4)
    near = (np.abs(np.minimum(el1_z, tip_z) - lowest) < 2e-4) | (
        np.abs(np.minimum(el2_z, tip_z) - lowest) < 2e-4)
    assert np.array_equal(a2[~near], expect[~near])
    assert a2.any() and (~a2).any()
    # link 1 straight up (servo 270° would be link -90°) hits the frame
    assert not clearance_mask(AF, np.array([-math.pi / 2, math.pi / 2]))
    assert clearance_mask(AF, Q0)


def test_a3_and_wc():
    grid = config_grid(AF, 80)
    af = airframe_variant(AF, reference="x_M")    # Table 2's masses about the hexacopter centre
    m = workspace_masks(af, grid)
    lo, hi = slider_limits(af)
    assert np.all((m.d_c >= lo) & (m.d_c <= hi))
    assert np.all(np.abs(m.cog_shift[m.A3]) <= af.cog.eps_upper_m + 1e-15)
    assert np.array_equal(m.Wc, m.A1 & m.A2 & m.A3 & m.assembles)
    # where the static law is not saturated the CoG shift is exactly zero, so A3 holds
    d_star = static_slider_setpoint(af, grid)
    free = (d_star > lo) & (d_star < hi)
    assert free.any()
    assert np.all(m.A3[free])
    assert np.abs(m.cog_shift[free]).max() < 1e-12
    # a tighter eps can only shrink A3
    tight = workspace_masks(airframe_variant(af, eps_m=0.005), grid)
    assert np.all(m.A3 | ~tight.A3) and tight.A3.sum() < m.A3.sum()
    # without the slider the bound applies to the bare arm: far fewer configurations
    bare = workspace_masks(af, grid, slider=False)
    assert np.all(np.isnan(bare.d_c))
    assert bare.Wc.sum() < 0.2 * m.Wc.sum()


def test_bench_reference_holds_the_initial_pose():
    """paper-bench's static law holds the CoG of its initial pose (section III-A's t = 0
    reference, cog.reference = "initial-pose"): that pose needs d_c = 7.5 cm, shifts nothing and
    lies in W_c; Table 3's final poses need 18.5-40.1 cm (IV saturates at 37.7 cm, leaving a
    1.9 mm shift, inside ε)."""
    from mission.cog import cog_reference, static_law, system_cog

    assert cog_reference(AF) == pytest.approx(float(system_cog(AF, Q0, 0.075)[0]), abs=1e-12)
    assert float(static_law(AF, Q0)) == pytest.approx(0.075, abs=1e-9)
    m = workspace_masks(AF, Q0)
    assert abs(float(m.cog_shift)) < 1e-12 and bool(m.Wc)
    assert cog_reference(F550) == F550.base.x_M_m


def test_joint_torques_are_jacobian_transpose_and_do_virtual_work():
    F = np.array([1.5, -3.0])
    tau = joint_torques(AF, Q0, F)
    assert tau == pytest.approx(brush_jacobian(AF, Q0)[:2].T @ F)
    dq = np.array([1e-6, -2e-6])
    dp = forward_kinematics(AF, Q0 + dq).brush - forward_kinematics(AF, Q0 - dq).brush
    assert tau @ (2 * dq) == pytest.approx(F @ dp, rel=1e-6)


def test_high_torque_region_is_near_q3_eq_q4():
    grid = config_grid(AF, 150)
    m = workspace_masks(AF, grid)
    fk = forward_kinematics(AF, grid)
    s34 = np.abs(np.sin(fk.q[..., 2] - fk.q[..., 3]))
    assert m.high_torque.any()
    # every high-torque configuration is near-singular; well away from it, none is
    assert np.all(s34[m.high_torque] < 0.3)
    assert not m.high_torque[s34 > 0.5].any()
    tau_max = np.abs(m.torque).max(axis=-1)
    assert np.array_equal(m.high_torque, m.assembles & (tau_max > AF.servo.stall_torque_nm))
    # a bigger contact force grows the region
    big = workspace_masks(AF, grid, force_F_M=np.array([0.0, -10.0]))
    assert big.high_torque.sum() > m.high_torque.sum()


def test_contour_area_of_a_known_annulus_converges_at_second_order():
    """The contour machinery on a field with a known answer: the annulus 0.1 < r < 0.3 m
    (π(0.3² − 0.1²) m², the hole subtracted), on three grids."""
    exact = math.pi * (0.3 ** 2 - 0.1 ** 2)
    errs = []
    for n in (41, 81, 161):
        g = np.linspace(-0.4, 0.4, n)
        X, Z = np.meshgrid(g, g)
        r = np.hypot(X, Z)
        area, reach, outers = _filled_area(g, g, np.minimum(0.3 - r, r - 0.1))
        errs.append(abs(area - exact))
        assert reach == pytest.approx(0.3, abs=1e-3) and len(outers) == 1
    # linear interpolation of a smooth boundary: the error falls ~4x per halving of the step
    assert errs[2] < 0.35 * errs[1] < 0.35 ** 2 * errs[0] * 1.2
    assert errs[2] / exact < 2e-4
    assert polygon_area(np.array([[0, 0], [2, 0], [2, 1], [0, 1]])) == pytest.approx(2.0)


@pytest.mark.parametrize("af", [F550, AF], ids=["f550", "paper-bench"])
def test_region_areas_converge_with_the_grid(af):
    """Three grid sizes: the W_c and A1 ∩ A2 areas change by less than 0.5 % between the two
    finest (stated tolerance; measured 0.06 % f550, 0.28 % paper-bench), and at least 2x less
    than between the two coarsest (measured ~4x: the second order of a linearly interpolated
    boundary). The old 5 mm raster overstated small regions by 5-11 % and did not converge."""
    for region in ("Wc", "A1A2"):
        a = [region_area(af, region, n).area_m2 for n in (100, 200, 400)]
        assert abs(a[2] - a[1]) / a[2] < 5e-3, (region, a)
        assert 2 * abs(a[2] - a[1]) < abs(a[1] - a[0]) + 1e-7, (region, a)
    r = [region_area(af, "Wc", n).reach_mm for n in (100, 200, 400)]
    assert abs(r[2] - r[1]) < 0.5   # mm


def test_margin_field_agrees_with_the_configuration_masks():
    """A brush point has margin > 0 exactly when one of its IK configurations on the paper's
    branch is inside W_c by :func:`workspace_masks` (checked on random points, away from the
    boundary where the two may round differently)."""
    rng = np.random.default_rng(11)
    for af in (F550, AF):
        p = np.stack([rng.uniform(-0.3, 0.7, 3000), rng.uniform(-0.3, 0.7, 3000)], axis=-1)
        m = region_margin(af, p, "Wc")
        ik = inverse_kinematics(af, p)
        inside = np.zeros(len(p), dtype=bool)
        for k in range(4):
            ok = ik.ok[:, k] & (ik.branch[:, k] == PAPER_BRANCH)
            qa = np.where(ok[:, None], ik.q[:, k, :2], 1.0)
            inside |= ok & workspace_masks(af, qa).Wc
        clear = np.abs(m) > 1e-3
        assert clear.sum() > 2500 and inside.any() and (~inside).any()
        assert np.array_equal(m[clear] > 0, inside[clear])
        # the region's W_c polygons contain the configuration samples of W_c
        ra = region_area(af, "Wc", 200)
        from matplotlib.path import Path

        q = config_grid(af, 120)
        wc = workspace_masks(af, q)
        pts = wc.brush[wc.Wc]
        hit = np.zeros(len(pts), dtype=bool)
        for poly in ra.polygons:
            hit |= Path(poly).contains_points(pts)
        # the misses are samples on the boundary (the grid's edges of A1 among them, the A3
        # edge of the thin bench W_c), within a few grid steps of a contour vertex
        assert hit.mean() > 0.9
        verts = np.concatenate(ra.polygons)
        far = np.hypot(*(pts[~hit][:, None, :] - verts[None, :, :]).transpose(2, 0, 1)).min(1)
        assert np.all(far < 3 * ra.step_m), far.max()


def test_config_fraction_converges_and_matches_the_grid_count():
    fr = [config_fraction(F550, n) for n in (100, 200, 400)]
    assert abs(fr[2] - fr[1]) < 5e-4
    m = workspace_masks(F550, config_grid(F550, 400))
    counted = m.Wc.sum() / (m.assembles & m.A1).size
    assert fr[2] == pytest.approx(counted, abs=5e-3)


def test_explain_infeasible():
    assert explain_infeasible(F550, Q0) == []
    assert explain_infeasible(AF, Q0) == []        # the bench holds its initial pose
    # the 100 g bench counterweight cannot hold the initial pose over the hexacopter centre
    why = explain_infeasible(airframe_variant(AF, reference="x_M"), Q0)
    assert why == ["A3: CoG offset 90.4 mm outside [-20, 20] mm (slider at 37.73 cm)"]
    why = explain_infeasible(AF, servo_to_link(np.radians([190.0, 115.0])))
    assert any(w.startswith("A1:") and "190.0" in w for w in why)
    why = explain_infeasible(AF, np.array([-math.pi / 2, math.pi / 2]))
    assert any(w.startswith("A2: chain 1") and "-67.1 mm" in w for w in why)
    why = explain_infeasible(F550, Q0, slider=False)
    assert len(why) == 1 and why[0].startswith("A3: CoG offset") and "without" in why[0]


def test_variant_rejects_bad_values():
    with pytest.raises(KinematicsError, match="must exceed"):
        airframe_variant(AF, slider_length_m=0.01)
    with pytest.raises(KinematicsError, match="positive"):
        airframe_variant(AF, eps_m=0.0)
    with pytest.raises(KinematicsError, match="reference"):
        airframe_variant(AF, reference="hook")
    v = airframe_variant(AF, slider_length_m=0.8, x_M_m=0.0, eps_m=0.01)
    assert (v.slider.L_s_m, v.base.x_M_m, v.cog.eps_upper_m) == (0.8, 0.0, 0.01)
    assert AF.slider.L_s_m == 0.4        # the original is untouched


def test_rail_cog_follows_the_rail_length():
    """The airframe file puts the rail's CoG mid-rail, the rail starting at joint 1 (x = J1_x −
    d_x) and running back: an 800 mm rail's CoG is 200 mm further back than the 400 mm one's."""
    start = AF.joint_positions[0, 0] - AF.slider.d_x_m
    assert AF.slider.rail_cog_m[0] == pytest.approx(start - 0.200, abs=1e-4)
    for L_s in (0.2, 0.4, 0.8):
        assert rail_cog_for_length(AF, L_s) == pytest.approx((start - L_s / 2,
                                                              AF.slider.rail_cog_m[1]), abs=1e-4)
        assert airframe_variant(AF, slider_length_m=L_s).slider.rail_cog_m == \
            pytest.approx(rail_cog_for_length(AF, L_s))


@pytest.fixture(scope="module")
def fig8():
    return {name: fig8_comparison(af, n=150) for name, af in
            (("paper-bench", AF), ("f550", F550))}


def test_fig8_print_and_shape(fig8):
    lines = ["airframe     case                          x_M mm  W_c m²   A/A1  reach mm"]
    for name, rows in fig8.items():
        assert [(r.label, r.x_M_m, r.compensation) for r in rows] == \
            [(c[0], c[2], c[3]) for c in FIG8_CASES]
        for r in rows:
            lines.append(f"{name:12} {r.label:29} {r.x_M_m * 1000:6.0f} "
                         f"{r.constrained_area_m2:7.4f} {r.config_fraction:6.3f} "
                         f"{r.forward_reach_mm:8.1f}")
            assert r.constrained_area_m2 <= r.clear_area_m2 + 1e-12
            assert r.grid_n == 150
    print("\n" + "\n".join(lines))


def test_fig8_slider_extends_the_workspace_forwards(fig8):
    for rows in fig8.values():
        by = {(r.label, r.x_M_m): r for r in rows}
        for x_M in (0.0, -0.050):
            bare = by[("no slider", x_M)]
            fixed = by[("L_s = 400 mm, fixed at start", x_M)]
            s400 = by[("L_s = 400 mm", x_M)]
            # section III-B2: "heavily restricted in the forwards motion" without the slider
            assert s400.forward_reach_mm > bare.forward_reach_mm + 250
            assert s400.constrained_area_m2 > 3 * bare.constrained_area_m2
            # moving the counterweight beats leaving it at the rail's start
            assert s400.forward_reach_mm > fixed.forward_reach_mm + 70
            assert s400.constrained_area_m2 > fixed.constrained_area_m2


def test_fig8_rail_length_with_the_rail_cog_mid_rail(fig8):
    """What a longer rail does once its CoG sits mid-rail (200 mm further back for 800 mm).

    Flight build (0.5 kg battery, the mass Fig. 8 most likely used): the 400 mm rail has the
    larger configuration space and W_c at both x_M, as the paper reports ("when L_s = 400 mm, the
    configuration space is further expanded ... shortening the slider is desirable to prevent
    tipping on the left"): the long rail's static moment (260 g × 200 mm) pulls the CoG back, so
    poses with the brush near or behind the base can no longer be balanced (the counterweight
    would have to pass the rail's front end). Its extra travel still lets the brush reach as far
    or farther forward. Bench build (100 g): the counterweight is too light for the static moment
    to matter much and the extra travel is what limits it, so the 800 mm rail wins everywhere.
    """
    for x_M in (0.0, -0.050):
        by = {(r.label, r.x_M_m): r for r in fig8["f550"]}
        s800, s400 = by[("L_s = 800 mm", x_M)], by[("L_s = 400 mm", x_M)]
        assert s400.config_fraction > s800.config_fraction
        assert s400.constrained_area_m2 > s800.constrained_area_m2
        assert s800.forward_reach_mm >= s400.forward_reach_mm - 0.5
        by = {(r.label, r.x_M_m): r for r in fig8["paper-bench"]}
        s800, s400 = by[("L_s = 800 mm", x_M)], by[("L_s = 400 mm", x_M)]
        assert s800.constrained_area_m2 > s400.constrained_area_m2
        assert s800.forward_reach_mm > s400.forward_reach_mm + 100


def test_fig8_reach_gain_against_both_baselines(fig8):
    """Forward-reach gain of the 400 mm slider, converged (150² grid; the 300² grid agrees to
    2 mm, see the note), against the arm with no rail and no counterweight and against the
    counterweight fixed at the rail's start (the paper's experiment). Paper: "about 450-600 mm"
    (Fig. 8, against no slider, "depending on the ε bounds"). Tolerance 3 mm: the grid's
    residual (the 150/300 difference) plus rounding."""
    gains = {(g["slider_length_mm"], g["x_M_mm"]): g for g in fig8_gains(fig8["f550"])}
    want = {0: (488.0, 198.0), -50: (634.0, 370.0)}   # (vs no slider, vs fixed at start), mm
    for x_M, (vs_bare, vs_fixed) in want.items():
        g = gains[(400, x_M)]
        assert g["gain_vs_no_slider_mm"] == pytest.approx(vs_bare, abs=3.0)
        assert g["gain_vs_fixed_start_mm"] == pytest.approx(vs_fixed, abs=3.0)
        assert g["grid_n"] == 150
    # x_M = 0: inside the paper's 450-600 mm; x_M = -50 mm: 34 mm above it (the arm's
    # kinematic reach, 633 mm, caps the compensated reach; the bare arm reaches -16 mm)
    assert 450 <= gains[(400, 0)]["gain_vs_no_slider_mm"] <= 600
    # the 100 g bench counterweight gains far less
    bench = {(g["slider_length_mm"], g["x_M_mm"]): g for g in fig8_gains(fig8["paper-bench"])}
    assert bench[(400, 0)]["gain_vs_no_slider_mm"] == pytest.approx(299.0, abs=3.0)
    assert bench[(400, 0)]["gain_vs_fixed_start_mm"] == pytest.approx(74.0, abs=3.0)


def test_summary_defaults_to_the_airframe():
    s = workspace_summary(AF, n=120)
    assert s.slider_length_m == 0.4 and s.x_M_m == -0.05 and s.eps_m == (-0.02, 0.02)
    assert s.to_dict()["forward_reach_mm"] == s.forward_reach_mm
    assert 0 < s.config_fraction < 1


def test_servo_degrees_wrap_around_the_range_middle():
    from mission.workspace import servo_degrees

    q = servo_to_link(np.radians([190.0, -67.0, 0.0, 180.0, 269.0]))
    assert servo_degrees(AF, q) == pytest.approx([190.0, -67.0, 0.0, 180.0, 269.0])
