"""The suite's own machinery (issue 12): the longest-first order of tests/conftest.py, the
durations bench/suite.py reads from pytest's JUnit XML, bench/resume.py's --quick mission,
bench/demo.py's refusal of a flight that fails and bench/plan_start.py's cache modes."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_longest_first_keeps_groups_together_and_short_tests_in_place(tmp_path, monkeypatch):
    conftest = _load(ROOT / "tests" / "conftest.py", "suite_conftest")
    durations = {"a.py::short1": 1.0, "b.py::long": 100.0, "c.py::g1": 40.0, "c.py::g2": 30.0,
                 "d.py::mid": 60.0}
    f = tmp_path / "durations.json"
    f.write_text(json.dumps(durations))
    monkeypatch.setattr(conftest, "_DURATIONS", f)
    ids = ["a.py::short1", "a.py::unknown", "b.py::long", "c.py::g1", "c.py::x", "c.py::g2",
           "d.py::mid", "e.py::unknown", "f.py::new_slow"]

    def item(nodeid: str) -> SimpleNamespace:
        slow = nodeid == "f.py::new_slow"
        return SimpleNamespace(nodeid=nodeid, get_closest_marker=lambda name: (
            pytest.mark.slow if slow and name == "slow" else None))

    items = [item(i) for i in ids]
    groups = {"c.py::g1": "c:flown", "c.py::g2": "c:flown"}
    conftest._longest_first(items, groups)
    # the group's 70 s sit between the 100 s test and the 60 s ones, its tests together and
    # in their order; a slow test not in the file counts as 60 s (after the 60 s one listed:
    # ties keep the collection's order); everything short keeps the collection's order
    assert [it.nodeid for it in items] == [
        "b.py::long", "c.py::g1", "c.py::g2", "d.py::mid", "f.py::new_slow",
        "a.py::short1", "a.py::unknown", "c.py::x", "e.py::unknown"]
    # no durations file: the slow tests first, the rest in the collection's order but for a
    # group's tests, which stay together
    monkeypatch.setattr(conftest, "_DURATIONS", tmp_path / "missing.json")
    items = [item(i) for i in ids]
    conftest._longest_first(items, groups)
    assert [it.nodeid for it in items] == [
        "f.py::new_slow", "a.py::short1", "a.py::unknown", "b.py::long", "c.py::g1", "c.py::g2",
        "c.py::x", "d.py::mid", "e.py::unknown"]


def test_junit_durations_name_tests_by_node_id(tmp_path):
    suite = _load(ROOT / "bench" / "suite.py", "suite_bench")
    xml = tmp_path / "j.xml"
    xml.write_text(
        '<testsuites><testsuite name="pytest">'
        '<testcase classname="tests.cli.test_fly_sim" name="test_rooftop_x" time="301.5"/>'
        '<testcase classname="tests.cli.test_examples" name="test_e[latlon.yaml-extra0-1]"'
        ' time="99.0"/>'
        '<testcase classname="tests.companion.test_link.TestThing" name="test_y" time="0.25"/>'
        '</testsuite></testsuites>')
    d = suite.junit_durations(xml)
    assert d == {"tests/cli/test_fly_sim.py::test_rooftop_x": 301.5,
                 "tests/cli/test_examples.py::test_e[latlon.yaml-extra0-1]": 99.0,
                 "tests/companion/test_link.py::TestThing::test_y": 0.25}


def test_resume_bench_quick_mission_is_two_strokes_a_panel(tmp_path):
    from collections import Counter

    from companion.journal import iter_plan_strokes
    from mission.loader import load_mission
    from mission.planner import plan_mission

    def strokes(mission: Path) -> dict[str, int]:
        plan = plan_mission(load_mission(mission))
        return dict(Counter(k.panel_id for k, *_ in iter_plan_strokes(plan)))

    bench = _load(ROOT / "bench" / "resume.py", "resume_bench_quick")
    assert strokes(bench.write_mission(tmp_path / "q", 2, narrow=True)) == {"T1": 2, "T2": 2}
    assert strokes(bench.write_mission(tmp_path / "f", 1))["T1"] > 2
    # and the test flights' low RTL, which only --quick flies
    from helpers.flights import low_rtl_args

    m = tmp_path / "m.yaml"
    assert bench.command(m, quick=True) == [*bench.command(m)[:-2], *low_rtl_args(),
                                            *bench.command(m)[-2:]]


def test_demo_bench_says_why_a_flight_failed(tmp_path):
    demo = _load(ROOT / "bench" / "demo.py", "demo_bench")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\npanels: []\n")
    with pytest.raises(SystemExit) as e:
        demo.measure(bad)
    assert "the flight failed (exit 2)" in str(e.value) and "bad.yaml" in str(e.value)


def test_plan_start_bench_uses_the_cache_mode_it_names(tmp_path, monkeypatch):
    """bench/plan_start.py's three modes: off = PANELSWEEP_CACHE_DIR empty, cold = the cache
    emptied first, warm = as left; a plan that fails ends the bench with its reason."""
    bench = _load(ROOT / "bench" / "plan_start.py", "plan_start_bench")
    seen: list[tuple[str, list[str]]] = []

    def run(cmd, **kw):
        seen.append((kw["env"]["PANELSWEEP_CACHE_DIR"],
                     sorted(p.name for p in (tmp_path / "workspace-field").glob("*"))))
        return SimpleNamespace(returncode=0, stderr="")

    (tmp_path / "workspace-field").mkdir()
    (tmp_path / "workspace-field" / "k.npz").write_bytes(b"x")
    monkeypatch.setattr(bench.subprocess, "run", run)
    for mode in ("warm", "off", "cold"):
        bench.measure(tmp_path / "m.yaml", mode, tmp_path)
    assert seen == [(str(tmp_path), ["k.npz"]), ("", ["k.npz"]), (str(tmp_path), [])]
    monkeypatch.undo()
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\npanels: []\n")
    with pytest.raises(SystemExit, match=r"plan_start: plan .*bad\.yaml exited 2"):
        bench.measure(bad, "off", tmp_path)


def test_tiny_panels_have_the_strokes_the_flight_tests_count_on(tmp_path):
    """helpers.flights.STROKES_BY_WIDTH, which the shortened flight tests rely on (a stroke
    before and after a reaction), is what the planner makes of the tiny mission's panels."""
    from collections import Counter

    from companion.journal import iter_plan_strokes
    from helpers.flights import STROKES_BY_WIDTH, tiny_mission
    from mission.loader import load_mission
    from mission.planner import plan_mission

    widths = sorted(STROKES_BY_WIDTH)
    plan = plan_mission(load_mission(tiny_mission(tmp_path, len(widths), widths=widths)))
    got = Counter(k.panel_id for k, *_ in iter_plan_strokes(plan))
    assert {w: got[f"T{i + 1}"] for i, w in enumerate(widths)} == STROKES_BY_WIDTH
    with pytest.raises(ValueError, match="2 panels but 1 widths"):
        tiny_mission(tmp_path, 2, widths=(0.10,))
