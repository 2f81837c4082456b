"""Mission file validation: every problem at once, each with file, line, field, value, reason."""

import math
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from mission.errors import MissionError
from mission.loader import load_mission, mission_from_dict

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

GOOD = """\
name: t
origin: {lat: 24.45, lon: 54.37, alt_m: 0.0}
cleaning:
  transit_alt_m: 8
panels:
  - id: A
    corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
"""


def _write(tmp_path, text, name="m.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _problems(tmp_path, text):
    p = _write(tmp_path, text)
    with pytest.raises(MissionError) as ei:
        load_mission(p)
    return p, ei.value.problems


def _one(problems, field):
    hits = [q for q in problems if q.field == field]
    assert len(hits) == 1, (field, [str(q) for q in problems])
    return hits[0]


def test_good_file_loads_in_si(tmp_path):
    m = load_mission(_write(tmp_path, GOOD))
    assert m.name == "t" and m.origin == (24.45, 54.37, 0.0)
    p = m.panels[0]
    assert p.id == "A"
    np.testing.assert_allclose(p.corner_ned_m, [2.0, 1.0, -0.3])
    assert p.tilt_rad == pytest.approx(math.radians(20))
    assert p.azimuth_rad == pytest.approx(math.pi)
    assert p.psi_S_rad == pytest.approx(0.0)          # south-facing: X_S points east
    assert m.cleaning.stroke_speed_m_s is None and m.cleaning.hover_offset_y_m is None
    assert m.cleaning.brush_width_m == m.airframe.brush.width_m
    assert m.cleaning.cog_bounds_m == (m.airframe.cog.eps_lower_m, m.airframe.cog.eps_upper_m)
    assert p.line == 6


@pytest.mark.parametrize("old,new,field,value,line,reason", [
    ("tilt_deg: 20", "tilt_deg: 80", "panels[0].tilt_deg", 80, 9, "less than or equal to 75"),
    ("width_m: 0.65", "width_m: -0.65", "panels[0].width_m", -0.65, 10, "greater than 0"),
    ("length_m: 0.42", "length_m: 0", "panels[0].length_m", 0, 11, "greater than 0"),
    ("azimuth_deg: 180", "azimuth_deg: north", "panels[0].azimuth_deg", "north", 8,
     "valid number"),
    ("width_m: 0.65", "width_m: 0.05", "panels[0].width_m", 0.05, 10,
     "narrower than the brush"),
    ("length_m: 0.42", "length_m: 0.12", "panels[0].length_m", 0.12, 11,
     "not longer than the brush"),
    ("east_m: 1.0", "east_m: 9000.0", "panels[0].corner",
     {"east_m": 9000.0, "north_m": 2.0, "up_m": 0.3}, 7, "km from the origin"),
    ("    corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}", "    corner: {east_m: 1.0, lat: 3}",
     "panels[0].corner", {"east_m": 1.0, "lat": 3}, 7, "not both"),
    ("    tilt_deg: 20\n", "    tilt_deg: 20\n    colour: red\n", "panels[0].colour", "red", 10,
     "unknown key"),
    ("    width_m: 0.65\n", "", "panels[0].width_m", None, 6, "missing field"),
    ("  transit_alt_m: 8", "  transit_alt_m: 1.5", "cleaning.transit_alt_m", 1.5, 4,
     "must clear the top of panel 'A'"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  passes: 0", "cleaning.passes", 0, 5,
     "greater than or equal to 1"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  stroke_speed_m_s: fast",
     "cleaning.stroke_speed_m_s", "fast", 5, "'max'"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  hover_offset_y_m: autp",
     "cleaning.hover_offset_y_m", "autp", 5, "'auto'"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  cog_bounds_mm: [5, 20]",
     "cleaning.cog_bounds_mm", [5, 20], 5, "lower < 0 < upper"),
    ("origin: {lat: 24.45,", "origin: {lat: 124.45,", "origin.lat", 124.45, 2,
     "less than or equal to 90"),
    ("name: t\n", "", "name", None, 1, "missing field"),
    ("name: t\n", "name: t\nairframe: nope\n", "airframe", "nope", 2, "no such file"),
    ("tilt_deg: 20", "tilt_deg: -5", "panels[0].tilt_deg", -5, 9, "greater than or equal to 0"),
    ("azimuth_deg: 180", "azimuth_deg: 360", "panels[0].azimuth_deg", 360, 8, "less than 360"),
    ("length_m: 0.42", "length_m: .inf", "panels[0].length_m", math.inf, 11, "finite number"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  hover_offset_z_m: .nan",
     "cleaning.hover_offset_z_m", "nan", 5, "finite number"),
    ("alt_m: 0.0}", "alt_m: .nan}", "origin.alt_m", "nan", 2, "finite number"),
    ("east_m: 1.0,", "east_m: .nan,", "panels[0].corner.east_m", "nan", 7, "finite number"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  brush_width_m: 0.9", "panels[0].width_m",
     0.65, 11, "narrower than the brush (W_b = 0.9 m)"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: 0.1", "cleaning.min_overlap_m",
     0.1, 5, "less than the brush width W_b = 0.1 m"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: 0.06\n  brush_width_m: 0.05",
     "cleaning.min_overlap_m", 0.06, 5, "less than the brush width W_b = 0.05 m"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: -0.01",
     "cleaning.min_overlap_m", -0.01, 5, "greater than or equal to 0"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: lots",
     "cleaning.min_overlap_m", "lots", 5, "'auto'"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: .inf",
     "cleaning.min_overlap_m", math.inf, 5, "finite number"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  end_overrun_m: 0.08",
     "cleaning.end_overrun_m", 0.08, 5, "less than half the brush length d_n/2"),
    ("  transit_alt_m: 8", "  transit_alt_m: 8\n  end_overrun_m: -0.01",
     "cleaning.end_overrun_m", -0.01, 5, "greater than or equal to 0"),
    # pose_uncertainty (issue 17): for the mission, or per panel
    ("panels:", "pose_uncertainty: {position_m: 1.5, tilt_deg: 3, azimuth_deg: 5}\npanels:",
     "pose_uncertainty.position_m", 1.5, 5, "less than or equal to 1"),
    ("panels:", "pose_uncertainty: {position_m: 0.3, tilt_deg: -1, azimuth_deg: 5}\npanels:",
     "pose_uncertainty.tilt_deg", -1, 5, "greater than or equal to 0"),
    ("panels:", "pose_uncertainty: {position_m: 0.3, tilt_deg: 3}\npanels:",
     "pose_uncertainty.azimuth_deg", None, 5, "missing field"),
    ("panels:", "pose_uncertainty: {position_m: 0.3, tilt_deg: 3, azimuth_deg: 5, yaw: 1}\n"
     "panels:", "pose_uncertainty.yaw", 1, 5, "unknown key"),
    ("panels:", "pose_uncertainty: 0.3\npanels:", "pose_uncertainty", 0.3, 5,
     "valid dictionary"),
    ("    length_m: 0.42\n", "    length_m: 0.42\n    pose_uncertainty:\n      position_m: 0.3"
     "\n      tilt_deg: 3\n      azimuth_deg: 25\n", "panels[0].pose_uncertainty.azimuth_deg",
     25, 15, "less than or equal to 20"),
    ("    length_m: 0.42\n", "    length_m: 0.42\n    pose_uncertainty: {position_m: .nan, "
     "tilt_deg: 3, azimuth_deg: 5}\n", "panels[0].pose_uncertainty.position_m", "nan", 12,
     "finite number"),
])
def test_each_problem_names_file_line_field_value_reason(tmp_path, old, new, field, value, line,
                                                          reason):
    assert old in GOOD
    path, problems = _problems(tmp_path, GOOD.replace(old, new))
    q = _one(problems, field)
    assert q.file == str(path)
    assert q.line == line
    if value == "nan":  # NaN != NaN
        assert math.isnan(q.value)
    else:
        assert q.value == value
    assert reason in q.reason
    text = str(q)
    assert text.startswith(f"{path}:{line}: {field} = ")


def test_pose_uncertainty_mission_wide_and_per_panel_in_si(tmp_path):
    text = GOOD.replace("panels:", "pose_uncertainty: {position_m: 0.3, tilt_deg: 3, "
                        "azimuth_deg: 5}\npanels:") + """\
  - id: B
    corner: {east_m: 3.0, north_m: 2.0, up_m: 0.3}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
    pose_uncertainty: {position_m: 0, tilt_deg: 0, azimuth_deg: 0}
"""
    a, b = load_mission(_write(tmp_path, text)).panels
    assert a.pose_uncertainty.position_m == 0.3
    assert a.pose_uncertainty.tilt_rad == pytest.approx(math.radians(3))
    assert a.pose_uncertainty.azimuth_rad == pytest.approx(math.radians(5))
    assert not a.pose_uncertainty.exact
    assert b.pose_uncertainty.exact          # the panel's own wins over the mission's
    assert a != b.__class__(**{**a.__dict__, "pose_uncertainty": None})
    assert load_mission(_write(tmp_path, GOOD, "g.yaml")).panels[0].pose_uncertainty is None


def test_every_mistake_reported_at_once(tmp_path):
    bad = GOOD.replace("tilt_deg: 20", "tilt_deg: 90").replace("width_m: 0.65", "width_m: -1") \
        + """\
  - id: A
    corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.05
    length_m: 0.42
    extra: 1
"""
    _, problems = _problems(tmp_path, bad + "colour: blue\n")
    fields = {q.field for q in problems}
    assert {"panels[0].tilt_deg", "panels[0].width_m", "panels[1].id", "panels[1].width_m",
            "panels[1].extra", "colour"} <= fields
    dup = _one(problems, "panels[1].id")
    assert dup.line == 12 and "duplicate id (first used at line 6)" in dup.reason
    assert [q.line for q in problems] == sorted(q.line for q in problems)


def test_duplicate_yaml_key_and_syntax(tmp_path):
    _path, problems = _problems(tmp_path, GOOD.replace("    tilt_deg: 20\n",
                                                      "    tilt_deg: 20\n    tilt_deg: 30\n"))
    q = _one(problems, "panels[0].tilt_deg")
    assert q.line == 10 and "duplicate key" in q.reason
    _, problems = _problems(tmp_path, "name: x\norigin: {lat: 1\n")
    assert problems[0].field == "(syntax)" and problems[0].line == 3
    assert "not valid YAML" in problems[0].reason
    _, problems = _problems(tmp_path, "- just\n- a list\n")
    assert "mapping" in problems[0].reason


def test_missing_file():
    with pytest.raises(MissionError, match="cannot read"):
        load_mission("/nonexistent/mission.yaml")


def test_geodetic_corner_matches_pymap3d(tmp_path):
    text = GOOD.replace("corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}",
                        "corner: {lat: 24.4502, lon: 54.3703, alt_m: 0.5}")
    m = load_mission(_write(tmp_path, text))
    ref = pymap3d.geodetic2ned(24.4502, 54.3703, 0.5, 24.45, 54.37, 0.0)
    np.testing.assert_allclose(m.panels[0].corner_ned_m, ref, atol=1e-9)
    # and against the meridian arc, independent of pymap3d: ~22 m north, ~30 m east
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    phi = math.radians(24.4501)
    M = a * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5
    N = a / math.sqrt(1 - e2 * math.sin(phi) ** 2)
    assert m.panels[0].corner_ned_m[0] == pytest.approx(M * math.radians(0.0002), abs=0.01)
    assert m.panels[0].corner_ned_m[1] == pytest.approx(
        N * math.cos(phi) * math.radians(0.0003), abs=0.01)


@pytest.mark.parametrize("name", ["rooftop-3", "row-12", "latlon"])
def test_examples_load(name):
    m = load_mission(EXAMPLES / f"{name}.yaml")
    assert m.panels and m.airframe.name == "f550"


def test_latlon_example_is_given_in_latlon():
    text = (EXAMPLES / "latlon.yaml").read_text()
    assert "east_m" not in text.split("panels:")[1]
    m = load_mission(EXAMPLES / "latlon.yaml")
    ref = pymap3d.geodetic2ned(24.45010000, 54.37005000, 10.5, *m.origin)
    np.testing.assert_allclose(m.panels[0].corner_ned_m, ref, atol=1e-9)


def test_mission_from_dict_without_lines():
    import yaml

    data = yaml.safe_load(GOOD)
    data["panels"][0]["tilt_deg"] = 76
    with pytest.raises(MissionError) as ei:
        mission_from_dict(data, source="api")
    assert ei.value.problems[0].line is None and ei.value.problems[0].file == "api"


def test_min_overlap_default_is_twice_the_stated_hover_accuracy_and_0_is_the_paper(tmp_path):
    from mission.loader import HOVER_ACCURACY_M, load_mission

    p = tmp_path / "m.yaml"
    p.write_text(GOOD)
    assert load_mission(p).cleaning.min_overlap_m == pytest.approx(2 * HOVER_ACCURACY_M)
    p.write_text(GOOD.replace("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: 0"))
    assert load_mission(p).cleaning.min_overlap_m == 0.0
    p.write_text(GOOD.replace("  transit_alt_m: 8", "  transit_alt_m: 8\n  min_overlap_m: 0.025"))
    assert load_mission(p).cleaning.min_overlap_m == pytest.approx(0.025)


def test_end_overrun_default_is_twice_the_stated_along_track_accuracy_and_0_is_the_paper(
        tmp_path):
    from mission.loader import ALONG_TRACK_ACCURACY_M, load_mission

    p = tmp_path / "m.yaml"
    p.write_text(GOOD)
    assert load_mission(p).cleaning.end_overrun_m == pytest.approx(2 * ALONG_TRACK_ACCURACY_M)
    p.write_text(GOOD.replace("  transit_alt_m: 8", "  transit_alt_m: 8\n  end_overrun_m: 0"))
    assert load_mission(p).cleaning.end_overrun_m == 0.0



def test_select_panels_keeps_the_named_ones_in_mission_order_and_names_unknown_ids():
    from mission.errors import MissionError
    from mission.loader import load_mission, select_panels

    m = load_mission(Path(__file__).resolve().parents[2] / "examples" / "row-12.yaml")
    sub = select_panels(m, ["P05", "P01"])
    assert [p.id for p in sub.panels] == ["P01", "P05"]
    assert sub.origin == m.origin and sub.cleaning == m.cleaning
    assert select_panels(m, []) is m
    with pytest.raises(MissionError) as ei:
        select_panels(m, ["P01", "P99", "Q"])
    probs = ei.value.problems
    assert [p.value for p in probs] == ["P99", "Q"]
    assert all(p.file == m.source and p.field == "panels" and "no panel with this id" in p.reason
               for p in probs)
