"""Coverage from the brush contact path, the summary, the plots and `panelsweep report`."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.summary import (
    CONTACT_COLUMNS,
    ControlLog,
    PanelInfo,
    build_summary,
    coverage_grid,
    read_contact_csv,
    read_control_csv,
    reference_length_x,
)
from mission.airframe import load_airframe


def _strokes(width=0.6, length=1.0, brush=0.1, skip=(), y0=0.0, y1=None, n_pts=200):
    """Boustrophedon contact path with strokes at x = brush/2 + k*brush."""
    y1 = length if y1 is None else y1
    pts, contact = [], []
    k = 0
    x = brush / 2
    while x < width:
        ys = np.linspace(y0, y1, n_pts) if k % 2 == 0 else np.linspace(y1, y0, n_pts)
        pts.append(np.stack([np.full(n_pts, x), ys], axis=1))
        contact.append(np.full(n_pts, k not in skip))
        # lift-off between strokes: a non-contact sample in between
        pts.append(np.array([[x + brush / 2, ys[-1]]]))
        contact.append(np.array([False]))
        k += 1
        x += brush
    return np.concatenate(pts), np.concatenate(contact)


def test_lx_star_matches_paper():
    # section VI: L_x* = 58.5 cm (MODEL-NOTES 14: 58.48 cm)
    assert reference_length_x(load_airframe("paper-bench")) == pytest.approx(0.5848, abs=5e-4)


def test_full_boustrophedon_covers_the_panel():
    pts, c = _strokes()
    grid, frac = coverage_grid(pts, c, 0.6, 1.0, 0.1)
    assert grid.shape == (200, 120)
    assert frac > 0.99


def test_missing_stroke_and_contact_loss_reduce_coverage():
    pts, c = _strokes(skip=(2,))
    _, frac = coverage_grid(pts, c, 0.6, 1.0, 0.1)
    assert frac == pytest.approx(5 / 6, abs=0.01)
    pts, c = _strokes(y1=0.5)  # every stroke only reaches half way
    _, frac = coverage_grid(pts, c, 0.6, 1.0, 0.1)
    assert frac == pytest.approx(0.5, abs=0.01)


def test_no_contact_no_coverage_and_gaps_not_bridged():
    pts, c = _strokes()
    _, frac = coverage_grid(pts, np.zeros_like(c), 0.6, 1.0, 0.1)
    assert frac == 0.0
    # two contact samples 0.5 m apart are not joined (the brush lifted in between)
    _, frac = coverage_grid(np.array([[0.3, 0.0], [0.3, 0.5]]), np.array([True, True]),
                            0.6, 1.0, 0.1)
    assert frac < 0.01


def _fake_flight(d: Path) -> None:
    log = ControlLog(d / "control.csv")
    t = np.arange(0, 20, 0.02)
    for ti in t:
        phase = "clean" if 5 <= ti < 15 else "transit"
        log.write({"t": float(ti), "phase": phase, "panel": "A" if 4 <= ti < 16 else "",
                   "stroke": "", "q1": 1.0, "q2": 1.1, "d_c_sp": 0.1, "d_c": 0.1, "duty": 0.0,
                   "pitch": math.radians(2 * math.sin(ti)), "roll": 0.0, "pitch_rate": 0.0,
                   "pitch_err": math.radians(2 * math.sin(ti)), "cog_x": 0.01, "brush": 1.0,
                   "n": 0.0, "e": 0.0, "d": -2.0, "pos_err": 0.01, "battery_v": 16.0,
                   "battery_a": 10.0, "motor_imbalance": 0.05, "law": "static"})
    log.close()
    pts, c = _strokes()
    with open(d / "contact.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CONTACT_COLUMNS)
        for i, ((x, y), ci) in enumerate(zip(pts, c)):
            w.writerow([i * 0.01, "A", x, y, 3.0 if ci else 0.0])


def test_summary_keys_and_metrics(tmp_path: Path):
    _fake_flight(tmp_path)
    af = load_airframe("f550")
    lx = reference_length_x(af)
    log = read_control_csv(tmp_path / "control.csv")
    contact = read_contact_csv(tmp_path / "contact.csv")
    panels = [PanelInfo("A", 0.6, 1.0, 0.1, 6, status="cleaned", strokes_done=6),
              PanelInfo("B", 0.6, 1.0, 0.1, 0, feasible=False, status="skipped",
                        reason="unreachable")]
    s = build_summary(mission="m", panels=panels, log=log, contact=contact,
                      faults={"tilt": 1}, lx_star_m=lx, contact_source="sim")
    pa = s["panels"][0]
    for key in ("id", "status", "cleaned_fraction", "max_pitch_err_deg", "rms_pitch_err_deg",
                "max_cog_shift_pct", "mean_cog_shift_pct", "duration_s", "energy_j"):
        assert key in pa
    assert pa["cleaned_fraction"] > 0.99
    assert pa["max_pitch_err_deg"] == pytest.approx(2.0, abs=0.01)
    assert pa["rms_pitch_err_deg"] == pytest.approx(2 / math.sqrt(2), rel=0.05)
    assert pa["max_cog_shift_pct"] == pytest.approx(1 / lx, rel=1e-3)
    assert pa["duration_s"] == pytest.approx(12.0, abs=0.05)
    assert pa["energy_j"] == pytest.approx(160 * 12, rel=0.01)
    assert s["panels_cleaned"] == 1 and s["panels_skipped"] == 1
    assert s["skipped"] == {"B": "unreachable"}
    assert s["faults"] == {"tilt": 1}
    json.dumps(s)


def test_report_cli_redraws_plots(tmp_path: Path):
    from companion.cli import main

    _fake_flight(tmp_path)
    af = load_airframe("f550")
    s = build_summary(mission="m", panels=[PanelInfo("A", 0.6, 1.0, 0.1, 6, status="cleaned")],
                      log=read_control_csv(tmp_path / "control.csv"),
                      contact=read_contact_csv(tmp_path / "contact.csv"), faults={},
                      lx_star_m=reference_length_x(af), contact_source="sim")
    (tmp_path / "summary.json").write_text(json.dumps(s))
    assert main(["report", str(tmp_path)]) == 0
    for name in ("timeseries.png", "brush_paths.png"):
        p = tmp_path / name
        assert p.exists() and p.stat().st_size > 10_000
    assert main(["report", str(tmp_path / "nope")]) == 2


def test_summary_table_fits_an_80_column_terminal(capsys, monkeypatch):
    """The per-panel table is readable in a plain terminal: nothing cut to an ellipsis, and a
    skipped panel's reason printed in full below it."""
    from companion.cli.fly import print_summary

    monkeypatch.setenv("COLUMNS", "80")
    row = {"id": "R1", "status": "cleaned", "reason": "", "cleaned_fraction": 0.913,
           "strokes_done": 10, "strokes_planned": 10, "max_pitch_err_deg": 12.4,
           "rms_pitch_err_deg": 1.75, "max_cog_shift_pct": 13.06, "mean_cog_shift_pct": 0.78,
           "duration_s": 1414.0, "energy_j": 147600.0}
    skipped = {**row, "id": "R2", "status": "skipped", "cleaned_fraction": 0.0,
               "reason": "position accuracy 2.0 m > 0.05 m"}
    print_summary({"mission": "rooftop-3", "law": "dynamic", "flavor": "arducopter",
                   "panels": [row, skipped], "panels_cleaned": 1, "panels_skipped": 1,
                   "faults": {}})
    out = capsys.readouterr().out
    assert "…" not in out
    assert "R2: position accuracy 2.0 m > 0.05 m" in out
    assert "1414" in out and "147.6" in out and "91.3" in out


def test_report_json_is_json_only(tmp_path: Path, capsys):
    """`report --json DIR` prints one JSON document on stdout (the plots written are in it),
    so a script can pipe it into a JSON parser."""
    from companion.cli import main

    _fake_flight(tmp_path)
    s = build_summary(mission="m", panels=[PanelInfo("A", 0.6, 1.0, 0.1, 6, status="cleaned")],
                      log=read_control_csv(tmp_path / "control.csv"),
                      contact=read_contact_csv(tmp_path / "contact.csv"), faults={},
                      lx_star_m=reference_length_x(load_airframe("f550")),
                      contact_source="sim")
    (tmp_path / "summary.json").write_text(json.dumps(s))
    capsys.readouterr()
    assert main(["report", "--json", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out)   # the whole of stdout
    assert doc["summary"]["panels"][0]["id"] == "A"
    assert sorted(Path(p).name for p in doc["plots"]) == ["brush_paths.png", "timeseries.png"]
    assert all(Path(p).exists() for p in doc["plots"])
    # without a summary.json: still one JSON document, summary null
    (tmp_path / "summary.json").unlink()
    assert main(["report", "--json", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"] is None and [Path(p).name for p in doc["plots"]] == ["timeseries.png"]


def _spiky_flight(d: Path) -> None:
    """Two sorties over panel A (take-off, transit, over the panel, return each), with 25°
    pitch-error spikes in transit and |e_θ| <= 2° at the panel."""
    log = ControlLog(d / "control.csv")
    t = 0.0
    for _sortie in range(2):
        for phase, dur in (("takeoff", 4.0), ("transit", 4.0), ("approach", 2.0),
                           ("clean", 8.0), ("retract", 2.0), ("return", 4.0)):
            for ti in np.arange(t, t + dur, 0.05):
                e = 2 * math.sin(ti) if phase not in ("transit", "takeoff", "return") else \
                    (25.0 if int(ti * 20) % 40 == 0 else 1.0)
                log.write({"t": float(ti), "phase": phase,
                           "panel": "A" if phase in ("approach", "clean", "retract") else "",
                           "stroke": "", "q1": 1.0, "q2": 1.1, "d_c_sp": 0.10 + 0.01 * ti / 40,
                           "d_c": 0.1, "duty": 0.0, "pitch": 0.0, "roll": 0.0,
                           "pitch_rate": 0.0, "pitch_err": math.radians(e), "cog_x": 0.01,
                           "brush": 1.0, "n": 0.0, "e": 0.0, "d": -2.0, "pos_err": 0.01,
                           "battery_v": 16.0, "battery_a": 10.0, "motor_imbalance": 0.05,
                           "law": "static"})
            t += dur
    log.close()


def test_timeseries_scaled_to_the_panels_sorties_and_setpoint_marked(tmp_path: Path):
    import matplotlib.pyplot as plt

    from companion.plots import timeseries_figure

    _spiky_flight(tmp_path)
    fig = timeseries_figure(read_control_csv(tmp_path / "control.csv"), {"sim": True})
    try:
        a0, a1 = fig.axes[0], fig.axes[1]
        lo, hi = a0.get_ylim()
        # the 25° transit spikes do not set the scale; the panel's ±2° fills it
        assert 2.0 < hi < 3.0 and lo == -hi
        note = " ".join(t.get_text() for t in a0.texts)
        assert "beyond ±" in note and "max |e_θ| 25.0°" in note and "away from the panels" in note
        assert {t.get_text() for t in a0.get_legend().get_texts()} == {
            "transit / take-off / return", "at a panel"}
        # every sortie's take-off marked and named
        sorties = sorted(t.get_text() for t in fig.axes[3].texts)
        assert sorties == ["sortie 1", "sortie 2"]
        assert sum(1 for t in a0.texts if t.get_text() == "A") == 2   # one label per visit
        # the set-point is drawn on top of the measured position, dashed
        lines = {ln.get_label(): ln for ln in a1.get_lines()}
        sp, meas = lines["set-point d_c,d"], lines["measured d_c"]
        assert sp.get_linestyle() == "--" and sp.get_zorder() > meas.get_zorder()
        assert "simulated s" in fig.axes[3].get_xlabel()
    finally:
        plt.close(fig)


def test_brush_paths_show_the_missed_area(tmp_path: Path):
    """A skipped stroke shows as the missed colour over 1/6 of the panel, with a legend."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb

    from companion.plots import MISSED_COLOUR, brush_paths_figure

    pts, c = _strokes(skip=(2,))
    contact = {"A": {"t": np.arange(len(c)) * 0.01, "x_s": pts[:, 0], "u_s": pts[:, 1],
                     "force": np.where(c, 1.0, 0.0)}}
    panel = {"id": "A", "width_m": 0.6, "length_m": 1.0, "brush_width_m": 0.1,
             "status": "cleaned", "cleaned_fraction": 5 / 6}
    fig = brush_paths_figure([panel], contact)
    try:
        labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
        assert labels == ["cleaned", "missed (never brushed)", "brush contact path"]
        img = fig.axes[0].get_images()[0]
        rgba = img.cmap(img.norm(np.asarray(img.get_array())))[..., :3]
        missed = np.all(np.isclose(rgba, to_rgb(MISSED_COLOUR), atol=0.01), axis=-1)
        assert missed.mean() == pytest.approx(1 / 6, abs=0.01)
        assert "16.7% missed" in fig.axes[0].get_title()
    finally:
        plt.close(fig)


def _row(pid, status, reason="", **kw):
    return {"id": pid, "status": status, "reason": reason, "cleaned_fraction": 0.0,
            "strokes_done": 0, "strokes_planned": 10, "max_pitch_err_deg": 20.0,
            "rms_pitch_err_deg": 13.0, "max_cog_shift_pct": 1.0, "mean_cog_shift_pct": 0.5,
            "duration_s": 10.0, "energy_j": 1000.0, **kw}


def test_exit_codes_follow_the_statuses():
    from companion.cli.fly import exit_code

    assert exit_code({"panels": [_row("A", "cleaned"), _row("B", "cleaned")]}) == 0
    assert exit_code({"panels": [_row("A", "cleaned"), _row("B", "aborted", "jam")]}) == 3
    assert exit_code({"panels": [_row("A", "cleaned"), _row("B", "partial", "low")]}) == 3
    assert exit_code({"panels": [_row("A", "skipped", "gps"), _row("B", "skipped", "gps")]}) == 4
    assert exit_code({"panels": []}) == 4


def test_summary_prints_statuses_and_each_reason_once(capsys, monkeypatch):
    """The overall line counts the table's own words (aborted is not 'skipped'); a reason
    shared by panels is printed once with their ids; the pitch line says what it is over."""
    from companion.cli.fly import print_summary

    monkeypatch.setenv("COLUMNS", "100")
    acc = "position accuracy 2.00 m > 0.10 m: refused to clean"
    print_summary({"mission": "m", "panels": [
        _row("R1", "aborted", "slider_jam"), _row("R2", "skipped", acc),
        _row("R3", "skipped", acc), _row("R4", "cleaned", cleaned_fraction=1.0)],
        "faults": {"slider_jam": 1}, "flight_time_s": 100.0, "sim": True,
        "rms_pitch_err_deg": 13.2, "max_pitch_err_deg": 36.0, "pitch_err_over": "panels"})
    out = capsys.readouterr().out
    assert out.count(acc) == 1 and "R2, R3: " + acc in out
    assert out.count("slider_jam") == 2      # the reason line and the faults line
    assert "panels: 1 aborted, 2 skipped, 1 cleaned (of 4)" in out
    assert "pitch error 13.200 deg RMS, 36.00 max (at the panels)" in out


def test_overall_pitch_error_from_the_per_panel_ticks(tmp_path: Path):
    """A flight that never brushed (refused at every panel) reports the same pitch error overall
    as per panel, not 0.000 (the overall used only brushing ticks)."""
    log = ControlLog(tmp_path / "control.csv")
    for ti in np.arange(0, 10, 0.02):
        phase = "approach" if 2 <= ti < 8 else "transit"
        log.write({"t": float(ti), "phase": phase, "panel": "A" if phase == "approach" else "",
                   "stroke": "", "q1": 1.0, "q2": 1.1, "d_c_sp": 0.1, "d_c": 0.1, "duty": 0.0,
                   "pitch": 0.0, "roll": 0.0, "pitch_rate": 0.0,
                   "pitch_err": math.radians(20.0 if phase == "approach" else 2.0),
                   "cog_x": 0.01, "brush": 0.0, "n": 0.0, "e": 0.0, "d": -2.0, "pos_err": 0.5,
                   "battery_v": 16.0, "battery_a": 10.0, "motor_imbalance": 0.05,
                   "law": "static"})
    log.close()
    s = build_summary(mission="m", panels=[PanelInfo("A", 0.6, 1.0, 0.1, 6, status="skipped",
                                                     reason="gps")],
                      log=read_control_csv(tmp_path / "control.csv"), contact={}, faults={},
                      lx_star_m=0.58, contact_source="sim")
    assert s["panels"][0]["rms_pitch_err_deg"] == pytest.approx(20.0)
    assert s["rms_pitch_err_deg"] == pytest.approx(20.0)
    assert s["pitch_err_over"] == "panels"
    assert s["panels_by_status"] == {"skipped": 1}


def test_progress_line_labels_its_clocks():
    from companion.cli.fly import progress_line

    kw = dict(sortie=2, label="panel R2 (clean)", panels_over=1, panels_total=3,
              strokes_done=21, strokes_total=54, stroke="2/10", t_loop=1234.5, t_wall=40.25,
              pitch_deg=0.31, slider_cm=18.24)
    assert progress_line(sim=True, **kw) == (
        "[sim 1234.5 s, wall 40.2 s] sortie 2: panel R2 (clean); panels 1/3, strokes 21/54 "
        "(stroke 2/10); pitch +0.31 deg, slider 18.2 cm")
    assert progress_line(sim=False, **kw).startswith("[flight 1234.5 s] sortie 2")


def test_control_csv_header_carries_units(tmp_path: Path):
    """control.csv says its units in its header (the CLI speaks deg and cm, the log SI) and
    reads back under the bare names; a log written before the units reads the same."""
    from companion.summary import CONTROL_COLUMNS, CONTROL_HEADER

    _fake_flight(tmp_path)
    head = (tmp_path / "control.csv").read_text().splitlines()[0].split(",")
    assert head == list(CONTROL_HEADER)
    for name in ("t_s", "pitch_rad", "pitch_err_rad", "d_c_m", "d_c_sp_m", "cog_x_m",
                 "pitch_rate_rad_s", "q1_rad", "battery_v", "battery_a", "duty", "phase"):
        assert name in head
    log = read_control_csv(tmp_path / "control.csv")
    assert set(log) == set(CONTROL_COLUMNS)
    old = tmp_path / "old.csv"
    lines = (tmp_path / "control.csv").read_text().splitlines()
    old.write_text("\n".join([",".join(CONTROL_COLUMNS), *lines[1:]]) + "\n")
    old_log = read_control_csv(old)
    assert set(old_log) == set(CONTROL_COLUMNS)
    assert np.array_equal(old_log["pitch_err"], log["pitch_err"])


def test_time_by_phase_adds_up_to_the_flight(tmp_path: Path, capsys, monkeypatch):
    """The flown time split the way the plan's estimate compares (brushing, transit ...), and
    the summary's time line shows planned and flown side by side."""
    from companion.cli.fly import print_summary

    _fake_flight(tmp_path)
    s = build_summary(mission="m", panels=[PanelInfo("A", 0.6, 1.0, 0.1, 6, status="cleaned")],
                      log=read_control_csv(tmp_path / "control.csv"),
                      contact=read_contact_csv(tmp_path / "contact.csv"), faults={},
                      lx_star_m=0.58, contact_source="sim",
                      meta={"plan_duration_s": 12.0, "sorties": 1, "sim": True})
    by = s["time_by_phase_s"]
    assert by["brushing"] == pytest.approx(10.0, abs=0.05)
    assert by["transit"] == pytest.approx(9.98, abs=0.05)
    assert sum(by.values()) == pytest.approx(s["flight_time_s"], abs=0.1)
    monkeypatch.setenv("COLUMNS", "200")
    print_summary(s)
    out = capsys.readouterr().out
    assert "time: planned 12 s (one sortie, no waits); flown 20 s in 1 sortie(s) = " in out
    assert "10 brushing" in out and "10 transit" in out
