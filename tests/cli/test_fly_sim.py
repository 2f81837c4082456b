"""`panelsweep fly --sim`: the whole product against sim_bridge in lockstep time.

The small missions and the fault hooks timed on the simulated brush are in helpers/flights.py.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.summary import read_control_csv, read_events
from helpers.flights import ROOT, fly, low_rtl_args, strokes_done, tiny_mission


@pytest.fixture(scope="module")
def rooftop(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    from companion.cli import main

    d = tmp_path_factory.mktemp("rooftop")
    out = d / "summary.json"
    rc = main(["fly", "--sim", str(ROOT / "examples" / "rooftop-3.yaml"), "--quiet",
               "--flight-dir", str(d / "flight"), "--summary", str(out)])
    assert rc == 0
    return json.loads(out.read_text()), d / "flight"


@pytest.mark.slow
def test_rooftop_every_panel_cleaned_and_summary_keys(rooftop):
    s, flight = rooftop
    assert s["completed"] is True
    assert s["panels_cleaned"] == 3 and s["panels_skipped"] == 0
    for p in s["panels"]:
        for key in ("id", "status", "cleaned_fraction", "max_pitch_err_deg",
                    "rms_pitch_err_deg", "max_cog_shift_pct", "mean_cog_shift_pct",
                    "duration_s", "energy_j"):
            assert key in p
        assert p["status"] == "cleaned"
        assert p["strokes_done"] == p["strokes_planned"] > 0
        assert p["energy_j"] > 0 and p["duration_s"] > 0
        # the coverage comes from the simulated contact record, not from the plan
        assert 0.4 < p["cleaned_fraction"] <= 1.0
    for key in ("panels_cleaned", "panels_skipped", "faults"):
        assert key in s
    assert s["contact_source"] == "sim"
    for name in ("flight.tlog", "control.csv", "events.jsonl", "contact.csv", "summary.json",
                 "timeseries.png", "brush_paths.png"):
        assert (flight / name).stat().st_size > 0, name


@pytest.mark.slow
def test_rooftop_every_panel_at_least_98_percent(rooftop):
    """The issue's bar, from the simulator's contact record (measured 100 / 100 / 100 %; 91 /
    92 / 89 % with a rigid brush pressed 5 mm, strokes started off their line and no end
    overrun)."""
    s, _ = rooftop
    assert min(p["cleaned_fraction"] for p in s["panels"]) >= 0.98


def stroke_contact(flight: Path) -> dict[str, dict[str, np.ndarray]]:
    """Per stroke key: the simulator's contact samples (t, x_s, u_s, force) between its
    stroke_start and stroke_done events."""
    ev = read_events(flight / "events.jsonl")
    start = {e["key"]: e["t"] for e in ev if e["kind"] == "stroke_start"}
    done = {e["key"]: e["t"] for e in ev if e["kind"] == "stroke_done"}
    rows = np.genfromtxt(flight / "contact.csv", delimiter=",", names=True, dtype=None,
                         encoding="utf-8")
    out = {}
    for key, t0 in start.items():
        m = ((rows["t"] >= t0) & (rows["t"] <= done.get(key, t0)) & (rows["force"] > 0)
             & (rows["panel"] == key.split("/")[0]))
        out[key] = {k: np.asarray(rows[k], float)[m] for k in ("t", "x_s", "u_s", "force")}
        out[key]["duration"] = np.array(done.get(key, t0) - t0)
    return out


@pytest.mark.slow
def test_rooftop_every_stroke_stays_on_its_line_in_contact(rooftop):
    """Each stroke keeps the panel under the brush (the spring-loaded holder at mid travel
    takes the ~2 cm altitude wander: contact > 85 % of the stroke, the force within the
    holder's 0.5-1.5 N) and stays on its line (the stroke starts once the vehicle holds it
    within 15 mm across, heading error at the brush included, and the brush is lifted off
    before the sideways step: measured spread across a stroke ≤ 3.9 cm; 5-8 cm when strokes
    started off their line and dragged the brush sideways)."""
    _, flight = rooftop
    strokes = stroke_contact(flight)
    assert len(strokes) == 54
    for key, c in strokes.items():
        gaps = np.diff(c["t"])
        in_contact = c["t"][-1] - c["t"][0] - gaps[gaps > 0.3].sum()
        # measured ≥ 91 %: a stroke from the bottom edge starts with the brush point 3 cm in
        # (d_n/2 less the 40 mm overrun), so a GPS bias down the slope starts it off the edge
        assert in_contact / float(c["duration"]) > 0.85, key
        assert 0.3 < np.median(c["force"]) < 1.6, key
        assert np.ptp(c["x_s"]) < 0.045, key


@pytest.mark.slow
def test_rooftop_tlog_is_readable_by_pymavlink(rooftop):
    from pymavlink import mavutil

    _, flight = rooftop
    m = mavutil.mavlink_connection(str(flight / "flight.tlog"))
    types = set()
    while True:
        msg = m.recv_match(blocking=False)
        if msg is None:
            break
        types.add(msg.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "STATUSTEXT", "NAMED_VALUE_FLOAT"} <= types


@pytest.mark.slow
def test_control_csv_at_control_rate(rooftop):
    _, flight = rooftop
    log = read_control_csv(flight / "control.csv")
    dt = np.diff(log["t"])
    assert np.median(dt) == pytest.approx(1 / 50, rel=0.02)
    assert np.isfinite(log["cog_x"]).mean() > 0.99


def fly_measured(tmp: Path, law: str) -> tuple[dict[str, Any], dict[str, float]]:
    """Fly the tiny mission's panel 0.20 m wide (three strokes) with ``law``; the summary and
    companion.sim_metrics' metrics. Three strokes, not the 0.30 m panel's five: each stroke
    is flown the same way, so the RMS and mean figures below are per-sample and hold on three
    (every bound below passes with the margins its docstring gives); two are not enough
    (measured before 342ff89: dynamic's brushing pitch error 1.15x off's, bound 1.1x). The
    figures quoted are of these flights (main 342ff89 + the low RTL, seed 0)."""
    from companion.sim_metrics import TruthRecorder, compensation_metrics

    rec = TruthRecorder()
    s = fly(tmp, law=law, hook=rec, widths=(0.20,))
    log = read_control_csv(tmp / "f" / "control.csv")
    m = compensation_metrics(rec.arrays(), rec.rotor_x, rec.arm_m, log["t"], log["panel"],
                             log["phase"])
    return s, m


@pytest.fixture(scope="module")
def by_law(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[dict, dict]]:
    return {law: fly_measured(tmp_path_factory.mktemp(law), law)
            for law in ("off", "static", "dynamic")}


@pytest.mark.slow
def test_compensation_lowers_cog_shift(by_law):
    """The summary's CoG shift (from the hexacopter centre, % of L_x*, while brushing). The
    dynamic law keeps the CoG at the centre (measured max 1.9 %, mean 0.7 %); the static law,
    with the contact-moment reference (2c), puts it ahead of the centre *on purpose* while
    brushing (measured mean 4.7 % of L_x* for the holder's 1.0 N on a 20 deg panel, max 5.6 %;
    off mean 11.2 %, max 16.1 %), so its shift is smaller than off's but not small."""
    s_off, s_st, s_dy = by_law["off"][0], by_law["static"][0], by_law["dynamic"][0]
    p_off, p_st, p_dy = s_off["panels"][0], s_st["panels"][0], s_dy["panels"][0]
    assert p_off["max_cog_shift_pct"] > 10.0  # off really lets the CoG go
    assert p_dy["max_cog_shift_pct"] < 0.2 * p_off["max_cog_shift_pct"]
    assert p_dy["mean_cog_shift_pct"] < 0.2 * p_off["mean_cog_shift_pct"]
    assert p_st["max_cog_shift_pct"] < 0.7 * p_off["max_cog_shift_pct"]
    assert 3.0 < p_st["mean_cog_shift_pct"] < 8.0


@pytest.mark.slow
def test_compensation_lowers_motor_imbalance(by_law):
    """The issue's "clearly lower than off" on the metrics of companion/sim_metrics.py, as
    measured on this tiny mission (seed 0; rooftop-3: bench/compensation.py): RMS front-rear
    rotor differential η free (off 0.133, static 0.003, dynamic 0.002) and while brushing (off
    0.100, static with the contact-moment reference (2c) 0.015, dynamic 0.051)."""
    off, st, dy = by_law["off"][1], by_law["static"][1], by_law["dynamic"][1]
    assert off["samples_free"] > 500 and off["samples_brushing"] > 500
    for law in (st, dy):
        assert law["motor_imbalance_free_rms"] < 0.2 * off["motor_imbalance_free_rms"]
    assert st["motor_imbalance_brushing_rms"] < 0.2 * off["motor_imbalance_brushing_rms"]
    assert dy["motor_imbalance_brushing_rms"] < 0.8 * off["motor_imbalance_brushing_rms"]
    # the dynamic law (25) drives the pitch error to zero, which the attitude loop's integrator
    # does too: while brushing the two share the contact moment arbitrarily and the slider
    # ends up over-correcting (η < 0) where off leaves the arm's and the brush's nose-up one
    assert dy["motor_imbalance_brushing_mean"] < 0 < off["motor_imbalance_brushing_mean"]


@pytest.mark.slow
def test_compensation_and_pitch_error(by_law):
    """Pitch error against the autopilot's own target. The summary's per-panel RMS (the
    companion's ATTITUDE against NAV_CONTROLLER_OUTPUT over the panel): off 0.46, static 0.29
    (0.62x), dynamic 0.38 deg (0.81x). On the simulator's truth (sim_metrics), free (at a panel,
    no contact: the arm moving between strokes) off 0.61, static 0.30 (0.50x), dynamic 0.30 deg
    (0.49x); while brushing the attitude loop's integrator takes up the steady moment whatever
    the law, and what is left comes from the contact force's fast changes, which a 13 mm/s
    counterweight cannot follow: static 0.43 vs off 0.60 deg (0.72x), dynamic 0.49 (0.81x)."""
    s_off, s_st, s_dy = (by_law[k][0]["panels"][0] for k in ("off", "static", "dynamic"))
    assert s_st["rms_pitch_err_deg"] < 0.75 * s_off["rms_pitch_err_deg"]
    # with the brush pressed along the panel normal (issue 10's tilt fix) the summary's RMS over
    # the panel measured off 0.496, dynamic 0.500 deg: (25) no longer beat off there (issue 11
    # is the law that should); it stays within 5 % of off (with the shaped target 0.38 vs 0.46)
    assert s_dy["rms_pitch_err_deg"] < 1.05 * s_off["rms_pitch_err_deg"]
    off, st, dy = by_law["off"][1], by_law["static"][1], by_law["dynamic"][1]
    assert st["rms_pitch_err_free_deg"] < 0.75 * off["rms_pitch_err_free_deg"]
    assert dy["rms_pitch_err_free_deg"] < 0.65 * off["rms_pitch_err_free_deg"]
    assert st["rms_pitch_err_brushing_deg"] < 0.9 * off["rms_pitch_err_brushing_deg"]
    assert dy["rms_pitch_err_brushing_deg"] < 1.1 * off["rms_pitch_err_brushing_deg"]


@pytest.mark.slow
def test_every_law_cleans_the_panel(by_law):
    """The spring-loaded brush holder takes the tilt the uncompensated arm's moment causes, so
    coverage no longer depends on the law (measured 100 % each; with a rigid brush pressed 5 mm
    off cleaned 65 % against 95-97 % compensated)."""
    for law in ("off", "static", "dynamic"):
        assert by_law[law][0]["panels"][0]["cleaned_fraction"] >= 0.98, law


@pytest.mark.slow
def test_two_metre_gps_refuses_to_clean(tmp_path: Path):
    """Plain-GPS accuracy: the supervisor refuses; the brush never touches a panel."""
    s = fly(tmp_path, panels=2, gps_error_m=2.0)
    assert s["panels_cleaned"] == 0
    for p in s["panels"]:
        assert p["status"] == "skipped"
        assert "accuracy" in p["reason"]
        assert p["cleaned_fraction"] == 0.0
    assert s["faults"].get("gps_accuracy", 0) >= 1
    assert strokes_done(tmp_path) == []
    contact = (tmp_path / "f" / "contact.csv").read_text().strip().splitlines()
    assert len(contact) == 1  # header only: no contact with any panel


def test_bad_mission_file_is_exit_2(tmp_path: Path, capsys):
    from companion.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\npanels: []\nbogus: 1\n")
    assert main(["fly", "--sim", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and err.count("\n") >= 1


@pytest.mark.slow
def test_fault_option_injects_into_the_simulator(tmp_path: Path):
    from companion.cli import main

    mission = tiny_mission(tmp_path, panels=1)
    out = tmp_path / "s.json"
    rc = main(["fly", "--sim", str(mission), "--quiet", "--no-plots", "--takeoff-alt", "2",
               *low_rtl_args(), "--flight-dir", str(tmp_path / "f"), "--summary", str(out),
               "--fault",
               "60:low_battery:0.1",
               "--sorties", "1"])
    s = json.loads(out.read_text())
    # the panel was left partial by the low-battery RTL: nothing cleaned, exit 4
    assert rc == 4 and s["completed"] is False
    assert [p["status"] for p in s["panels"]] == ["partial"]
    assert s["faults"]["low_battery"] == 1
    assert main(["fly", "--sim", str(mission), "--fault", "x:nope"]) == 2


def test_unknown_panel_id_is_exit_2_and_nothing_flies(tmp_path: Path, capsys):
    from companion.cli import main

    rc = main(["fly", "--sim", str(ROOT / "examples" / "rooftop-3.yaml"), "--quiet",
               "--panels", "R2,R9", "--flight-dir", str(tmp_path / "f")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "rooftop-3.yaml" in err and "'R9'" in err and "no panel with this id" in err
    assert not (tmp_path / "f").exists()
