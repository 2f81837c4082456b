"""`panelsweep plan`: table, JSON keys, plot, QGC file; a bad mission exits 2 with the errors."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from companion.cli import main
from mission.plan_io import Plan

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_plan_writes_json_plot_qgc(tmp_path, capsys):
    out, png, qgc = tmp_path / "p.json", tmp_path / "p.png", tmp_path / "p.plan"
    rc = main(["plan", str(EXAMPLES / "rooftop-3.yaml"), "--json", str(out), "--plot", str(png),
               "--qgc", str(qgc)])
    assert rc == 0
    text = capsys.readouterr().out
    for col in ("strokes", "segs", "Δp_y", "margin mm", "time s", "CoG %L_x*"):
        assert col in text
    assert "R1" in text and "3/3 panels planned" in text
    d = json.loads(out.read_text())
    assert [p["id"] for p in d["panels"]] == ["R1", "R2", "R3"]
    for p in d["panels"]:
        assert p["feasible"] is True and p["reason"] is None
        assert p["segments"] == 2 and p["strokes"] >= 10  # the 30 mm end overrun
        assert p["duration_s"] > 0 and p["max_cog_shift_pct"] > 0 and p["margin_mm"] > 0
        cols = [seg["strokes"] for seg in p["segment_plans"]]
        assert sum(len(c["direction"]) for c in cols) == p["strokes"]
        assert all(len(c["x_S_m"]) == len(c["profile"]) == len(c["direction"]) for c in cols)
        assert len(p["profiles"]) == 1   # one arm motion per panel: the down strokes reverse it
    back = Plan.from_json(out.read_text())
    assert back.to_json() == out.read_text()
    for st in back.panels[0].strokes:   # lat/lon/alt computed again on load
        assert len(st.hover_ned_m) == 3 and all(map(math.isfinite, st.hover_lla))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    q = json.loads(qgc.read_text())
    assert q["fileType"] == "Plan" and q["mission"]["items"]


def test_json_to_stdout(capsys):
    assert main(["plan", str(EXAMPLES / "latlon.yaml"), "--json", "-"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["mission"] == "latlon-streetlights" and len(d["panels"]) == 4
    assert "pole-1" in cap.err              # the table goes to stderr then


def test_uncleanable_panel_in_table(tmp_path, capsys):
    text = (EXAMPLES / "rooftop-3.yaml").read_text().replace(
        "    tilt_deg: 15\n", "    tilt_deg: 75\n").replace(
        "max_brush_tilt_deg: 25", "max_brush_tilt_deg: 15")
    p = tmp_path / "m.yaml"
    p.write_text(text)
    out = tmp_path / "p.json"
    assert main(["plan", str(p), "--json", str(out)]) == 0
    assert "not cleanable" in capsys.readouterr().out
    d = {x["id"]: x for x in json.loads(out.read_text())["panels"]}
    assert d["R3"]["feasible"] is False and "75.0° slope" in d["R3"]["reason"]
    assert d["R1"]["feasible"] is True


def test_bad_mission_exits_2_with_every_error(tmp_path):
    text = (EXAMPLES / "rooftop-3.yaml").read_text().replace("tilt_deg: 20", "tilt_deg: 88", 1)
    text = text.replace("width_m: 0.45", "width_m: -0.45")
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    out = tmp_path / "never.json"
    r = subprocess.run([sys.executable, "-m", "companion", "plan", str(p), "--json", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2
    assert f"{p}:29: panels[0].tilt_deg = 88" in lines[0]
    assert f"{p}:42: panels[2].width_m = -0.45" in lines[1]
    assert not out.exists()


def test_large_mission_plans_with_progress(tmp_path):
    import yaml

    panels = [{"id": f"P{i:03d}", "corner": {"east_m": (i % 25) * 1.1, "north_m": (i // 25) * 3.0,
                                             "up_m": 0.5},
               "azimuth_deg": 180, "tilt_deg": 20 + (i % 3) * 5, "width_m": 0.5,
               "length_m": 0.42} for i in range(250)]
    data = {"name": "big", "altitude_ref": "amsl",
            "origin": {"lat": 24.4, "lon": 54.5, "alt_m": 3.0},
            "cleaning": {"transit_alt_m": 8}, "panels": panels}
    p = tmp_path / "big.yaml"
    p.write_text(yaml.safe_dump(data))
    out = tmp_path / "big.json"
    r = subprocess.run([sys.executable, "-m", "companion", "plan", str(p), "--json", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "250/250 panels planned" in r.stdout and "more panels not shown" in r.stdout
    d = json.loads(out.read_text())
    assert len(d["panels"]) == 250 and len(d["route"]) == 250


def test_plan_figure_details_every_panel_with_a_stroke_legend():
    """plan.png has one detail per cleanable panel (not only the first), their strokes drawn
    as arrows, and a legend that says what the arrow colours mean."""
    import matplotlib.pyplot as plt

    from companion.cli.plan import plan_figure
    from mission.loader import load_mission
    from mission.planner import plan_mission

    mission = load_mission(EXAMPLES / "rooftop-3.yaml")
    plan = plan_mission(mission)
    fig = plan_figure(mission, plan)
    try:
        details = [a for a in fig.axes if (a.get_gid() or "").startswith("panel:")]
        assert [a.get_gid() for a in details] == ["panel:R1", "panel:R2", "panel:R3"]
        for a, pp in zip(details, plan.panels):
            arrows = [t for t in a.texts if getattr(t, "arrow_patch", None) is not None]
            assert len(arrows) == pp.n_strokes
            assert pp.id in a.get_title()
        labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
        assert any(lab.startswith("up stroke") for lab in labels)
        assert "down stroke" in labels and "brush footprint W_b" in labels
    finally:
        plt.close(fig)


def test_json_plan_is_streamed_whole_or_not_at_all(tmp_path, monkeypatch, capsys):
    """Without --plot/--qgc the plan is streamed to its file (the same text as the whole
    plan's); a failure on the way leaves neither the file nor its partial copy."""
    from mission.loader import load_mission
    from mission.plan_io import PlanWriter
    from mission.planner import plan_mission

    out = tmp_path / "p.json"
    assert main(["plan", str(EXAMPLES / "rooftop-3.yaml"), "--json", str(out)]) == 0
    assert out.read_text() == plan_mission(load_mission(EXAMPLES / "rooftop-3.yaml")).to_json()
    assert "3/3 panels planned" in capsys.readouterr().out
    out.unlink()

    def broken(self, *a, **kw):
        raise ValueError("disk full, say")

    monkeypatch.setattr(PlanWriter, "close", broken)
    with pytest.raises(ValueError, match="disk full"):
        main(["plan", str(EXAMPLES / "rooftop-3.yaml"), "--json", str(out)])
    assert list(tmp_path.iterdir()) == []
