"""The simulated hook test bench (section VI) and ``panelsweep rig``.

Each qualitative result of section VI-B is a predicate checked on all four scenarios, and the
perturbation test shows each predicate fails when the model loses what makes it true. The numbers
the paper prints are compared with tolerances built from the paper's digits plus a stated model
uncertainty, written next to each assertion; where ours differ, the assertion pins ours and says
why (docs/model-notes.md). The table runs once per module at 500 Hz physics (the 1 kHz default
agrees: ``test_physics_rate_converged``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.cli import main
from companion.cli.rig import run_rig, run_table, summarise
from companion.control import SliderPID, StaticLaw
from mission import cog
from mission.airframe import load_airframe
from mission.dynamics import arm_terms, equilibrium_pitch
from mission.kinematics import servo_to_link
from sim_bridge import hook_bench as hb

AF = load_airframe("paper-bench")
FAST = hb.BenchConfig(physics_hz=500.0)
SCEN = ("I", "II", "III", "IV")
COMPENSATED = ("off-compensated", "on-during", "on-after")


@pytest.fixture(scope="module")
def table():
    runs = run_table(AF, "static", config=FAST)
    return {(r.scenario, r.condition): r for r in runs}


@pytest.fixture(scope="module")
def metrics(table):
    return {k: r.metrics() for k, r in table.items()}


# ---- section VI-B's qualitative results, as predicates (a list of what fails) -----------------
def compensated_below_uncompensated(m: dict, s: str) -> list[str]:
    """'In all cases, the uncompensated system results in steady-state and mean errors further
    away from zero than the ones with compensation.'"""
    unc = m[s, "off-uncompensated"]
    return [f"{s} {c}: |{k}| {m[s, c][k]:.3f} not below uncompensated {unc[k]:.3f}"
            for c in COMPENSATED for k in ("e_ss_deg", "mean_deg")
            if not abs(m[s, c][k]) < abs(unc[k])]


def during_below_after(m: dict, s: str) -> list[str]:
    """'the On-During condition shows improved stabilization both in terms of variance and
    error ... On-After results in some offset in the same metrics, as well as higher variance.'"""
    d, a = m[s, "on-during"], m[s, "on-after"]
    out = [] if d["var_deg2"] < a["var_deg2"] else [
        f"{s}: On-During variance {d['var_deg2']:.4f} not below On-After {a['var_deg2']:.4f}"]
    out += [f"{s}: On-During |{k}| {d[k]:.3f} not below On-After {a[k]:.3f}"
            for k in ("e_ss_deg", "mean_deg") if not abs(d[k]) < abs(a[k])]
    return out


def during_shift_below_no_slider(m: dict, s: str) -> list[str]:
    """'the shift in CoG resulting from the joint motion is also lower when the slider is
    present (a maximum of 2.05 %) than without (a maximum of 6.84 %)': On-During's largest shift
    below half of both baselines' (the arm without rail and counterweight; the counterweight
    fixed at its start). Half: the paper's ratio is 0.30, ours 0.17-0.40."""
    d = m[s, "on-during"]
    shift = d["max_cog_shift_pct"]
    base = {"the arm without the slider": d["max_cog_shift_no_slider_pct"],
            "the counterweight fixed at its start": m[s, "off-uncompensated"]["max_cog_shift_pct"]}
    return [f"{s}: On-During shift {shift:.2f} % not below half of {k}'s {v:.2f} %"
            for k, v in base.items() if not shift < 0.5 * v]


PREDICATES = (compensated_below_uncompensated, during_below_after, during_shift_below_no_slider)


@pytest.mark.parametrize("scenario", SCEN)
def test_compensated_steady_state_and_mean_below_uncompensated(metrics, scenario):
    assert compensated_below_uncompensated(metrics, scenario) == []


@pytest.mark.parametrize("scenario", SCEN)
def test_on_during_below_on_after_in_variance_and_offset(metrics, scenario):
    assert during_below_after(metrics, scenario) == []


@pytest.mark.parametrize("scenario", SCEN)
def test_on_during_cog_shift_below_the_arm_without_slider(metrics, scenario):
    assert during_shift_below_no_slider(metrics, scenario) == []


@pytest.mark.parametrize("scenario", SCEN)
def test_brush_off_compensated_has_the_smallest_error(metrics, scenario):
    """'The error is minimized when the brush is off' (Off-Compensated, the slider moving during
    the motion: the paper does not say when it moves, and this is what its numbers support).
    Margin 0.05°: the IMU's 0.05° noise on the single sample e[N]."""
    off = abs(metrics[scenario, "off-compensated"]["e_ss_deg"])
    for c in ("on-during", "on-after", "off-uncompensated"):
        assert off < abs(metrics[scenario, c]["e_ss_deg"]) + 0.05, c


def _light_counterweight() -> object:
    return AF.model_copy(update={"slider": AF.slider.model_copy(update={"m_c_kg": 0.001})})


class _MirroredLaw:
    """The static law pushing the counterweight the wrong way (perturbation)."""

    def __init__(self) -> None:
        self.law = StaticLaw(AF)

    def setpoint(self, q_a, pitch=0.0, pitch_rate=0.0, t=0.0):
        lo, hi = cog.slider_limits(AF)
        return float(np.clip(2 * AF.slider.d_c_initial_m - self.law.setpoint(q_a), lo, hi))


@pytest.mark.parametrize("perturbation", ["mirrored law", "On-After moves during the motion",
                                          "1 g counterweight"])
def test_the_qualitative_tests_fail_when_the_model_is_perturbed(metrics, perturbation,
                                                                monkeypatch):
    """Each predicate above fails once the model loses what makes it true, on scenario II:
    a law that moves the slider the wrong way is no compensation; an On-After whose slider moves
    during the motion (the old model, where On-After's e_ss equalled On-During's) has no offset
    and the same variance; a counterweight too light to move the CoG leaves the shift of the
    fixed one."""
    m = dict(metrics)
    pid = SliderPID.for_airframe(AF, rate_hz=FAST.imu_hz)
    if perturbation == "mirrored law":
        for c in COMPENSATED:
            m["II", c] = hb.run_hook_bench(AF, "II", c, _MirroredLaw(), pid, FAST).metrics()
        assert compensated_below_uncompensated(m, "II")
    elif perturbation == "On-After moves during the motion":
        monkeypatch.setitem(hb.CONDITIONS, "on-after", hb.Condition("on-after", True, "during"))
        m["II", "on-after"] = run_rig(AF, "II", "on-after", config=FAST).metrics()
        assert during_below_after(m, "II")
    else:
        m["II", "on-during"] = run_rig(_light_counterweight(), "II", "on-during",
                                       config=FAST).metrics()
        assert during_shift_below_no_slider(m, "II")


# ---- the paper's numbers, ours beside them ------------------------------------------------
def test_uncompensated_tilt_is_the_papers_1_to_3_degrees(metrics):
    """The hook 0.43 m above the CoG (airframe bench.hook_below_cog_m, fitted: the paper does not
    give the hook) gives Off-Uncompensated |e_ss| of 0.99 / 2.38 / 2.27 / 2.99° against the
    paper's '1° - 3°' (section VI-B; with the hexacopter centre's 0.08 m it was 4-12°).
    Tolerance: ±0.5° for the paper's integer degrees plus 0.15° model uncertainty (0.05° IMU noise
    on e[N] and θ_0, 0.1° of hook swing left at the read time)."""
    unc = [abs(metrics[s, "off-uncompensated"]["e_ss_deg"]) for s in SCEN]
    assert min(unc) == pytest.approx(1.0, abs=0.5 + 0.15)
    assert max(unc) == pytest.approx(3.0, abs=0.5 + 0.15)
    # and the bench's reading is the hanging equilibrium of the model (no noise, no swing):
    # 1.04 / 2.44 / 2.31 / 2.92°, within the 0.15° above
    model = hb.bench_model(AF, FAST)
    q0 = servo_to_link(np.radians(hb.INITIAL_SERVO_DEG))
    th0 = equilibrium_pitch(model, arm_terms(AF, q0, pivot=model.pivot), 0.075)
    for s, e in zip(SCEN, unc):
        q1 = servo_to_link(np.radians(hb.SCENARIOS[s]))
        eq = math.degrees(abs(equilibrium_pitch(model, arm_terms(AF, q1, pivot=model.pivot),
                                                0.075) - th0))
        assert e == pytest.approx(eq, abs=0.15), s


def test_cog_shifts_against_the_paper(metrics):
    """Largest CoG shift |p̄_x(t) − p̄_x(0)| in % of L_x*.

    Without the slider: ours 6.02 % (scenario IV), paper 6.84 %. Ours is fixed by Table 2's
    masses and the kinematics (± 0.06 % from Table 2's printed digits, propagated, plus 0.01 %
    for the 100 Hz trajectory sampling); the paper's is 14 % higher, which Table 2 does not
    explain (the brush's CoG at its tip instead of eq 1's d_n/2 would give 7.06 %; see
    docs/model-notes.md). On-During: ours 1.02 % at most, paper 2.05 %: it is the slider's lag
    behind the law, set by the joint speed the paper does not give (1°/s here); pinned to
    ±0.05 % (the PID's settling and the encoder's 0.02 mm), and below the paper's maximum.
    """
    ns = max(metrics[s, "on-during"]["max_cog_shift_no_slider_pct"] for s in SCEN)
    assert ns == pytest.approx(6.02, abs=0.06 + 0.01)           # paper 6.84 (±0.005)
    during = [metrics[s, "on-during"]["max_cog_shift_pct"] for s in SCEN]
    assert max(during) == pytest.approx(1.02, abs=0.05)          # paper 2.05 (±0.005)
    assert max(during) <= hb.PAPER["max_cog_shift_pct_compensated"] + 0.005


def test_final_cog_positions_against_fig21(metrics, table):
    """Mean final p̄_x over I-IV, % of L_x*, p̄ in F_M (eq 1's p̄, the "local CoG").

    On-During: ours 11.00 % (paper 3.93 %); without the slider: ours 32.77 % (paper 38.5 %).
    Tolerance ±0.05 % each: Table 2's digits propagated (0.05 %), the slider's final position to
    the PID's 1 mm (0.01 %). The paper's two numbers cannot both come from Table 2 (they differ
    by 34.6 %, ours by 21.8 %, and that difference does not depend on the hook, the reference or
    the sign of x_M); see test_table3 for which unstated parameter moves each one.
    """
    s = summarise(list(table.values()))
    assert s["mean_final_cog_x_pct_on_during"]["ours"] == pytest.approx(11.00, abs=0.05)
    assert s["mean_final_cog_x_pct_on_during"]["paper"] == 3.93
    assert s["mean_final_cog_x_pct_no_slider"]["ours"] == pytest.approx(32.77, abs=0.05)
    assert s["mean_final_cog_x_pct_no_slider"]["paper"] == 38.5
    # the bench's final CoG is the static law's: the slider has arrived On-During
    for sc in SCEN:
        q1 = servo_to_link(np.radians(hb.SCENARIOS[sc]))
        want = cog.system_cog(AF, q1, float(cog.static_law(AF, q1)))[0] / hb.L_X_STAR * 100
        assert metrics[sc, "on-during"]["final_cog_x_pct"] == pytest.approx(want, abs=0.01)


def test_slider_ends_at_the_static_law_position(table):
    """The same static law as ``arm pose`` (the airframe's reference: the initial pose's CoG).
    On-During and Off-Compensated have arrived 6 s after the motion (±1 mm: PID and encoder);
    On-After is still on its way in every scenario (that is its offset)."""
    for s in SCEN:
        want = float(cog.static_law(AF, servo_to_link(np.radians(hb.SCENARIOS[s]))))
        for c in ("off-compensated", "on-during"):
            assert table[s, c].d_c[-1] == pytest.approx(want, abs=1e-3), (s, c)
        after = table[s, "on-after"].d_c[-1]
        assert abs(after - want) > 0.02 and abs(after - AF.slider.d_c_initial_m) > 0.02, s
        d = table[s, "off-uncompensated"].d_c
        assert np.all(np.abs(d - AF.slider.d_c_initial_m) < 1e-3)
        assert np.all(np.isnan(table[s, "off-uncompensated"].d_c_set))


def test_steady_state_is_read_the_same_time_after_the_motion(table):
    for s in SCEN:
        ends = {float(table[s, c].t[-1]) for c in hb.CONDITIONS}
        assert len(ends) == 1, (s, ends)      # the same N for every condition
        # settle_s after the motion, to one IMU sample (10 ms) plus the motion's 1/600 s ramp
        assert ends.pop() - table[s, "on-during"].motion_end_s == pytest.approx(
            FAST.settle_s, abs=0.012), s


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
        r = table[s, "on-after"]          # slider off while the arm moves
        moving = r.t <= r.motion_end_s
        assert np.all(np.abs(r.d_c[moving] - AF.slider.d_c_initial_m) < 1e-3)
        assert np.all(np.isnan(r.d_c_set[moving]))
        assert np.all(r.duty[moving] == 0.0)
        for c in ("on-during", "off-compensated"):  # the slider follows the law from the start
            r = table[s, c]
            assert np.all(np.isfinite(r.d_c_set))
            half = r.t <= 0.5 * r.motion_end_s
            assert r.d_c[half][-1] > AF.slider.d_c_initial_m + 0.02
    late = run_rig(AF, "I", "off-compensated",
                   config=hb.BenchConfig(physics_hz=500.0, off_compensated_slider="after"))
    assert np.all(np.isnan(late.d_c_set[late.t <= late.motion_end_s]))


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
    full = run_rig(AF, "I", "on-during", "static").metrics()
    half = metrics["I", "on-during"]
    assert full["mean_deg"] == pytest.approx(half["mean_deg"], abs=0.02)
    assert full["var_deg2"] == pytest.approx(half["var_deg2"], rel=0.1, abs=2e-3)
    assert full["max_abs_e_deg"] == pytest.approx(half["max_abs_e_deg"], abs=0.1)


def test_same_seed_same_run_other_seed_other_noise(table):
    again = run_rig(AF, "I", "off-uncompensated", "static", config=FAST)
    first = table["I", "off-uncompensated"]
    assert np.array_equal(again.theta_meas, first.theta_meas)
    other = run_rig(AF, "I", "off-uncompensated", "static",
                    config=hb.BenchConfig(physics_hz=500.0, seed=7))
    assert not np.array_equal(other.theta_meas, first.theta_meas)
    assert np.allclose(other.theta_true, first.theta_true)
    # the noise is the configured 0.05° (1σ) on the IMU pitch
    assert np.degrees(np.std(first.theta_meas - first.theta_true)) == pytest.approx(0.05,
                                                                                     rel=0.1)


# The dynamic law's properties on a softer bench: the hook at the hexacopter centre (0.08 m
# above the CoG), where the brush's 5 mN·m drag tilts the statically compensated bench by 0.2°
# (0.05° under the fitted 0.43 m hook, the IMU's noise level).
SOFT = AF.model_copy(update={"bench": AF.bench.model_copy(
    update={"hook_below_cog_m": 0.0, "pivot_damping_nms": 0.02})})


def test_dynamic_law_removes_the_brush_offset():
    """The dynamic law's integral (x3) cancels the brush torque the static law cannot see."""
    cfg = hb.BenchConfig(physics_hz=500.0, settle_s=15.0)
    dyn = run_rig(SOFT, "I", "on-during", "dynamic", config=cfg)
    stat = run_rig(SOFT, "I", "on-during", "static", config=cfg)
    tail = lambda r: float(np.degrees(r.e[r.t > r.t[-1] - 3.0].mean()))  # noqa: E731
    assert abs(tail(stat)) > 0.1   # static: the brush's drag torque tilts it ~0.2°
    assert abs(tail(dyn)) < 0.05   # dynamic: back to level
    m = dyn.metrics()
    assert m["max_cog_shift_pct"] < hb.PAPER["max_cog_shift_pct_compensated"]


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
    with pytest.raises(PanelsweepError, match="off_compensated_slider"):
        hb.run_hook_bench(AF, "I", "off-uncompensated", None, None,
                          hb.BenchConfig(off_compensated_slider="sometimes"))


# ---- CLI -------------------------------------------------------------------------------------
def test_cli_json_keys_and_plot(tmp_path, capsys):
    png = tmp_path / "rig.png"
    rc = main(["rig", "--scenario", "I", "--condition", "off-compensated", "--json",
               "--plot", str(png)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("e_ss_deg", "mean_deg", "var_deg2", "max_cog_shift_pct", "mean_cog_x_pct",
              "paper_d_c_ss_cm", "cog_trajectory", "final_pose", "slider_timing_note",
              "steady_state_after_motion_s"):
        assert k in out
    assert "does not say when the slider moves" in out["slider_timing_note"]
    assert out["final_pose"]["slider_cm"] == pytest.approx(18.46, abs=0.01)
    traj = out["cog_trajectory"]
    assert len(traj["t_s"]) == len(traj["p_x_norm"]) == len(traj["p_z_norm"]) > 10
    assert out["scenario"] == "I" and out["condition"] == "off-compensated"
    assert png.exists() and png.stat().st_size > 20_000


def test_all_mode_table_summary_and_figure(table, tmp_path, capsys):
    from companion.cli import rig

    rows = [rig._row(r, AF) for r in table.values()]
    s = summarise(list(table.values()))
    rig._print_table(rows, "static", AF.name, s, rig.OFF_COMPENSATED_NOTE.format(when="during"))
    out = capsys.readouterr().out
    assert out.count("on-during") == 4 and "paper d_c,ss" in out and "21.5" in out
    assert "38.5" in out and "3.93" in out and "6.84" in out and "2.05" in out
    assert "does not say when the slider moves" in out
    assert s["uncompensated_abs_e_ss_deg"]["paper"] == [1.0, 3.0]
    assert s["max_cog_shift_pct_fixed_counterweight"]["ours"] > \
        s["max_cog_shift_pct_on_during"]["ours"]
    png = tmp_path / "all.png"
    rig._plot_all(list(table.values()), str(png))
    assert png.stat().st_size > 50_000


def test_cli_single_run_table_says_the_timing_and_the_final_pose(capsys):
    rc = main(["rig", "--scenario", "IV", "--condition", "off-compensated"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "does not say when the slider moves" in out and "moves during the joint" in out
    assert "final pose: static-law slider 37.73 cm (saturated, eq 4); in W_c" in out


def test_cli_errors_are_one_line_exit_2(capsys):
    assert main(["rig"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scenario" in err[0]
    assert main(["rig", "--scenario", "I", "--airframe", "/no/such.toml"]) == 2
    assert "no/such.toml" in capsys.readouterr().err
    assert main(["rig", "--scenario", "I", "--joint-speed", "-1"]) == 2
    assert "--joint-speed" in capsys.readouterr().err


def test_dynamic_law_wins_with_a_fast_slider_and_fast_joints():
    """Measured, not assumed: with the paper's 13 mm/s slider the dynamic law only removes the
    brush offset; with a 10x faster slider motor and 10°/s joints the arm's reaction swings the
    bench, and the feedback on the measured pitch damps what the static law leaves ringing."""
    fast = SOFT.model_copy(update={"slider": SOFT.slider.model_copy(
        update={"no_load_speed_rpm": 200.0})})
    cfg = hb.BenchConfig(joint_speed_deg_s=10.0, settle_s=8.0)
    stat = run_rig(fast, "II", "on-during", "static", config=cfg).metrics()
    dyn = run_rig(fast, "II", "on-during", "dynamic", config=cfg, omega=1.0).metrics()
    assert dyn["var_deg2"] < 0.6 * stat["var_deg2"]
    assert abs(dyn["e_ss_deg"]) < abs(stat["e_ss_deg"])
