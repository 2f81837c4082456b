"""The brush is pressed into a tilted panel along the panel's normal (issue 10's tilt bug).

The executor flies each stroke's hover point into the panel by the airframe's nominal press.
Along the panel normal, the brush point keeps its place on the slope; straight down (what a plan
that did not carry the panel's tilt gave: the executor read a tilt of 0 for every panel), it
slides down the slope by press·sin(tilt), 18 mm on a 20° panel with the f550's 52 mm press,
and the arm's pose correction is handed a station that is off the panel's normal.

The executor runs on the lockstep virtual-time loop against the shared fakes of its two ports
(tests/helpers/port_fakes.py, with its tilted mission): a vehicle that is where it is told to
be, an arm that records the station it is given and takes a stroke's duration to follow it.
The reference geometry is the panel frame F_S of mission/panels.py, not the executor's own
normal.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from companion.executor import ExecutorConfig, MissionExecutor
from companion.journal import Journal
from helpers.port_fakes import RecordingArm, TeleportVehicle, tilted_mission
from mission.cog import hexacopter_centre
from mission.kinematics import forward_kinematics
from mission.panels import brush_on_panel_error, brush_orientation_S, panel_axes_ned
from mission.planner import plan_mission
from sim_bridge.clock import run_lockstep


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("tilt")
    mission = tilted_mission(d)   # one 0.30 x 0.25 m panel, 20° facing 210°: five strokes
    plan = plan_mission(mission)
    af = mission.airframe
    press = float(af.brush.nominal_press_m)
    vehicle = TeleportVehicle()
    arm = RecordingArm(af, vehicle)
    journal = Journal.open(d / "journal.json", plan, mission.name)

    async def run():
        ex = MissionExecutor(plan, vehicle, arm, journal, asyncio.Queue(),
                             ExecutorConfig(takeoff_alt_m=3.0, press_m={"T1": press}),
                             event=lambda t, kind, **kw: None)
        return await ex.run()

    result = run_lockstep(run())
    return mission, plan, arm, press, result


def test_the_mission_is_flown_whole(flown):
    _mission, plan, arm, _press, result = flown
    assert result.completed and result.panel_status["T1"]["status"] == "cleaned"
    assert len(arm.follows) == plan.panels[0].n_strokes >= 4
    assert all(f.stopped_at is None and f.offset_s == 0.0 for f in arm.follows)


def test_press_and_station_along_the_panel_normal(flown):
    """The hover point is moved by the press along the inward normal of the 20° panel (the
    approach vector a of (18), corrected: (0, s_α, −c_α) in F_S), and the arm is given that
    very station with the panel's tilt."""
    mission, plan, arm, press, _ = flown
    panel = mission.panels[0]
    yaw_plan = plan.panels[0].segments[0].yaw_rad
    a_ned = brush_orientation_S(panel.tilt_rad)[:, 2] @ panel_axes_ned(panel.azimuth_rad)
    assert a_ned[2] == pytest.approx(math.cos(math.radians(20)))   # into the panel: down ...
    for f in arm.follows:
        stroke, sp, station = f.stroke, f.sp, f.station
        moved = sp - np.asarray(stroke.hover_ned_m, dtype=float)
        # ... and up-slope by press·sin 20° = 18 mm
        assert moved == pytest.approx(press * a_ned, abs=1e-6)
        assert station is not None
        assert station.target_ned == pytest.approx(sp, abs=1e-9)
        assert station.yaw == yaw_plan
        assert station.tilt_rad == pytest.approx(panel.tilt_rad, abs=1e-12)
        assert station.q_anchor == pytest.approx(np.asarray(stroke.q_a[0]))


def test_contact_point_does_not_slide_down_the_slope(flown):
    """Where the brush point (FK of the stroke's first q_a, vehicle level) lies on the panel,
    u up the slope and depth into it, at the planned hover point and at the pressed station:
    the same u (within 0.1 mm), the press deeper."""
    mission, _plan, arm, press, _ = flown
    af = mission.airframe
    panel = mission.panels[0]
    R = panel_axes_ned(panel.azimuth_rad)
    centre = np.asarray(hexacopter_centre(af), dtype=float)

    def on_panel(p_ned: np.ndarray, q_a: np.ndarray) -> tuple[float, float]:
        p_S = R @ (np.asarray(p_ned, float) - panel.corner_ned_m)
        brush_M = np.asarray(forward_kinematics(af, q_a).brush, dtype=float)
        depth, u = brush_on_panel_error(p_S[1:], brush_M, panel.tilt_rad, centre)
        return float(depth), float(u)

    for f in arm.follows:
        stroke, sp = f.stroke, f.sp
        q0 = np.asarray(stroke.q_a[0], dtype=float)
        d_plan, u_plan = on_panel(stroke.hover_ned_m, q0)
        d_fly, u_fly = on_panel(sp, q0)
        assert abs(d_plan) < 1e-6                         # the plan puts it on the surface
        assert u_fly == pytest.approx(u_plan, abs=1e-4)   # a vertical press: 18 mm down-slope
        assert d_fly == pytest.approx(-press, abs=1e-6)   # pressed in by the press


def test_the_plan_carries_the_panels_pose_and_refuses_a_plan_without_it(flown):
    from mission.plan_io import Plan

    mission, plan, *_ = flown
    pose, panel = plan.panels[0].pose, mission.panels[0]
    assert (pose.tilt_rad, pose.azimuth_rad, pose.width_m, pose.length_m) == (
        panel.tilt_rad, panel.azimuth_rad, panel.width_m, panel.length_m)
    assert np.array_equal(pose.corner_ned_m, panel.corner_ned_m)
    back = Plan.from_json(plan.to_json())
    assert back.panels[0].pose.tilt_rad == pose.tilt_rad
    old = plan.to_dict()
    old["version"] = 1
    with pytest.raises(ValueError, match="plan format version 1"):
        Plan.from_dict(old)
