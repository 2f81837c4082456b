"""Workspace constraints A1-A3, W_c, high-torque flag, and the Fig. 8 comparison."""

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.cog import slider_limits, static_slider_setpoint
from mission.errors import KinematicsError
from mission.jacobians import brush_jacobian
from mission.kinematics import forward_kinematics, servo_to_link
from mission.workspace import (
    FIG8_CASES,
    airframe_variant,
    clearance_mask,
    config_grid,
    explain_infeasible,
    fig8_comparison,
    joint_torques,
    raster_area,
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
    m = workspace_masks(AF, grid)
    lo, hi = slider_limits(AF)
    assert np.all((m.d_c >= lo) & (m.d_c <= hi))
    assert np.all(np.abs(m.cog_shift[m.A3]) <= AF.cog.eps_upper_m + 1e-15)
    assert np.array_equal(m.Wc, m.A1 & m.A2 & m.A3 & m.assembles)
    # where the static law is not saturated the CoG shift is exactly zero, so A3 holds
    d_star = static_slider_setpoint(AF, grid)
    free = (d_star > lo) & (d_star < hi)
    assert free.any()
    assert np.all(m.A3[free])
    assert np.abs(m.cog_shift[free]).max() < 1e-12
    # a tighter eps can only shrink A3
    tight = workspace_masks(airframe_variant(AF, eps_m=0.005), grid)
    assert np.all(m.A3 | ~tight.A3) and tight.A3.sum() < m.A3.sum()
    # without the slider the bound applies to the bare arm: far fewer configurations
    bare = workspace_masks(AF, grid, slider=False)
    assert np.all(np.isnan(bare.d_c))
    assert bare.Wc.sum() < 0.2 * m.Wc.sum()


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


def test_raster_area_of_known_square():
    g = np.linspace(0, 0.1, 201, endpoint=False)
    X, Z = np.meshgrid(g, g)
    pts = np.stack([X.ravel(), Z.ravel()], axis=1)
    assert raster_area(pts, 0.005) == pytest.approx(0.01, rel=1e-9)
    assert raster_area(np.empty((0, 2)), 0.005) == 0.0


def test_explain_infeasible():
    assert explain_infeasible(F550, Q0) == []
    # the 100 g bench counterweight cannot hold the initial pose over the hexacopter centre
    why = explain_infeasible(AF, Q0)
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
    v = airframe_variant(AF, slider_length_m=0.8, x_M_m=0.0, eps_m=0.01)
    assert (v.slider.L_s_m, v.base.x_M_m, v.cog.eps_upper_m) == (0.8, 0.0, 0.01)
    assert AF.slider.L_s_m == 0.4        # the original is untouched


@pytest.fixture(scope="module")
def fig8():
    return {name: fig8_comparison(af, n=220, cell_m=0.01) for name, af in
            (("paper-bench", AF), ("f550", F550))}


def test_fig8_print_and_shape(fig8):
    lines = ["airframe     case            x_M mm   W m²  W_c m²  reach mm"]
    for name, rows in fig8.items():
        assert [(r.label, r.x_M_m) for r in rows] == [(c[0], c[2]) for c in FIG8_CASES]
        for r in rows:
            lines.append(f"{name:12} {r.label:14} {r.x_M_m * 1000:6.0f} {r.area_m2:6.3f} "
                         f"{r.constrained_area_m2:7.4f} {r.forward_reach_mm:8.1f}")
            assert r.constrained_area_m2 <= r.clear_area_m2 <= r.servo_range_area_m2 + 1e-12
            assert r.servo_range_area_m2 < r.area_m2
    print("\n" + "\n".join(lines))


def test_fig8_slider_extends_the_workspace_forwards(fig8):
    for rows in fig8.values():
        by = {(r.label, r.x_M_m): r for r in rows}
        for x_M in (0.0, -0.050):
            bare = by[("no slider", x_M)]
            s800, s400 = by[("L_s = 800 mm", x_M)], by[("L_s = 400 mm", x_M)]
            # section III-B2: "heavily restricted in the forwards motion" without the slider
            assert s400.forward_reach_mm > bare.forward_reach_mm + 250
            assert s400.constrained_area_m2 > 3 * bare.constrained_area_m2
            # a longer rail never loses workspace
            assert s800.constrained_area_m2 >= s400.constrained_area_m2 - 1e-12
            assert s800.forward_reach_mm >= s400.forward_reach_mm - 1e-9


def test_fig8_flight_build_reaches_the_paper_gain(fig8):
    """With the 0.5 kg battery as counterweight the reach gain is in the paper's 450-600 mm
    range or above; the 100 g bench counterweight gives less (see README)."""
    for name, lo_gain in (("f550", 450.0), ("paper-bench", 250.0)):
        by = {(r.label, r.x_M_m): r for r in fig8[name]}
        for x_M in (0.0, -0.050):
            gain = (by[("L_s = 400 mm", x_M)].forward_reach_mm
                    - by[("no slider", x_M)].forward_reach_mm)
            assert gain > lo_gain, (name, x_M, gain)
    # the flight build: moving the base ahead of the hexacopter (x_M = -50 mm) grows W_c (Fig. 8)
    by = {(r.label, r.x_M_m): r for r in fig8["f550"]}
    assert (by[("L_s = 400 mm", -0.05)].constrained_area_m2
            > by[("L_s = 400 mm", 0.0)].constrained_area_m2)


def test_summary_defaults_to_the_airframe():
    s = workspace_summary(AF, n=120, cell_m=0.01)
    assert s.slider_length_m == 0.4 and s.x_M_m == -0.05 and s.eps_m == (-0.02, 0.02)
    assert s.to_dict()["forward_reach_mm"] == s.forward_reach_mm
    assert 0 < s.config_fraction < 1


def test_servo_degrees_wrap_around_the_range_middle():
    from mission.workspace import servo_degrees

    q = servo_to_link(np.radians([190.0, -67.0, 0.0, 180.0, 269.0]))
    assert servo_degrees(AF, q) == pytest.approx([190.0, -67.0, 0.0, 180.0, 269.0])
