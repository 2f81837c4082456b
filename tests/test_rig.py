"""The simulated hook test bench (section VI) and ``panelsweep rig``.

The qualitative results of section VI-B are checked on all scenarios x conditions; the numbers the
paper prints (Table 3's slider column, the 2.05 % / 6.84 % CoG shifts) are compared with stated
tolerances. The table runs once per module, at 500 Hz physics (the 1 kHz default agrees: see
``test_physics_rate_converged``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.cli import main
from companion.cli.rig import run_rig, run_table
from mission import cog
from mission.airframe import load_airframe
from mission.kinematics import servo_to_link
from sim_bridge import hook_bench as hb

AF = load_airframe("paper-bench")
FAST = hb.BenchConfig(physics_hz=500.0, settle_s=8.0)
SCEN = ("I", "II", "III", "IV")
COMPENSATED = ("off-compensated", "on-during", "on-after")


@pytest.fixture(scope="module")
def table():
    runs = run_table(AF, "static", config=FAST)
    return {(r.scenario, r.condition): r for r in runs}


@pytest.fixture(scope="module")
def metrics(table):
    return {k: r.metrics() for k, r in table.items()}


# ---- the paper's qualitative results -------------------------------------------------------
def test_compensated_steady_state_error_is_near_zero_and_below_uncompensated(metrics):
    for s in SCEN:
        unc = abs(metrics[s, "off-uncompensated"]["e_ss_deg"])
        assert unc > 3.0  # the arm motion really tilts the uncompensated bench
        for c in COMPENSATED:
            e = abs(metrics[s, c]["e_ss_deg"])
            assert e < unc
            # near zero: within 1° and a tenth of the uncompensated tilt (IV: the 100 g
            # counterweight saturates at the rail end, eq 4, leaving ~0.7°)
            assert e < min(1.0, 0.1 * unc), (s, c, e, unc)
        if s != "IV":  # unsaturated: the static law zeroes it to the brush/noise level
            assert abs(metrics[s, "off-compensated"]["e_ss_deg"]) < 0.2


def test_on_during_variance_below_on_after(metrics):
    for s in SCEN:
        assert metrics[s, "on-during"]["var_deg2"] < 0.5 * metrics[s, "on-after"]["var_deg2"]
        # and the mean error: "nearly zero" On-During, an offset On-After (section VI-B)
        assert abs(metrics[s, "on-during"]["mean_deg"]) < abs(metrics[s, "on-after"]["mean_deg"])


def test_compensated_cog_shift_well_below_uncompensated(metrics):
    for s in SCEN:
        during = metrics[s, "on-during"]["max_cog_shift_pct"]
        assert during < 0.5 * metrics[s, "off-uncompensated"]["max_cog_shift_pct"]
        assert during < 0.35 * metrics[s, "on-during"]["max_cog_shift_no_slider_pct"]
        # paper: at most 2.05 % of L_x* with the slider
        assert during <= hb.PAPER["max_cog_shift_pct_compensated"]
    # paper: up to 6.84 % without the slider; ours (same geometry, Table 2 masses) within 15 %
    worst = max(metrics[s, "on-during"]["max_cog_shift_no_slider_pct"] for s in SCEN)
    assert worst == pytest.approx(hb.PAPER["max_cog_shift_pct_no_slider"], rel=0.15)


def test_brush_offset_shows_when_on(metrics):
    # "the error is minimised when the brush is off" (section VI-B): the static law does not
    # know the brush torque, so the brush-on runs keep a small offset of the same sign
    for s in ("I", "II", "III"):
        off = metrics[s, "off-compensated"]["e_ss_deg"]
        on = metrics[s, "on-during"]["e_ss_deg"]
        assert abs(off) < abs(on) + 0.15
        assert 0.02 < on < 0.6


def test_slider_ends_at_the_static_law_position(table, metrics):
    q0 = servo_to_link(np.radians(hb.INITIAL_SERVO_DEG))
    ref = float(cog.system_cog(AF, q0, AF.slider.d_c_initial_m)[0])
    for s in SCEN:
        want = float(cog.static_law(AF, servo_to_link(np.radians(hb.SCENARIOS[s])),
                                    reference_x=ref))
        for c in COMPENSATED:
            assert table[s, c].d_c[-1] == pytest.approx(want, abs=1e-3)
        # Off-Uncompensated: the slider never moves
        d = table[s, "off-uncompensated"].d_c
        assert np.all(np.abs(d - AF.slider.d_c_initial_m) < 1e-3)
        assert np.all(np.isnan(table[s, "off-uncompensated"].d_c_set))


def test_slider_column_against_table_3(metrics):
    """Table 2's 100 g needs about 2.3x Table 3's travel (MODEL-NOTES.md, 'The slider column'):
    the order of the scenarios is the paper's, the ratio of travels is the mass ratio."""
    ours = [metrics[s, "on-during"]["d_c_ss_cm"] - 7.5 for s in SCEN[:3]]  # IV saturates
    paper = [hb.PAPER["d_c_ss_cm"][s] - 7.5 for s in SCEN[:3]]
    assert np.argsort(ours).tolist() == np.argsort(paper).tolist()
    ratio = np.array(ours) / np.array(paper)
    assert np.all((ratio > 1.9) & (ratio < 2.6))
    assert metrics["IV", "on-during"]["d_c_ss_cm"] == pytest.approx(
        100 * cog.slider_limits(AF)[1], abs=0.05)


def test_joint_motion_is_equal_speed_from_table_3_angles(table):
    r = table["IV", "on-during"]
    q_end = servo_to_link(np.radians(hb.SCENARIOS["IV"]))
    assert r.q_a[0] == pytest.approx(servo_to_link(np.radians(hb.INITIAL_SERVO_DEG)))
    assert r.q_a[-1] == pytest.approx(q_end)
    # 34° at 1°/s plus one acceleration ramp (1/600 s)
    assert r.motion_end_s == pytest.approx(34.0 + 1.0 / 600.0, abs=1e-6)
    rate = np.degrees(np.abs(np.diff(r.q_a, axis=0)) / np.diff(r.t)[:, None])
    mid = (r.t[1:] > 1.0) & (r.t[1:] < 18.0)  # both joints cruising (joint 2 moves 19°)
    assert np.allclose(rate[mid], 1.0, atol=1e-6)


def test_slider_runs_when_the_condition_says(table):
    for s in SCEN:
        for c in ("off-compensated", "on-after"):  # slider off while the arm moves
            r = table[s, c]
            moving = r.t <= r.motion_end_s
            assert np.all(np.abs(r.d_c[moving] - AF.slider.d_c_initial_m) < 1e-3)
            assert np.all(np.isnan(r.d_c_set[moving]))
            assert np.all(r.duty[moving] == 0.0)
        r = table[s, "on-during"]  # the slider follows the law from the first tick
        assert np.all(np.isfinite(r.d_c_set))
        half = r.t <= 0.5 * r.motion_end_s
        assert r.d_c[half][-1] > AF.slider.d_c_initial_m + 0.02


def test_joint_profile_trapezoid_and_triangle():
    q0, q1 = np.array([0.0, 1.0]), np.array([0.5, 0.99])
    t = np.linspace(-1, 10, 11001)
    q, qd, qdd, T = hb.joint_profile(q0, q1, t, speed=0.1, accel=1.0)
    assert T == pytest.approx(0.5 / 0.1 + 0.1 / 1.0)
    assert q[0] == pytest.approx(q0) and q[-1] == pytest.approx(q1)
    assert np.abs(qd).max() == pytest.approx(0.1, rel=1e-9)
    # joint 2 moves 0.01 rad, shorter than a full ramp pair (0.01 < speed²/accel): a triangle
    assert np.abs(qd[:, 1]).max() == pytest.approx(math.sqrt(0.01 * 1.0), rel=1e-3)
    # q̇ and q̈ are the derivatives of q
    dt = t[1] - t[0]
    assert np.allclose(np.gradient(q, dt, axis=0), qd, atol=2e-3)
    assert np.all(np.abs(qdd) <= 1.0 + 1e-12)


def test_reference_lengths_are_the_papers_formulas():
    # L_x* = −R1 cφ1 + L1 + L3, L_z* = −R1 sφ1 + L1 + L3 (section VI-B; MODEL-NOTES 14)
    J1 = AF.joint_positions[0]
    assert hb.L_X_STAR == pytest.approx(-J1[0] + AF.arm.L1_m + AF.arm.L3_m, abs=5e-5)
    assert hb.L_Z_STAR == pytest.approx(-J1[1] + AF.arm.L1_m + AF.arm.L3_m, abs=5e-5)


def test_bench_starts_level_at_rest(table):
    for r in table.values():
        assert abs(r.theta_true[0]) < 1e-6
        assert abs(math.degrees(r.theta_0)) < 0.05  # mean of the noisy pre-roll readings


# ---- the simulator itself --------------------------------------------------------------------
def test_physics_rate_converged(metrics):
    full = run_rig(AF, "I", "on-during", "static",
                   config=hb.BenchConfig(settle_s=8.0)).metrics()
    half = metrics["I", "on-during"]
    assert full["mean_deg"] == pytest.approx(half["mean_deg"], abs=0.02)
    assert full["var_deg2"] == pytest.approx(half["var_deg2"], rel=0.05)
    assert full["max_abs_e_deg"] == pytest.approx(half["max_abs_e_deg"], abs=0.1)


def test_same_seed_same_run_other_seed_other_noise(table):
    again = run_rig(AF, "I", "off-uncompensated", "static", config=FAST)
    first = table["I", "off-uncompensated"]
    assert np.array_equal(again.theta_meas, first.theta_meas)
    other = run_rig(AF, "I", "off-uncompensated", "static",
                    config=hb.BenchConfig(physics_hz=500.0, settle_s=8.0, seed=7))
    assert not np.array_equal(other.theta_meas, first.theta_meas)
    assert np.allclose(other.theta_true, first.theta_true)
    # the noise is the configured 0.05° (1σ) on the IMU pitch
    assert np.degrees(np.std(first.theta_meas - first.theta_true)) == pytest.approx(0.05,
                                                                                     rel=0.1)


def test_dynamic_law_removes_the_brush_offset(table, metrics):
    """The dynamic law's integral (x3) cancels the brush torque the static law cannot see."""
    dyn = run_rig(AF, "I", "on-during", "dynamic", config=FAST)
    stat = table["I", "on-during"]
    tail = lambda r: float(np.degrees(r.e[r.t > r.t[-1] - 3.0].mean()))  # noqa: E731
    assert abs(tail(stat)) > 0.1   # static: the brush's drag torque tilts it ~0.2°
    assert abs(tail(dyn)) < 0.05   # dynamic: back to level
    m = dyn.metrics()
    assert m["var_deg2"] < 2.0 * metrics["I", "on-during"]["var_deg2"]
    assert m["max_cog_shift_pct"] < hb.PAPER["max_cog_shift_pct_compensated"]


def test_dynamic_law_wins_with_a_fast_slider_and_fast_joints():
    """Measured, not assumed: with the paper's 13 mm/s slider the dynamic law only removes the
    brush offset (its variance is no better); with a 10x faster slider motor and 10°/s joints
    the arm's reaction swings the bench, and the feedback on the measured pitch damps what the
    static law leaves ringing."""
    fast = AF.model_copy(update={"slider": AF.slider.model_copy(
        update={"no_load_speed_rpm": 200.0})})
    cfg = hb.BenchConfig(joint_speed_deg_s=10.0, settle_s=8.0)
    stat = run_rig(fast, "II", "on-during", "static", config=cfg).metrics()
    dyn = run_rig(fast, "II", "on-during", "dynamic", config=cfg, omega=1.0).metrics()
    assert dyn["var_deg2"] < 0.6 * stat["var_deg2"]
    assert abs(dyn["e_ss_deg"]) < abs(stat["e_ss_deg"])


def test_bad_bench_input_names_the_field():
    from mission.errors import PanelsweepError

    with pytest.raises(PanelsweepError, match="scenario"):
        hb.run_hook_bench(AF, "V", "on-during", None, None)
    with pytest.raises(PanelsweepError, match="condition"):
        hb.run_hook_bench(AF, "I", "sometimes", None, None)
    with pytest.raises(PanelsweepError, match="needs a slider law"):
        hb.run_hook_bench(AF, "I", "on-during", None, None)
    with pytest.raises(PanelsweepError, match="joint_speed_deg_s"):
        hb.run_hook_bench(AF, "I", "off-uncompensated", None, None,
                          hb.BenchConfig(joint_speed_deg_s=0.0))


# ---- CLI -------------------------------------------------------------------------------------
def test_cli_json_keys_and_plot(tmp_path, capsys):
    png = tmp_path / "rig.png"
    rc = main(["rig", "--scenario", "I", "--condition", "on-during", "--json",
               "--plot", str(png)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("e_ss_deg", "mean_deg", "var_deg2", "max_cog_shift_pct", "mean_cog_x_pct",
              "paper_d_c_ss_cm", "cog_trajectory"):
        assert k in out
    traj = out["cog_trajectory"]
    assert len(traj["t_s"]) == len(traj["p_x_norm"]) == len(traj["p_z_norm"]) > 10
    assert out["scenario"] == "I" and out["condition"] == "on-during" and out["law"] == "static"
    assert png.exists() and png.stat().st_size > 20_000


def test_all_mode_table_and_figure(table, tmp_path, capsys):
    from companion.cli import rig

    rows = [rig._row(r, AF.name) for r in table.values()]
    rig._print_table(rows, "static", AF.name)
    out = capsys.readouterr().out
    for s in SCEN:
        assert f"│ {s:>5} │" in out or f" {s} " in out
    assert out.count("on-during") == 4 and "paper d_c,ss" in out and "21.5" in out
    png = tmp_path / "all.png"
    rig._plot_all(list(table.values()), str(png))
    assert png.stat().st_size > 50_000


def test_cli_errors_are_one_line_exit_2(capsys):
    assert main(["rig"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scenario" in err[0]
    assert main(["rig", "--scenario", "I", "--airframe", "/no/such.toml"]) == 2
    assert "no/such.toml" in capsys.readouterr().err
    assert main(["rig", "--scenario", "I", "--joint-speed", "-1"]) == 2
    assert "--joint-speed" in capsys.readouterr().err
