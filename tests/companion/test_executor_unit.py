"""The mission executor on its own, against fakes of its typed ports
(tests/helpers/port_fakes.py), on the lockstep virtual-time loop: the phases and the journal of
a clean mission, and its reaction
to each kind of supervisor reaction (refuse on coarse positioning, low battery, pilot takeover,
hold, device fault). The same behaviours flown end to end against the simulator are in
test_executor.py and test_supervisor.py."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from pathlib import Path

import numpy as np
import pytest

from companion.contracts import CONTACT_PHASES, Phase
from companion.executor import (
    HOVER_TRIM_GAIN_1_S,
    HOVER_TRIM_HOLD_S,
    ExecutorConfig,
    MissionExecutor,
    MissionResult,
)
from companion.journal import Journal, StrokeKey
from companion.pose_correction import cross_track_error
from companion.supervisor import Action, Fault, Reaction, Severity
from helpers.port_fakes import (
    OffsetVehicle,
    RecordingArm,
    TeleportVehicle,
    strokes_of,
    tilted_mission,
)
from mission.planner import plan_mission
from sim_bridge.clock import run_lockstep


@pytest.fixture(scope="module")
def two_panels(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("unit")
    mission = tilted_mission(d, panels=2)
    return mission, plan_mission(mission)


class Flight:
    """One executor run: its fakes, its events and what it reported."""

    def __init__(self, mission, plan, tmp: Path, vehicle: TeleportVehicle | None = None,
                 **cfg: object) -> None:
        self.mission, self.plan = mission, plan
        self.vehicle = vehicle or TeleportVehicle()
        self.arm = RecordingArm(mission.airframe, self.vehicle)
        self.journal = Journal.open(tmp / "journal.json", plan, mission.name, fresh=True)
        self.reactions: asyncio.Queue[Reaction] = asyncio.Queue()
        self.events: list[tuple[float, str, dict]] = []
        self.reported: list[Fault] = []
        self.active: set[Fault] = set()
        self.cfg = ExecutorConfig(takeoff_alt_m=3.0, **cfg)
        self.ex: MissionExecutor | None = None

    def react(self, fault: Fault, action: Action, cleared: bool = False) -> None:
        t = asyncio.get_running_loop().time()
        self.reactions.put_nowait(Reaction(t, fault, action, Severity.WARNING,
                                           f"{fault.value}: {action.value}", cleared))

    def run(self, *side: Callable[[Flight], Awaitable[None]]) -> MissionResult:
        async def go() -> MissionResult:
            self.ex = MissionExecutor(
                self.plan, self.vehicle, self.arm, self.journal, self.reactions, self.cfg,
                event=lambda t, kind, **kw: self.events.append((t, kind, kw)),
                supervisor_active=lambda f: f in self.active,
                report=lambda f, detail: self.reported.append(f))
            helpers = [asyncio.create_task(s(self)) for s in side]
            try:
                return await asyncio.wait_for(self.ex.run(), 3600.0)
            finally:
                for h in helpers:
                    h.cancel()
        return run_lockstep(go())

    def phases(self, panel: str | None = None) -> list[str]:
        return [kw["phase"] for _t, kind, kw in self.events if kind == "phase"
                and (panel is None or kw["panel"] == panel)]

    def done(self) -> list[str]:
        return [kw["key"] for _t, kind, kw in self.events if kind == "stroke_done"]


async def _nth_stroke(f: Flight, n: int, after_s: float) -> None:
    """Wait until the ``n``-th follow (1-based) has run ``after_s`` s."""
    while len(f.arm.follows) < n:
        await asyncio.sleep(0.05)
    await asyncio.sleep(after_s)


def test_a_clean_mission_in_order_every_stroke_journalled_once(two_panels, tmp_path):
    mission, plan = two_panels
    f = Flight(mission, plan, tmp_path)
    res = f.run()
    assert res.completed and res.ended_by == "rtl" and f.vehicle.ended == ["rtl"]
    assert res.panel_status == {"T1": {"status": "cleaned", "reason": ""},
                                "T2": {"status": "cleaned", "reason": ""}}
    planned = [str(StrokeKey(pp.id, si, k)) for pp in plan.ordered_panels()
               for si, seg in enumerate(pp.segments) for k in range(len(seg.strokes))]
    assert f.done() == planned and [str(k) for k in f.journal.done] == planned
    assert [x.stroke for x in f.arm.follows] == strokes_of(plan)
    ph = f.phases()
    assert ph[:3] == ["wait_vehicle", "takeoff", "transit"] and ph[-2:] == ["return", "done"]
    for pid in ("T1", "T2"):
        seq = f.phases(pid)
        assert seq.index("approach") < seq.index("settle") < seq.index("clean") \
            < seq.index("retract")
        assert "reposition" in seq
    # the brush is pressed only over the panel, with the arm's station set, and every
    # context the loop got while brushing says "over the panel"
    assert all(x.station is not None for x in f.arm.follows)
    assert all(c.over_panel == (c.phase is Phase.CLEAN) for c in f.arm.contexts)
    # and which way the brush goes along the stroke (the feedback law's trim per direction):
    # both ways on a boustrophedon panel, none outside a stroke's phases
    assert {c.stroke_dir for c in f.arm.contexts if c.phase is Phase.CLEAN} == {1, -1}
    assert all(c.stroke_dir == 0 for c in f.arm.contexts if c.phase not in CONTACT_PHASES)
    assert f.ex is not None and f.ex.status.strokes_done == len(planned)


def test_coarse_positioning_refuses_to_clean(two_panels, tmp_path):
    mission, plan = two_panels
    f = Flight(mission, plan, tmp_path)
    f.vehicle.accuracy = 2.0   # plain GPS: the brush would scrub the air or ram the panel
    res = f.run()
    assert not f.arm.follows and not f.done()
    for pid in ("T1", "T2"):
        assert res.panel_status[pid]["status"] == "skipped"
        assert "refused to clean" in res.panel_status[pid]["reason"]
    assert f.reported == [Fault.GPS_ACCURACY, Fault.GPS_ACCURACY]
    assert res.ended_by == "rtl"


def test_low_battery_finishes_the_stroke_then_returns(two_panels, tmp_path):
    mission, plan = two_panels
    f = Flight(mission, plan, tmp_path)

    async def low(fl: Flight) -> None:
        await _nth_stroke(fl, 2, 3.0)
        fl.react(Fault.LOW_BATTERY, Action.FINISH_STROKE_RTL)

    res = f.run(low)
    keys = f.done()
    assert len(keys) == 2 and f.arm.follows[1].stopped_at is None   # the stroke was finished
    assert res.panel_status["T1"] == {"status": "partial", "reason": "low battery"}
    assert res.panel_status["T2"]["status"] == "skipped"
    assert res.ended_by == "rtl" and not res.completed and f.vehicle.ended == ["rtl"]
    # journalled: a later sortie resumes with the third stroke
    assert str(f.journal.remaining(plan)[0]) == "T1/0/2"


def test_pilot_takeover_stows_keeps_control_available_and_resumes(two_panels, tmp_path):
    mission, plan = two_panels
    f = Flight(mission, plan, tmp_path, auto_resume=True)

    async def pilot(fl: Flight) -> None:
        await _nth_stroke(fl, 3, 4.0)
        fl.vehicle.in_control = False          # the pilot switches to LOITER
        fl.react(Fault.PILOT_TAKEOVER, Action.STOW_WAIT)
        await asyncio.sleep(10.0)
        fl.vehicle.in_control = True           # ... and back to GUIDED
        fl.react(Fault.PILOT_TAKEOVER, Action.NONE, cleared=True)

    res = f.run(pilot)
    assert res.completed and res.panel_status["T1"]["status"] == "cleaned"
    # the third stroke was cut off by the takeover, never journalled, brushed again in full
    third = f.arm.follows[2]
    assert third.stopped_at is not None and third.stopped_at < third.stroke.duration_s
    assert f.arm.follows[3].stroke is third.stroke and f.arm.follows[3].offset_s == 0.0
    assert len(f.done()) == len(set(f.done())) == len(strokes_of(plan))
    assert "paused" in f.phases("T1")
    # PX4's OFFBOARD needs a set-point stream to be switched back to: kept while paused only
    assert f.vehicle.keep_available == [True, False]


def test_hold_resumes_the_stroke_where_it_stopped(two_panels, tmp_path):
    mission, plan = two_panels
    f = Flight(mission, plan, tmp_path)

    async def gust(fl: Flight) -> None:
        await _nth_stroke(fl, 1, 5.0)
        fl.active.add(Fault.TILT)
        fl.react(Fault.TILT, Action.HOLD_STATIC)
        await asyncio.sleep(3.0)
        fl.active.discard(Fault.TILT)

    res = f.run(gust)
    assert res.completed
    first, again = f.arm.follows[0], f.arm.follows[1]
    assert again.stroke is first.stroke
    assert again.offset_s == pytest.approx(first.stopped_at) and 4.9 < again.offset_s < 5.2
    assert f.arm.forced_static == [True, False]
    assert "hold" in f.phases("T1")
    assert len(f.done()) == len(strokes_of(plan))


@pytest.mark.parametrize("stays", [True, False])
def test_a_device_fault_aborts_the_panel_and_lands_when_it_stays(two_panels, tmp_path, stays):
    """A slider fault aborts its panel (the slider stopped at once); when the supervisor still
    sees it after the retract the mission ends with ``on_device_fault`` (land), when it has
    cleared the next panel is flown."""
    mission, plan = two_panels
    f = Flight(mission, plan, tmp_path, on_device_fault="land")

    async def jam(fl: Flight) -> None:
        await _nth_stroke(fl, 2, 2.0)
        if stays:
            fl.active.add(Fault.SLIDER_JAM)
        fl.react(Fault.SLIDER_JAM, Action.ABORT_PANEL)

    res = f.run(jam)
    assert res.panel_status["T1"]["status"] == "aborted"
    assert f.arm.slider_on[0] is False      # the slider stopped at once
    if stays:
        assert res.panel_status["T2"]["status"] == "skipped"
        assert res.ended_by == "land" and f.vehicle.ended == ["land"]
        assert len(f.done()) == 1
    else:
        assert res.panel_status["T2"]["status"] == "cleaned"
        assert res.ended_by == "rtl" and f.vehicle.ended == ["rtl"]


@pytest.mark.parametrize("mode", ["auto", "on"])
def test_a_steady_autopilot_offset_is_trimmed_out_of_the_hover_set_point(two_panels, tmp_path,
                                                                          mode):
    """The autopilot holds every set-point 18 mm north and 18 mm west of it (the ArduCopter
    SITL's 25 mm, more than the 15 mm cross-track tolerance): the companion's hover trim
    (``fly --hover-trim`` auto, the default: after 5 s held off the point; on: after 1 s)
    sends set-points that put the vehicle on the hover point, and every panel is cleaned; with
    the trim off the same offset aborts every panel."""
    mission, plan = two_panels
    bias = np.array([0.018, -0.018, 0.0])
    f = Flight(mission, plan, tmp_path, vehicle=OffsetVehicle(bias),
               hover_trim_gain_1_s=HOVER_TRIM_GAIN_1_S,
               hover_trim_hold_s=HOVER_TRIM_HOLD_S[mode])
    res = f.run()
    assert {p: v["status"] for p, v in res.panel_status.items()} == {"T1": "cleaned",
                                                                     "T2": "cleaned"}
    # at each stroke the vehicle (set-point + bias) held its line across the heading within
    # the tolerance, the trim took out at least 40 % of the offset across it (25 mm), and
    # none along it (the arm's plane: the arm corrects it, the press must not be trimmed)
    for x in f.arm.follows:
        err = x.sp + bias - x.station.target_ned
        across, across0 = (cross_track_error(e, x.station.yaw) for e in (err, bias))
        assert abs(across0) > f.cfg.cross_track_tolerance_m
        assert abs(across) <= f.cfg.cross_track_tolerance_m and abs(across) < 0.6 * abs(across0)
        assert np.linalg.norm(err - across * np.array([-np.sin(x.station.yaw),
                                                       np.cos(x.station.yaw), 0.0])) \
            == pytest.approx(np.linalg.norm(bias - across0 * np.array(
                [-np.sin(x.station.yaw), np.cos(x.station.yaw), 0.0])), abs=1e-9)
    f0 = Flight(mission, plan, tmp_path / "off", vehicle=OffsetVehicle(bias),
                hover_trim_gain_1_s=0.0)
    res0 = f0.run()
    assert {v["status"] for v in res0.panel_status.values()} == {"aborted"}
    assert all(v["reason"].startswith("did not reach the set-point")
               for v in res0.panel_status.values())
