"""``panelsweep arm pose|ik`` and ``panelsweep workspace`` end to end (in-process CLI)."""

import json

import numpy as np
import pytest

from companion.cli import main
from mission.airframe import load_airframe
from mission.cog import static_law
from mission.kinematics import servo_to_link

POSE_KEYS = {"q_deg", "brush_cm", "psi_n_deg", "cog_cm", "slider_cm", "in_workspace"}


def _run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_arm_pose_json_paper_initial_configuration(capsys):
    rc, out, _ = _run(capsys, "arm", "pose", "105", "115", "--airframe", "paper-bench", "--json")
    assert rc == 0
    rec = json.loads(out)
    assert POSE_KEYS <= rec.keys()
    assert rec["q_deg"][:2] == [105.0, 115.0]
    assert rec["brush_cm"] == pytest.approx([45.05, -5.37], abs=0.05)   # F_M, z down
    assert rec["q_link_deg"] == pytest.approx([75.0, 65.0, -17.8745, -59.2204], abs=1e-3)
    assert rec["psi_n_deg"] == pytest.approx(-59.2204 + 15.1, abs=1e-3)
    af = load_airframe("paper-bench")
    d = float(static_law(af, servo_to_link(np.radians([105.0, 115.0]))))
    assert rec["slider_cm"] == pytest.approx(d * 100, abs=1e-3)
    # the bench's static law holds the CoG of this very pose (section III-A: p̄_d at t = 0),
    # the same law panelsweep rig drives: the slider stays at its 7.5 cm start
    assert rec["cog_reference"] == "initial-pose"
    assert rec["slider_cm"] == pytest.approx(7.5, abs=1e-6) and not rec["slider_saturated"]
    assert rec["in_workspace"] is True and rec["cog_shift_mm"] == pytest.approx(0.0, abs=1e-3)


SECTION_VI_POSES = {"I": (109, 96), "II": (118, 117), "III": (123, 96), "IV": (139, 96)}


@pytest.mark.parametrize("scenario", list(SECTION_VI_POSES))
def test_arm_pose_and_rig_agree_on_the_section_vi_poses(capsys, scenario):
    """One model, one answer: arm pose's static law and W_c test for Table 3's final poses are
    the rig's (the rig describes each run's final pose with the same pose_record, and its
    slider ends at that set-point). Ours: 18.46 / 31.45 / 32.79 / 37.73 cm (IV saturated at the
    rail end, 40.07 cm asked), all in W_c (IV's residual shift 1.9 mm < ε = 20 mm)."""
    from companion.cli.rig import _row, run_rig
    from sim_bridge.hook_bench import BenchConfig

    q = SECTION_VI_POSES[scenario]
    rc, out, _ = _run(capsys, "arm", "pose", str(q[0]), str(q[1]), "--airframe", "paper-bench",
                      "--json")
    rec = json.loads(out)
    assert rc == 0
    want = {"I": 18.46, "II": 31.45, "III": 32.79, "IV": 37.73}[scenario]
    assert rec["slider_cm"] == pytest.approx(want, abs=0.01)
    assert rec["slider_saturated"] == (scenario == "IV") and rec["in_workspace"] is True
    af = load_airframe("paper-bench")
    res = run_rig(af, scenario, "on-during", config=BenchConfig(physics_hz=200.0, settle_s=3.0))
    fp = _row(res, af)["final_pose"]
    for k in ("slider_cm", "slider_saturated", "in_workspace", "reasons", "cog_shift_mm"):
        assert fp[k] == (pytest.approx(rec[k]) if isinstance(rec[k], float) else rec[k]), k
    if scenario != "II":   # II's slider still lags the law by a few mm 3 s after the motion
        assert 100 * res.d_c[-1] == pytest.approx(rec["slider_cm"], abs=0.2)


def test_arm_pose_default_airframe_is_inside_wc_and_table_prints(capsys):
    rc, out, _ = _run(capsys, "arm", "pose", "105", "115", "--json")
    rec = json.loads(out)
    assert rc == 0 and rec["airframe"] == "f550" and rec["in_workspace"] is True
    assert rec["cog_cm"][0] == pytest.approx(-5.0, abs=1e-3)   # balanced over x_M = -50 mm
    rc, out, _ = _run(capsys, "arm", "pose", "105", "115")
    assert rc == 0 and "brush p_n" in out and "45.05" in out and "inside W_c" in out


def test_arm_ik_lists_every_configuration_and_round_trips(capsys):
    rc, out, _ = _run(capsys, "arm", "ik", "45.0497", "-5.3706", "--json")
    assert rc == 0
    recs = json.loads(out)
    assert len(recs) == 4
    for r in recs:
        assert {"feasible", "reason", "config"} <= r.keys() and POSE_KEYS <= r.keys()
        assert r["brush_cm"] == pytest.approx([45.0497, -5.3706], abs=1e-3)
        assert r["feasible"] == (r["reason"] == "")
    paper = recs[0]
    assert paper["q_deg"][:2] == pytest.approx([105.0, 115.0], abs=1e-3) and paper["feasible"]
    assert not all(r["feasible"] for r in recs)
    # feeding an ik answer back into pose gives the same point
    rc, out, _ = _run(capsys, "arm", "pose", *[str(v) for v in recs[1]["q_deg"][:2]],
                      "--branch", str(recs[1]["branch"]), "--json")
    assert json.loads(out)["brush_cm"] == pytest.approx([45.0497, -5.3706], abs=1e-3)


def test_arm_ik_unreachable_and_pose_variant(capsys):
    rc, out, _ = _run(capsys, "arm", "ik", "300", "0", "--json")
    recs = json.loads(out)
    assert rc == 0 and all(not r["feasible"] and "out of reach" in r["reason"] for r in recs)
    rc, out, _ = _run(capsys, "arm", "ik", "45", "-5", "--psi-deg", "0", "--json")
    recs = json.loads(out)
    ok = [r for r in recs if "q_deg" in r]
    assert ok and all(r["psi_n_deg"] == pytest.approx(0.0, abs=1e-6) for r in ok)
    assert all("alpha_n_deg" in r for r in ok)
    rc, out, _ = _run(capsys, "arm", "ik", "300", "0")
    assert rc == 0 and "not feasible" in out and "out of reach" in out


@pytest.mark.parametrize("argv, needle", [
    (["arm", "pose", "nan", "3"], "Q1 must be finite"),
    (["arm", "pose", "abc", "3"], "Q1 must be a number"),
    (["arm", "pose", "1"], "required"),
    (["arm", "pose", "1", "2", "--branch", "0"], "branch"),
    (["arm", "pose", "1", "2", "--airframe", "nope"], "not a preset name"),
    (["arm", "ik", "1"], "required"),
    (["workspace", "--slider-length-mm", "-4"], "positive"),
    (["workspace", "--slider-length-mm", "10"], "must exceed"),
    (["workspace", "--no-slider", "--slider-length-mm", "400"], "not allowed"),
    (["workspace", "--eps-mm", "0"], "positive"),
    (["workspace", "--grid", "5"], "--grid"),
    (["workspace", "--plot", "x.jpg"], ".png"),
])
def test_bad_arguments_one_line_exit_2(capsys, argv, needle):
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert "Traceback" not in err


def test_workspace_default_prints_table(capsys):
    rc, out, _ = _run(capsys, "workspace", "--grid", "150")
    assert rc == 0
    assert "W_c = A1 ∩ A2 ∩ A3" in out and "forward reach" in out and "f550" in out


def test_workspace_json_and_plot(capsys, tmp_path):
    png = tmp_path / "ws.png"
    rc, out, _ = _run(capsys, "workspace", "--airframe", "paper-bench", "--grid", "120",
                      "--x-m-mm", "0", "--slider-length-mm", "800", "--eps-mm", "20",
                      "--plot", str(png), "--json", "--fig8")
    assert rc == 0
    res = json.loads(out)
    assert {"area_m2", "constrained_area_m2", "forward_reach_mm", "grid_n", "convergence",
            "baselines", "gain_vs_no_slider_mm", "gain_vs_fixed_start_mm"} <= res.keys()
    assert res["slider_length_m"] == 0.8 and res["x_M_m"] == 0.0 and res["grid_n"] == 120
    assert 0 < res["constrained_area_m2"] < res["area_m2"]
    assert len(res["fig8"]) == 10 and len(res["fig8_gains"]) == 4
    assert {g["grid_n"] for g in res["fig8_gains"]} == {120}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rc, out, _ = _run(capsys, "workspace", "--no-slider", "--grid", "120", "--json")
    bare = json.loads(out)
    assert bare["slider_length_m"] is None and "baselines" not in bare
    assert bare["forward_reach_mm"] < res["forward_reach_mm"]


def test_workspace_json_reports_converged_gains_against_both_baselines(capsys):
    """The flight build at x_M = -50 mm, 400 mm rail: the converged reach gain against no rail
    and no counterweight and against the counterweight fixed at the rail's start (test_workspace
    checks the same numbers through the library; 3 mm = the grid's residual plus rounding)."""
    rc, out, _ = _run(capsys, "workspace", "--grid", "200", "--json")
    res = json.loads(out)
    assert rc == 0 and res["airframe"] == "f550"
    assert res["gain_vs_no_slider_mm"] == pytest.approx(634.0, abs=3.0)
    assert res["gain_vs_fixed_start_mm"] == pytest.approx(370.0, abs=3.0)
    b = res["baselines"]
    assert b["no_slider"]["forward_reach_mm"] == pytest.approx(-16.0, abs=2.0)
    assert b["fixed_start"]["forward_reach_mm"] < res["forward_reach_mm"]
    c = res["convergence"]
    assert c["grid_n"] == 200 and c["half_grid_n"] == 100
    assert c["W_c_area_relative_change"] < 5e-3


def test_airframe_option_takes_a_toml_path_as_well_as_a_preset(capsys, tmp_path):
    # a copy of the paper-bench preset under another name, with a heavier counterweight
    src = load_airframe("paper-bench").source
    p = tmp_path / "my-bench.toml"
    p.write_text(open(src).read().replace("m_c_kg = 0.100", "m_c_kg = 0.300"))
    rc, out, _ = _run(capsys, "arm", "pose", "105", "115", "--airframe", str(p), "--json")
    by_path = json.loads(out)
    rc2, out, _ = _run(capsys, "arm", "pose", "105", "115", "--airframe", "paper-bench", "--json")
    preset = json.loads(out)
    assert rc == rc2 == 0
    assert by_path["brush_cm"] == preset["brush_cm"]             # same geometry
    assert by_path["cog_cm"][0] != pytest.approx(preset["cog_cm"][0], abs=0.05)  # its 300 g
    rc, out, _ = _run(capsys, "workspace", "--airframe", str(p), "--grid", "40", "--json")
    assert rc == 0 and json.loads(out)["constrained_area_m2"] > 0
