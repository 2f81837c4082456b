"""A mission's name is a label (issue 13): any text is valid, none becomes a path or markup.

Also: a mission none of whose panels can be cleaned is refused before the vehicle is touched.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from companion.cli import main
from companion.cli.fly import print_summary
from companion.flightdir import locate_flight
from companion.naming import file_stem, shown
from helpers.flights import low_rtl_args
from helpers.journal import small_plan
from mission.loader import load_mission

HOSTILE_NAMES = ["../../../x", "/tmp/abs-name", "a" * 300, "a\0b", "[/x]", "[bold red]x[/",
                 "x[/]", "$\\frac{", "..", ".", "-rf", "\x1b[2J\x1b]0;pwned\x07", "con",
                 "名前/パネル", "a b/c\\d", " ", "\u202e\u2066", "x\ny"]

GOOD = """\
name: {name}
altitude_ref: amsl
origin: {{lat: 24.45, lon: 54.37, alt_m: 12.0}}
cleaning:
  transit_alt_m: 8
panels:
  - id: {pid}
    corner: {{east_m: 1.0, north_m: 2.0, up_m: 0.3}}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.30
    length_m: 0.25
"""


def _mission(d: Path, name: str, pid: str = "A", extra: str = "") -> Path:
    p = d / "m.yaml"
    p.write_text(GOOD.format(name=json.dumps(name), pid=json.dumps(pid)) + extra,
                 encoding="utf-8")
    return p


@pytest.mark.parametrize("name", HOSTILE_NAMES, ids=range(len(HOSTILE_NAMES)))
def test_any_name_is_a_label_and_its_file_stem_is_safe(tmp_path, name):
    assert load_mission(_mission(tmp_path, name)).name == name
    stem = file_stem(name)
    assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*-[0-9a-f]{8}", stem), stem
    assert len(stem) <= 49 and stem not in (".", "..") and "/" not in stem
    assert file_stem(name) == stem                    # stable: the same mission, the same stem
    for sim in (False, True):
        place = locate_flight(mission_name=name, plan=small_plan(1, 1), sim=sim,
                              state_dir=tmp_path / "state")
        assert place.flight_dir.parent == Path("flights")
        assert place.flight_dir.name.startswith(stem)
        j = place.journal
        assert j.parent == tmp_path / "state" / "flights" and j.name.startswith(f"{stem}.")
        assert j.name.endswith(".sim.journal.json" if sim else ".journal.json")


def test_stems_of_labels_that_slug_alike_differ():
    assert file_stem("a/b") != file_stem("a b") != file_stem("a-b")


@pytest.mark.parametrize("name", HOSTILE_NAMES, ids=range(len(HOSTILE_NAMES)))
def test_plan_prints_the_name_literally(tmp_path, capsys, name):
    d = tmp_path / "m"
    d.mkdir()
    path = _mission(d, name, pid=name[:64] or "A")
    assert main(["plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "\x1b[2J" not in out and "\0" not in out
    if name.isprintable() and len(name) < 40 and name.strip():
        assert name in out


HOSTILE_SUMMARY = {
    "mission": "[/x]", "law": "[bold]", "flavor": "[/]", "completed": True,
    "panels": [{"id": "[/p]", "status": "[/s]", "reason": "[/r] \x1b[2J",
                "cleaned_fraction": 0.5, "strokes_done": 1, "strokes_planned": 2,
                "max_pitch_err_deg": 0.1, "rms_pitch_err_deg": 0.1, "max_cog_shift_pct": 0.1,
                "mean_cog_shift_pct": 0.1, "duration_s": 1.0, "energy_j": 1.0}],
    "panels_cleaned": 0, "panels_skipped": 1, "skipped": {"[/p]": "[/r] \x1b[2J"},
    "faults": {"[/f]": 1}, "flight_time_s": 1.0, "sim": True, "flight_dir": "flights/[/d]"}


def test_end_of_flight_summary_prints_markup_literally(capsys):
    print_summary(HOSTILE_SUMMARY)
    out = capsys.readouterr().out
    # the skipped map is derived from the panels (companion.summary) and their reasons are
    # printed once, from the panels: every text of the summary that reaches the screen is checked
    for text in ("[/x]", "[bold]", "[/p]", "[/s]", "[/r]", "[/f]", "flights/[/d]"):
        assert text in out
    assert "\x1b[2J" not in out


def test_report_of_a_flight_with_a_hostile_name_draws_and_prints(tmp_path, capsys):
    """``panelsweep report`` redraws the plots (mathtext '$' in titles) and prints."""
    from companion.summary import CONTACT_COLUMNS, CONTROL_COLUMNS

    d = tmp_path / "f"
    d.mkdir()
    summary = {**HOSTILE_SUMMARY, "mission": "$\\frac{[/x]", "panels": [{
        **HOSTILE_SUMMARY["panels"][0], "id": "$^{", "width_m": 0.3, "length_m": 0.25,
        "brush_width_m": 0.1}]}
    (d / "summary.json").write_text(json.dumps(summary))
    row = {c: "0" for c in CONTROL_COLUMNS} | {"phase": "clean", "panel": "$^{", "law": "x"}
    (d / "control.csv").write_text(",".join(CONTROL_COLUMNS) + "\n" + "".join(
        ",".join({**row, "t": str(t)}[c] for c in CONTROL_COLUMNS) + "\n" for t in (0, 1)))
    (d / "contact.csv").write_text(",".join(CONTACT_COLUMNS) + "\n")
    code = main(["report", str(d)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "$\\frac{[/x]" in out


@pytest.mark.slow
def test_fly_sim_with_a_markup_name_writes_its_summary_inside_flights(tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.chdir(tmp_path)
    path = _mission(tmp_path, "../../[/x]")
    # two strokes (the narrowest panel a 0.10 m brush cleans) and the test flights' low RTL:
    # what is checked is where the flight's files go, which any flight shows
    path.write_text(path.read_text().replace("transit_alt_m: 8", "transit_alt_m: 3")
                    .replace("width_m: 0.30", "width_m: 0.10"))
    out_json = tmp_path / "s.json"
    code = main(["fly", "--sim", str(path), "--quiet", "--no-plots", *low_rtl_args(),
                 "--summary", str(out_json)])
    out, err = capsys.readouterr()
    assert code == 0, err[-2000:]
    s = json.loads(out_json.read_text())
    assert s["mission"] == "../../[/x]"
    (fd,) = (tmp_path / "flights").iterdir()
    assert fd.name.startswith(file_stem("../../[/x]"))
    assert (fd / "flight.tlog").exists() and (fd / "control.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flights", "m.yaml", "s.json"]
    assert "../../[/x]" in out


def test_shown_escapes_markup_and_control_characters():
    from rich.console import Console

    con = Console(record=True, width=200)
    con.print(shown("[/x] [bold]b\x1b[2J\0"))
    text = con.export_text()
    assert "[/x] [bold]b\\x1b[2J\\x00" in text


# ---- a mission with nothing to clean never takes off -------------------------------------------

UNREACHABLE = "  hover_offset_y_m: 2.0\n  hover_offset_z_m: 2.0\n"


def test_fly_refuses_a_mission_whose_every_panel_is_not_cleanable(tmp_path, monkeypatch,
                                                                  capsys):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "m.yaml"
    p.write_text(GOOD.format(name='"t"', pid='"A"').replace(
        "  transit_alt_m: 8\n", "  transit_alt_m: 8\n" + UNREACHABLE))
    assert main(["plan", str(p)]) == 0        # planning reports it, it is no file error
    capsys.readouterr()
    code = main(["fly", "--sim", str(p), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert all(ln.startswith(f"panelsweep: error: {p}: ") for ln in lines), err
    assert "panels[0] 'A': not cleanable" in err and "not taking off" in lines[-1]
    assert not (tmp_path / "flights").exists()     # nothing connected, nothing written
