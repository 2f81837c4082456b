"""The compact plan file (format 3): what a loaded plan gives the executor, its size, streaming.

A plan loaded from its JSON must give the executor the same strokes as the plan the planner
made: the set-points (t, q_a, d_c, CoG shift), the hover points and every label bit for bit,
the values loading computes again (hover lat/lon/alt, the brush's y_S) within 1e-12 deg / m.
"""

from __future__ import annotations

import asyncio
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.executor import ExecutorConfig, MissionExecutor
from companion.journal import Journal
from helpers.port_fakes import RecordingArm, TeleportVehicle, tilted_mission
from mission.loader import load_mission
from mission.plan_io import PLAN_FORMAT_VERSION, Plan, PlanWriter
from mission.planner import plan_mission, stream_plan
from sim_bridge.clock import run_lockstep

ROW12 = Path(__file__).resolve().parents[2] / "examples" / "row-12.yaml"
#: what loading computes again may differ from the planner's by rounding only
LLA_TOL_DEG = 1e-12
ALT_TOL_M = 1e-9
Y_TOL_M = 1e-12


@pytest.fixture(scope="module")
def row():
    mission = load_mission(ROW12)
    plan = plan_mission(mission)
    text = plan.to_json()
    return mission, plan, text, Plan.from_json(text)


def assert_same_strokes(fresh: Plan, loaded: Plan) -> None:
    assert [p.id for p in loaded.panels] == [p.id for p in fresh.panels]
    assert loaded.route == fresh.route
    for pa, pb in zip(fresh.panels, loaded.panels, strict=True):
        assert (pb.feasible, pb.n_strokes, len(pb.segments)) == (
            pa.feasible, pa.n_strokes, len(pa.segments))
        assert pb.pose.tilt_rad == pa.pose.tilt_rad
        for sa, sb in zip(pa.segments, pb.segments, strict=True):
            assert np.array_equal(sa.hover_ned_m, sb.hover_ned_m)
            assert sb.hover_offset_m == sa.hover_offset_m and sb.yaw_rad == sa.yaw_rad
            assert sb.hover_lla == pytest.approx(sa.hover_lla, abs=LLA_TOL_DEG)
        for a, b in zip(pa.strokes, pb.strokes, strict=True):
            assert (b.index, b.direction, b.x_S_m, b.duration_s) == (
                a.index, a.direction, a.x_S_m, a.duration_s)
            for f in ("t", "q_a", "d_c", "cog_shift_m", "hover_ned_m"):
                assert np.array_equal(getattr(a, f), getattr(b, f)), (pa.id, a.index, f)
            assert np.abs(b.y_S_m - a.y_S_m).max() <= Y_TOL_M
            assert np.abs(b.brush_panel - a.brush_panel).max() <= Y_TOL_M
            lat, lon, alt = b.hover_lla
            assert (lat, lon) == pytest.approx(a.hover_lla[:2], abs=LLA_TOL_DEG)
            assert alt == pytest.approx(a.hover_lla[2], abs=ALT_TOL_M)


def test_a_loaded_plan_has_the_planners_strokes(row):
    _m, plan, text, back = row
    assert_same_strokes(plan, back)
    assert back == plan and back.to_json() == text
    # the strokes of a panel share one set of arrays per direction, as the planner's do
    pp = back.panels[0]
    ups = [st for st in pp.strokes if st.direction == "up"]
    downs = [st for st in pp.strokes if st.direction == "down"]
    assert ups and downs and all(st.q_a is ups[0].q_a for st in ups)
    assert all(st.t is downs[0].t for st in downs)
    assert np.array_equal(downs[0].q_a, ups[0].q_a[::-1])


def test_row_12_takes_at_most_20_kb_a_panel(row):
    _m, plan, text, _ = row
    per_panel = len(text.encode()) / len(plan.panels)
    # format 2 wrote 963 KB a panel (41 samples x 7 arrays x 90 strokes, one number a line)
    assert per_panel <= 20_000, per_panel
    d = json.loads(text)
    assert d["version"] == PLAN_FORMAT_VERSION == 3
    assert all(len(p["profiles"]) == 1 for p in d["panels"])
    lines = text.splitlines()   # the head, '"panels":[', then one panel a line
    assert [json.loads(x.rstrip(","))["id"] for x in lines[2:2 + len(plan.panels)]] == [
        p.id for p in plan.panels]


def test_streamed_plan_is_the_same_text_and_written_chunk_by_chunk(row):
    mission, plan, text, _ = row
    buf = io.StringIO()
    seen: list[tuple[int, int]] = []

    def progress(done: int, total: int) -> None:
        # called once a chunk is planned, before it is written: the earlier chunks are out
        seen.append((done, buf.getvalue().count("\n")))

    outline = stream_plan(mission, buf, progress, chunk=5, keep=3)
    assert buf.getvalue() == text
    assert [s[0] for s in seen] == [5, 10, 12]
    assert [s[1] for s in seen] == [1, 6, 11]   # the head's line, then one a panel written
    assert outline.route == plan.route and outline.duration_s == plan.duration_s
    assert (outline.n_panels, outline.n_feasible) == (12, sum(p.feasible for p in plan.panels))
    assert [p.id for p in outline.first_panels] == [p.id for p in plan.panels[:3]]
    nowhere = stream_plan(mission, None, chunk=4)
    assert nowhere.route == plan.route and nowhere.waypoints[1].panel_id == plan.route[0]


@pytest.mark.parametrize("version", [1, 2, 4, None])
def test_other_format_versions_are_refused_in_one_line(row, version):
    d = json.loads(row[2])
    d["version"] = version
    with pytest.raises(ValueError) as e:
        Plan.from_dict(d)
    msg = str(e.value)
    assert msg == (f"plan format version {version!r}: this panelsweep reads version 3 (plan "
                   "the mission again)")


def test_writer_refuses_what_the_format_cannot_hold(row):
    _m, plan, _t, _ = row
    pp = plan.panels[0]

    def written(p) -> str:
        buf = io.StringIO()
        PlanWriter(buf, plan.head()).add([p])
        return buf.getvalue()

    st = pp.segments[0].strokes[1]
    orig = (st.y_S_m, st.hover_ned_m, st.hover_lla, st.index)
    try:
        st.y_S_m = st.y_S_m + 1e-6
        with pytest.raises(ValueError, match="brush y_S does not follow"):
            written(pp)
        st.y_S_m = orig[0]
        st.hover_ned_m = st.hover_ned_m + np.array([0.0, 0.0, 1e-6])
        with pytest.raises(ValueError, match=r"hover point .* is not its x_S"):
            written(pp)
        st.hover_ned_m = orig[1]
        st.index = 7
        with pytest.raises(ValueError, match="not consecutive"):
            written(pp)
        st.index = orig[3]
        first = pp.segments[0].strokes[0]
        keep = first.hover_lla
        first.hover_lla = (keep[0] + 1e-7, keep[1], keep[2])
        with pytest.raises(ValueError, match=r"hover_lla .* is not its hover_ned_m"):
            written(pp)
        first.hover_lla = keep
        assert written(pp)   # all put back: written again
    finally:
        st.y_S_m, st.hover_ned_m, st.hover_lla, st.index = orig


def test_a_stroke_of_its_own_motion_gets_its_own_profile(row):
    _m, plan, _t, _ = row
    pp = plan.panels[1]
    seg = pp.segments[0]
    st = seg.strokes[2]
    keep = st
    seg.strokes[2] = replace(st, q_a=st.q_a + 1e-3)
    try:
        d = pp.to_dict()
        assert len(d["profiles"]) == 2
        assert d["segment_plans"][0]["strokes"]["profile"][:4] == [0, 0, 1, 0]
        head = {**plan.head(), "panels": [d], "route": [], "waypoints": [], "duration_s": 0.0}
        back = Plan.from_dict(head).panels[0]
        assert np.array_equal(back.segments[0].strokes[2].q_a, st.q_a + 1e-3)
        assert np.array_equal(back.segments[0].strokes[1].q_a, seg.strokes[1].q_a)
    finally:
        seg.strokes[2] = keep


def _fly(plan: Plan, mission, d: Path):
    vehicle = TeleportVehicle()
    arm = RecordingArm(mission.airframe, vehicle)
    journal = Journal.open(d / "journal.json", plan, mission.name, fresh=True)

    async def run():
        ex = MissionExecutor(plan, vehicle, arm, journal, asyncio.Queue(),
                             ExecutorConfig(takeoff_alt_m=3.0),
                             event=lambda t, kind, **kw: None)
        return await ex.run()

    return run_lockstep(run()), vehicle, arm


def test_the_executor_flies_a_loaded_plan_as_the_fresh_one(tmp_path):
    """The executor against the port fakes, once with the planner's plan, once with the same
    plan through its JSON: the same hover set-points in the same order (NED bit for bit, yaw)
    and the same strokes followed with the same stations."""
    mission = tilted_mission(tmp_path / "m", panels=2)
    fresh = plan_mission(mission)
    loaded = Plan.from_json(fresh.to_json())
    assert_same_strokes(fresh, loaded)
    r1, v1, a1 = _fly(fresh, mission, tmp_path / "a")
    r2, v2, a2 = _fly(loaded, mission, tmp_path / "b")
    assert r1.completed and r2.completed
    assert r1.panel_status == r2.panel_status
    assert len(v1.gotos) == len(v2.gotos) > 2 * fresh.panels[0].n_strokes
    for g1, g2 in zip(v1.gotos, v2.gotos, strict=True):
        assert np.array_equal(g1.ned, g2.ned) and g1.yaw == g2.yaw
    assert len(a1.follows) == len(a2.follows) == sum(p.n_strokes for p in fresh.panels)
    for f1, f2 in zip(a1.follows, a2.follows, strict=True):
        for f in ("t", "q_a", "d_c"):
            assert np.array_equal(getattr(f1.stroke, f), getattr(f2.stroke, f))
        assert np.array_equal(f1.sp, f2.sp)
        assert np.array_equal(f1.station.target_ned, f2.station.target_ned)
        assert f1.station.tilt_rad == f2.station.tilt_rad
    assert math.isfinite(loaded.panels[0].strokes[0].hover_lla[0])
