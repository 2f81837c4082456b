"""Hostile mission and airframe files (issue 13): the promise for every one of them.

The promise: one line per problem on stderr naming the file, the field, the value and the
reason, exit code 2, nothing written, no traceback, and bounded memory and time. The corpus
is built from the kinds of failure the issue lists: names that are paths, too long, NUL or
rich markup (a label only: harmless, see test_hostile_names.py-like cases below); alias bombs,
huge panel counts, huge sizes, 5000-digit integers, 50,000 nested brackets; absurd finite
values; non-finite, out-of-range and inconsistent airframes; ``airframe:`` naming any file.

The cases that exhaust memory or time on an unbounded loader run in a subprocess with an
address-space limit (RLIMIT_AS) and a timeout, so that a regression fails instead of taking
the machine down.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.cli import main
from mission.airframe import preset_path
from mission.errors import AirframeError, MissionError
from mission.loader import MAX_PANELS, load_mission, mission_from_dict

ROOT = Path(__file__).resolve().parents[2]

GOOD = """\
name: t
altitude_ref: amsl
origin: {lat: 24.45, lon: 54.37, alt_m: 12.0}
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


def _sub(old: str, new: str) -> str:
    assert old in GOOD, old
    return GOOD.replace(old, new, 1)


def _cleaning(line: str) -> str:
    return _sub("  transit_alt_m: 8\n", f"  transit_alt_m: 8\n  {line}\n")


BOMB = ("name: t\na: &a [x, x, x, x, x, x, x, x, x, x]\n"
        + "".join(f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n"
                  for p, c in zip("abcdefgh", "bcdefghi"))
        + "origin: *i\npanels: *i\n")

PANEL_ALIAS = ("name: t\naltitude_ref: amsl\norigin: {lat: 24.45, lon: 54.37, alt_m: 12.0}\n"
               "p: &p {id: A, corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}, azimuth_deg: 180, "
               "tilt_deg: 20, width_m: 0.65, length_m: 0.42}\npanels: [" + ", ".join(
                   ["*p"] * 100_000) + "]\n")

# (case id, file text, a field the error must name). Each is refused by load_mission.
MISSION_CASES: list[tuple[str, str | bytes, str]] = [
    # memory and time exhaustion
    ("alias-bomb", BOMB, "(file)"),
    ("recursive-alias", "name: t\norigin: &o [*o]\npanels: []\n", "(file)"),
    ("nested-brackets-50000", "name: t\norigin: " + "[" * 50_000 + "]" * 50_000 + "\n",
     "(file)"),
    ("nested-braces-50000", "name: t\norigin: " + "{a: " * 50_000 + "1" + "}" * 50_000 + "\n",
     "(file)"),
    ("deep-block-nesting", "name: t\norigin:\n" + "".join(
        "  " * (i + 1) + f"k{i}:\n" for i in range(60)) + "  " * 61 + "v: 1\n", "(file)"),
    ("panels-100000-by-alias", PANEL_ALIAS, "(file)"),
    ("int-5000-digits-passes", _cleaning("passes: " + "9" * 5000), "(file)"),
    ("int-5000-digits-width", _sub("width_m: 0.65", "width_m: " + "1" * 5000), "(file)"),
    ("float-5000-digits-width", _sub("width_m: 0.65", "width_m: " + "1" * 5000 + ".0"),
     "panels[0].width_m"),
    ("sexagesimal-int", _cleaning("passes: " + ":".join(["59"] * 400)), "(file)"),
    ("file-over-2MiB", GOOD + "#" + "x" * (2 * 1024 * 1024) + "\n", "(file)"),
    ("nul-byte", GOOD.encode() + b"\x00\n", "(file)"),
    ("not-utf8", GOOD.encode() + b"# \xff\xfe\n", "(file)"),
    ("date-out-of-range", _sub("name: t", "name: 2026-13-45"), "(syntax)"),
    ("python-object-tag", _sub("name: t", "name: !!python/object/apply:os.system [ls]"),
     "(syntax)"),
    ("top-level-list", "- 1\n- 2\n", "(file)"),
    ("empty-file", "", "(file)"),
    ("panels-a-string", _sub("panels:\n", "panels: x\nq:\n"), "panels"),
    # absurd finite values, non-finite values
    ("origin-alt-1e300", _sub("alt_m: 12.0", "alt_m: 1.0e300"), "origin.alt_m"),
    ("origin-alt-nan", _sub("alt_m: 12.0", "alt_m: .nan"), "origin.alt_m"),
    ("origin-alt-inf", _sub("alt_m: 12.0", "alt_m: .inf"), "origin.alt_m"),
    ("origin-alt-below-dead-sea", _sub("alt_m: 12.0", "alt_m: -1000"), "origin.alt_m"),
    ("origin-lat-91", _sub("lat: 24.45", "lat: 91"), "origin.lat"),
    ("corner-up-1e9", _sub("up_m: 0.3", "up_m: 1.0e9"), "panels[0].corner.up_m"),
    ("corner-up-150", _sub("up_m: 0.3", "up_m: 150"), "panels[0].corner.up_m"),
    ("corner-east-1e308", _sub("east_m: 1.0", "east_m: 1.0e308"), "panels[0].corner.east_m"),
    ("corner-geodetic-alt-1e300",
     _sub("{east_m: 1.0, north_m: 2.0, up_m: 0.3}", "{lat: 24.45, lon: 54.37, alt_m: 1.0e300}"),
     "panels[0].corner.alt_m"),
    ("corner-geodetic-500m-above-origin",
     _sub("{east_m: 1.0, north_m: 2.0, up_m: 0.3}", "{lat: 24.45, lon: 54.37, alt_m: 512}"),
     "panels[0].corner"),
    ("width-1e9", _sub("width_m: 0.65", "width_m: 1.0e9"), "panels[0].width_m"),
    ("width-10000", _sub("width_m: 0.65", "width_m: 10000"), "panels[0].width_m"),
    ("length-1e9", _sub("length_m: 0.42", "length_m: 1.0e9"), "panels[0].length_m"),
    ("length-10000", _sub("length_m: 0.42", "length_m: 10000"), "panels[0].length_m"),
    ("tilt-1e300", _sub("tilt_deg: 20", "tilt_deg: 1.0e300"), "panels[0].tilt_deg"),
    ("azimuth-minus-1e300", _sub("azimuth_deg: 180", "azimuth_deg: -1.0e300"),
     "panels[0].azimuth_deg"),
    ("cog-bounds-1e308", _cleaning("cog_bounds_mm: [-1.0e308, 1.0e308]"),
     "cleaning.cog_bounds_mm"),
    ("cog-bounds-wider-than-airframe", _cleaning("cog_bounds_mm: [-30, 30]"),
     "cleaning.cog_bounds_mm"),
    ("cog-bounds-not-around-zero", _cleaning("cog_bounds_mm: [5, 10]"),
     "cleaning.cog_bounds_mm"),
    ("hover-offset-y-1e9", _cleaning("hover_offset_y_m: 1.0e9"), "cleaning.hover_offset_y_m"),
    ("hover-offset-z-minus-1e9", _cleaning("hover_offset_z_m: -1.0e9"),
     "cleaning.hover_offset_z_m"),
    ("transit-alt-1e6", _cleaning("transit_alt_m: 1.0e6").replace("  transit_alt_m: 8\n", "", 1),
     "cleaning.transit_alt_m"),
    ("stroke-speed-1e-12", _cleaning("stroke_speed_m_s: 1.0e-12"), "cleaning.stroke_speed_m_s"),
    ("stroke-speed-1e9", _cleaning("stroke_speed_m_s: 1.0e9"), "cleaning.stroke_speed_m_s"),
    ("lateral-speed-1e-9", _cleaning("lateral_speed_m_s: 1.0e-9"), "cleaning.lateral_speed_m_s"),
    ("transit-speed-1e-9", _cleaning("transit_speed_m_s: 1.0e-9"), "cleaning.transit_speed_m_s"),
    ("transit-speed-1e6", _cleaning("transit_speed_m_s: 1.0e6"), "cleaning.transit_speed_m_s"),
    ("passes-1e6", _cleaning("passes: 1000000"), "cleaning.passes"),
    ("overlap-near-brush-width", _cleaning("min_overlap_m: 0.0999"), "panels[0].width_m"),
    ("brush-width-1e9", _cleaning("brush_width_m: 1.0e9"), "cleaning.brush_width_m"),
    ("rotor-radius-1e9", _cleaning("rotor_radius_m: 1.0e9"), "cleaning.rotor_radius_m"),
    ("slider-speed-fraction-1e-12", _cleaning("slider_speed_fraction: 1.0e-12"),
     "cleaning.slider_speed_fraction"),
    ("end-overrun-1e9", _cleaning("end_overrun_m: 1.0e9"), "cleaning.end_overrun_m"),
    ("max-brush-tilt-1e300", _cleaning("max_brush_tilt_deg: 1.0e300"),
     "cleaning.max_brush_tilt_deg"),
    ("slider-lag-1e300", _cleaning("slider_lag_s: 1.0e300"), "cleaning.slider_lag_s"),
    ("min-margin-minus-1e300", _cleaning("min_margin_mm: -1.0e300"), "cleaning.min_margin_mm"),
    # pose_uncertainty (issue 17)
    ("pose-uncertainty-position-1e300",
     _sub("panels:", "pose_uncertainty: {position_m: 1.0e300, tilt_deg: 3, azimuth_deg: 5}\n"
          "panels:"), "pose_uncertainty.position_m"),
    ("pose-uncertainty-tilt-inf",
     _sub("panels:", "pose_uncertainty: {position_m: 0.3, tilt_deg: .inf, azimuth_deg: 5}\n"
          "panels:"), "pose_uncertainty.tilt_deg"),
    ("pose-uncertainty-azimuth-negative",
     _sub("panels:", "pose_uncertainty: {position_m: 0.3, tilt_deg: 3, azimuth_deg: -5}\n"
          "panels:"), "pose_uncertainty.azimuth_deg"),
    ("pose-uncertainty-a-list",
     _sub("panels:", "pose_uncertainty: [0.3, 3, 5]\npanels:"), "pose_uncertainty"),
    ("panel-pose-uncertainty-5000-digits",
     _sub("    length_m: 0.42\n", "    length_m: 0.42\n    pose_uncertainty: {position_m: "
          + "1" * 5000 + ".0, tilt_deg: 3, azimuth_deg: 5}\n"),
     "panels[0].pose_uncertainty.position_m"),
    ("panel-pose-uncertainty-missing-tilt",
     _sub("    length_m: 0.42\n", "    length_m: 0.42\n    pose_uncertainty: {position_m: 0.3,"
          " azimuth_deg: 5}\n"), "panels[0].pose_uncertainty.tilt_deg"),
    ("panel-id-10000-chars", _sub("id: A", "id: " + "A" * 10_000), "panels[0].id"),
    ("panel-id-a-list", _sub("id: A", "id: [1, 2]"), "panels[0].id"),
    ("name-a-mapping", _sub("name: t", "name: {a: 1}"), "name"),
    ("name-empty", _sub("name: t", "name: ''"), "name"),
    # airframe: naming any file of the machine
    ("airframe-etc-passwd", _sub("name: t", "name: t\nairframe: /etc/passwd"), "airframe"),
    ("airframe-dotdot-passwd", _sub("name: t", "name: t\nairframe: ../../../../../etc/passwd"),
     "airframe"),
    ("airframe-absolute-toml-outside", _sub("name: t", "name: t\nairframe: /tmp/x/evil.toml"),
     "airframe"),
    ("airframe-dev-zero", _sub("name: t", "name: t\nairframe: /dev/zero"), "airframe"),
    ("airframe-nul", _sub("name: t", 'name: t\nairframe: "f550\\0"'), "airframe"),
    ("airframe-a-list", _sub("name: t", "name: t\nairframe: [f550]"), "airframe"),
]

SUBPROCESS_CASES = {"alias-bomb", "panels-100000-by-alias", "width-1e9", "width-10000",
                    "length-1e9", "length-10000", "overlap-near-brush-width"}
"""Cases that make an unbounded loader or planner exhaust memory or time."""


def _write(d: Path, text: str | bytes, name: str = "m.yaml") -> Path:
    p = d / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def _promise(capsys, d: Path, path: Path, field: str, argv: list[str] | None = None) -> str:
    """Run ``panelsweep plan PATH`` in-process from ``d``: exit 2, every stderr line one
    problem naming the file, ``field`` named, no traceback, nothing written in ``d``."""
    before = sorted(os.listdir(d))
    cwd = os.getcwd()
    os.chdir(d)
    try:
        code = main(argv or ["plan", str(path), "--json", str(d / "out.json")])
    finally:
        os.chdir(cwd)
    out, err = capsys.readouterr()
    assert code == 2, (code, err[-2000:])
    lines = err.strip().splitlines()
    assert lines, "no error line"
    for ln in lines:
        assert ln.startswith("panelsweep: error: "), ln[:300]
        assert str(path) in ln or path.name in ln, ln[:300]
    assert field in err, (field, err[:2000])
    assert "Traceback" not in err and "Traceback" not in out
    assert sorted(os.listdir(d)) == before, "something was written"
    return err


@pytest.mark.parametrize("case,text,field",
                         [c for c in MISSION_CASES if c[0] not in SUBPROCESS_CASES],
                         ids=[c[0] for c in MISSION_CASES if c[0] not in SUBPROCESS_CASES])
def test_hostile_mission_refused_one_line_per_problem_exit_2(tmp_path, capsys, case, text,
                                                              field):
    d = tmp_path / "m"
    d.mkdir()
    path = _write(d, text)
    _promise(capsys, d, path, field)


_RUNNER = """
import contextlib, io, json, os, sys, time
from companion.cli import main
out = {}
for path in sys.argv[1:]:
    err = io.StringIO()
    t0 = time.monotonic()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(["plan", path])
        except BaseException as exc:
            code = repr(exc)
    out[path] = {"code": code, "stderr": err.getvalue(), "wall_s": time.monotonic() - t0}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def exhausting(tmp_path_factory) -> dict[str, dict]:
    """Every exhausting case planned by ``panelsweep plan`` in one child process limited to
    1.5 GB of address space (RLIMIT_AS) and 240 s: each case's exit code, stderr, wall time."""
    import json
    import resource

    root = tmp_path_factory.mktemp("exhausting")
    paths = {}
    for case, text, _field in MISSION_CASES:
        if case in SUBPROCESS_CASES:
            (root / case).mkdir()
            paths[case] = _write(root / case, text)

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1500 * 2**20, 1500 * 2**20))

    try:
        res = subprocess.run([sys.executable, "-c", _RUNNER, *map(str, paths.values())],
                             cwd=root, env={**os.environ, "PYTHONPATH": str(ROOT)},
                             capture_output=True, text=True, timeout=240, preexec_fn=limit)
    except subprocess.TimeoutExpired:
        pytest.fail("the exhausting cases still ran after 240 s")
    assert res.returncode == 0, res.stderr[-2000:]
    by_path = json.loads(res.stdout.strip().splitlines()[-1])
    return {case: {**by_path[str(p)], "path": p} for case, p in paths.items()}


@pytest.mark.parametrize("case,field",
                         [(c[0], c[2]) for c in MISSION_CASES if c[0] in SUBPROCESS_CASES],
                         ids=[c[0] for c in MISSION_CASES if c[0] in SUBPROCESS_CASES])
def test_exhausting_mission_refused_in_bounded_memory_and_time(exhausting, case, field):
    r = exhausting[case]
    path = r["path"]
    assert r["code"] == 2, (r["code"], r["stderr"][-1500:])
    assert "Traceback" not in r["stderr"] and "MemoryError" not in r["stderr"]
    lines = r["stderr"].strip().splitlines()
    assert lines and all(ln.startswith("panelsweep: error: ") and str(path) in ln
                         for ln in lines), r["stderr"][-1500:]
    assert field in r["stderr"]
    assert os.listdir(path.parent) == ["m.yaml"]
    assert r["wall_s"] < 60.0, r["wall_s"]   # seconds, not the minutes an unbounded run takes


def test_alias_expansion_is_counted_not_forbidden(tmp_path):
    """Aliases a person uses (one corner, one cleaning block) still load."""
    text = GOOD.replace("    corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}",
                        "    corner: &c {east_m: 1.0, north_m: 2.0, up_m: 0.3}") + \
        "  - {id: B, corner: *c, azimuth_deg: 180, tilt_deg: 20, width_m: 0.65, length_m: 0.42}\n"
    m = load_mission(_write(tmp_path, text))
    assert [p.id for p in m.panels] == ["A", "B"]
    assert (m.panels[0].corner_ned_m == m.panels[1].corner_ned_m).all()


def test_panel_count_is_bounded_before_any_panel_is_validated():
    panel = {"id": "x", "corner": {"east_m": 0, "north_m": 0, "up_m": 0}, "azimuth_deg": 0,
             "tilt_deg": 0, "width_m": 1, "length_m": 1}
    data = {"name": "t", "origin": {"lat": 0, "lon": 0, "alt_m": 0},
            "panels": [panel] * (MAX_PANELS + 1)}
    t0 = time.process_time()
    with pytest.raises(MissionError) as ei:
        mission_from_dict(data)
    assert time.process_time() - t0 < 5.0   # not 10,001 pydantic validations and duplicates
    (p,) = [q for q in ei.value.problems if q.field == "panels"]
    assert f"at most {MAX_PANELS}" in p.reason


def test_a_directory_and_dev_zero_are_not_mission_files(tmp_path, capsys):
    d = tmp_path / "m"
    d.mkdir()
    (d / "sub").mkdir()
    for path in (d / "sub", Path("/dev/zero")):
        before = sorted(os.listdir(d))
        code = main(["plan", str(path)])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err
        assert err.startswith(f"panelsweep: error: {path}: (file)"), err
        assert sorted(os.listdir(d)) == before


# ---- airframe files ---------------------------------------------------------------------------

F550 = preset_path("f550").read_text(encoding="utf-8")


def _af(key: str, new: str, section: str | None = None) -> str:
    """The f550 preset with ``key = ...`` replaced by ``key = NEW`` (in ``section``)."""
    text = F550
    start = text.index(f"[{section}]") if section else 0
    m = re.compile(rf"^{re.escape(key)} = .*$", re.M).search(text, start)
    assert m, key
    return text[:m.start()] + f"{key} = {new}" + text[m.end():]


AIRFRAME_CASES: list[tuple[str, str | bytes, str]] = [
    ("m_M-inf", _af("m_M_kg", "inf"), "base.m_M_kg"),
    ("m_M-nan", _af("m_M_kg", "nan"), "base.m_M_kg"),
    ("m_M-minus-inf", _af("m_M_kg", "-inf"), "base.m_M_kg"),
    ("hexacopter-mass-1e308", _af("mass_kg", "1e308", "hexacopter"), "hexacopter.mass_kg"),
    ("rotors-1e6", _af("rotors", "1000000"), "hexacopter.rotors"),
    ("rotors-3", _af("rotors", "3"), "hexacopter.rotors"),
    ("thrust-too-low-for-weight", _af("max_thrust_per_rotor_n", "0.1"),
     "max_thrust_per_rotor_n"),
    ("thrust-just-below-1.5", _af("max_thrust_per_rotor_n", "7.0"), "max_thrust_per_rotor_n"),
    ("d_n-10", _af("d_n_m", "10"), "brush.d_n_m"),
    ("L1-1e9", _af("L1_m", "1e9"), "arm.L1_m"),
    ("encoder-counts-1e12", _af("encoder_counts_per_rev", "1000000000000"),
     "slider.encoder_counts_per_rev"),
    ("int-5000-digits", _af("cells", "9" * 5000), "(syntax)"),
    ("nested-arrays-50000", _af("rail_cog_m", "[" * 50_000 + "]" * 50_000), "(syntax)"),
    ("file-over-256KiB", F550 + "#" + "x" * 300_000 + "\n", "(file)"),
    ("nul-byte", F550.encode() + b"\x00", "(file)"),
    ("not-utf8", F550.encode() + b"# \xff\n", "(file)"),
    ("name-rich-markup", _af("name", '"[/x]"'), "name"),
    ("name-a-path", _af("name", '"../../etc"'), "name"),
    ("cog-lower-1e308", _af("eps_lower_m", "-1e308"), "cog.eps_lower_m"),
    ("cog-not-around-zero", _af("eps_lower_m", "0.01"), "cog.eps_lower_m"),
    ("belt-stiffness-inf", _af("belt_stiffness_n_m", "[inf, 60000.0, 60000.0]"),
     "slider.belt_stiffness_n_m"),
    ("servo-speed-1e300", _af("max_speed_deg_s", "1e300"), "servo.max_speed_deg_s"),
    ("cells-1000", _af("cells", "1000"), "battery.cells"),
    ("pulley-inertia-1e300", _af("I_p_kgm2", "1e300"), "slider.I_p_kgm2"),
    ("too-heavy-in-total", _af("mass_kg", "24.0", "hexacopter"), "(file)"),
    ("capacity-1e300", _af("capacity_mah", "1e300"), "battery.capacity_mah"),
    ("stiffness-1e300", _af("contact_stiffness_n_m", "1e300"), "brush.contact_stiffness_n_m"),
]


@pytest.mark.parametrize("case,text,field", AIRFRAME_CASES, ids=[c[0] for c in AIRFRAME_CASES])
def test_hostile_airframe_refused_through_the_mission(tmp_path, capsys, case, text, field):
    d = tmp_path / "m"
    d.mkdir()
    _write(d, text, "af.toml")
    mission = _write(d, GOOD.replace("name: t\n", "name: t\nairframe: af.toml\n"))
    err = _promise(capsys, d, mission, field)
    assert "af.toml" in err


@pytest.mark.parametrize("case,text,field", AIRFRAME_CASES, ids=[c[0] for c in AIRFRAME_CASES])
def test_hostile_airframe_refused_on_the_command_line(tmp_path, capsys, case, text, field):
    d = tmp_path / "a"
    d.mkdir()
    path = _write(d, text, "af.toml")
    _promise(capsys, d, path, field, ["arm", "pose", "90", "90", "--airframe", str(path)])


def test_thrust_to_weight_minimum_is_stated_and_the_presets_meet_it():
    from mission.airframe import MIN_THRUST_TO_WEIGHT, G, load_airframe

    assert MIN_THRUST_TO_WEIGHT == 1.5
    for name in ("f550", "paper-bench"):
        af = load_airframe(name)
        h = af.hexacopter
        assert h.rotors * h.max_thrust_per_rotor_n / (af.total_flight_mass_kg * G) >= 1.5


# ---- airframe: resolves under the mission's directory or the presets ---------------------------

def test_airframe_path_resolves_relative_to_the_mission_file_not_the_cwd(tmp_path, monkeypatch):
    d = tmp_path / "m"
    (d / "frames").mkdir(parents=True)
    (d / "frames" / "mine.toml").write_text(F550.replace('name = "f550"', 'name = "mine"'))
    mission = _write(d, GOOD.replace("name: t\n", "name: t\nairframe: frames/mine.toml\n"))
    monkeypatch.chdir(tmp_path)
    assert load_mission(mission).airframe.name == "mine"


def test_symlink_out_of_the_mission_dir_is_refused_and_the_flag_allows_it(tmp_path, capsys):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "af.toml").write_text(F550.replace('name = "f550"', 'name = "outside"'))
    d = tmp_path / "m"
    d.mkdir()
    (d / "af.toml").symlink_to(outside / "af.toml")
    mission = _write(d, GOOD.replace("name: t\n", "name: t\nairframe: af.toml\n"))
    with pytest.raises(MissionError) as ei:
        load_mission(mission)
    (p,) = ei.value.problems
    assert p.field == "airframe" and "outside the mission file's directory" in p.reason
    assert load_mission(mission, allow_airframe_path=True).airframe.name == "outside"
    assert main(["plan", str(mission), "--allow-airframe-path"]) == 0
    assert "outside" in capsys.readouterr().out


def test_etc_passwd_is_refused_before_it_is_read(tmp_path):
    mission = _write(tmp_path, GOOD.replace("name: t\n", "name: t\nairframe: /etc/passwd\n"))
    with pytest.raises(MissionError) as ei:
        load_mission(mission)
    (p,) = ei.value.problems
    assert p.field == "airframe" and p.value == "/etc/passwd"
    assert "TOML" not in p.reason     # refused for where it is, not for what it holds


def test_presets_directory_is_allowed(tmp_path):
    mission = _write(tmp_path, GOOD.replace(
        "name: t\n", f"name: t\nairframe: {preset_path('paper-bench')}\n"))
    assert load_mission(mission).airframe.name == "paper-bench"


def test_airframe_error_type_is_kept_for_direct_loads(tmp_path):
    from mission.airframe import load_airframe

    p = _write(tmp_path, _af("rotors", "1000000"), "af.toml")
    with pytest.raises(AirframeError):
        load_airframe(p)
