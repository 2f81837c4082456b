"""The service on its own: ``run_service`` wired with a fake vehicle (tests/helpers/port_fakes.py, a
:class:`companion.contracts.VehicleView` without MAVLink) and the simulated machine's devices
(``standalone_sim_hardware``), on the lockstep loop. Its tasks run for real: the control loop,
the supervisor (a low battery comes from the fake's charge), telemetry, the sortie loop and the
report. End to end over MAVLink against the simulated autopilot: test_fly_sim.py."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.executor import ExecutorConfig
from companion.journal import Journal
from companion.service import FlightResult, ServiceConfig, run_service
from companion.summary import read_control_csv, read_events
from helpers.port_fakes import TeleportVehicle, strokes_of, tilted_mission
from mission.planner import plan_mission
from sim_bridge.clock import run_lockstep
from sim_bridge.sim_hw import standalone_sim_hardware


@pytest.fixture(scope="module")
def one_panel(tmp_path_factory: pytest.TempPathFactory):
    # three strokes: a flight of the whole service costs a few CPU seconds per stroke
    mission = tilted_mission(tmp_path_factory.mktemp("svc"), panels=1, width_m=0.2)
    return mission, plan_mission(mission)


def _fly(mission, plan, tmp: Path, vehicle: TeleportVehicle, *, law: str = "static",
         plots: bool = True, **kw: object) -> FlightResult:
    journal = Journal.open(tmp / "journal.json", plan, mission.name, fresh=True)
    hw = standalone_sim_hardware(mission.airframe, prehomed=True)
    cfg = ServiceConfig(law=law, home_slider=False, plots=plots,
                        executor=ExecutorConfig(takeoff_alt_m=3.0))
    return run_lockstep(run_service(plan=plan, mission=mission, vehicle=vehicle, hw=hw,
                                    journal=journal, flight_dir=tmp / "f", cfg=cfg, **kw))


def test_a_flight_wired_without_mavlink_writes_the_whole_report(one_panel, tmp_path):
    mission, plan = one_panel
    v = TeleportVehicle()
    res = _fly(mission, plan, tmp_path, v)
    s = res.summary
    assert s["completed"] is True and s["ended_by"] == "rtl" and s["law"] == "static"
    assert s["contact_source"] == "estimate" and s["sorties"] == 1
    flight = tmp_path / "f"
    for name in ("control.csv", "events.jsonl", "contact.csv", "summary.json"):
        assert (flight / name).stat().st_size > 0, name
    # the plots by default (ServiceConfig.plots; `fly --no-plots` turns them off)
    for name in ("timeseries.png", "brush_paths.png"):
        assert (flight / name).stat().st_size > 10_000, name
    assert "plot_error" not in s
    assert json.loads((flight / "summary.json").read_text())["completed"] is True
    (p,) = s["panels"]
    n = len(strokes_of(plan))
    assert n >= 3 and p["status"] == "cleaned" and p["strokes_done"] == p["strokes_planned"] == n
    assert p["cleaned_fraction"] > 0.95     # the plan's brush path of the strokes done
    done = [e["key"] for e in read_events(flight / "events.jsonl") if e["kind"] == "stroke_done"]
    assert len(done) == len(set(done)) == len(strokes_of(plan))
    log = read_control_csv(flight / "control.csv")
    # the static law with its contact feed-forward while brushing, the CoG column filled in
    # after the flight (eq 1 at every tick with a slider reading)
    assert set(log["law"]) == {"static"}
    brushing = log["phase"] == "clean"
    assert brushing.any() and np.all(np.isfinite(log["cog_x"][np.isfinite(log["d_c"])]))
    assert np.all(log["brush"][~brushing & (log["phase"] != "settle")] == 0.0)
    assert any(t.startswith(f"PS panel T1 stroke 1/{n}") for t in v.texts)
    assert res.executor.status.strokes_done == n


def test_a_low_battery_ends_the_sortie_and_the_next_one_resumes(one_panel, tmp_path):
    """The supervisor task sees the charge fall under its bound (25 %) during the second
    stroke: the stroke is finished, the vehicle returns; ``between_sorties`` (the battery swap)
    gives a full pack and the second sortie resumes from the journal: every stroke once."""
    mission, plan = one_panel
    v = TeleportVehicle()
    swaps: list[float] = []
    strokes_seen: list[int] = []

    async def progress(current, arm) -> None:
        import asyncio

        while True:
            strokes_seen.append(current[0].status.strokes_done)
            if current[0].status.strokes_done >= 1 and not swaps:
                v.battery_left = 0.2
            await asyncio.sleep(0.5)

    async def swap() -> bool:
        swaps.append(v.battery_left)
        v.battery_left = 0.95
        return True

    res = _fly(mission, plan, tmp_path, v, progress=progress, between_sorties=swap,
               max_sorties=3, plots=False)
    s = res.summary
    assert swaps == [0.2] and s["sorties"] == 2 and s["run"] == 2
    # plots=False (fly --no-plots): the whole report but no PNG
    assert (tmp_path / "f" / "summary.json").exists()
    assert not list((tmp_path / "f").glob("*.png"))
    assert v.ended == ["rtl", "rtl"]
    assert s["completed"] is True and s["faults"].get("low_battery") == 1
    run = s["strokes_this_run"]
    assert len(run) == len(set(run)) == len(strokes_of(plan))
    first_sortie = [e for e in read_events(tmp_path / "f" / "events.jsonl")
                    if e["kind"] == "sortie_end"]
    assert len(first_sortie) == 1 and first_sortie[0]["reason"] == "rtl"


def test_a_service_task_that_ends_by_itself_stops_the_flight(one_panel, tmp_path):
    mission, plan = one_panel

    async def broken(current, arm) -> None:
        raise ValueError("display crashed")

    with pytest.raises(RuntimeError, match=r"service task progress ended.*display crashed"):
        _fly(mission, plan, tmp_path, TeleportVehicle(), progress=broken)
    # and the machine was left safe: the events log closed with its stop line
    ev = read_events(tmp_path / "f" / "events.jsonl")
    assert ev[-1]["kind"] == "stop"
    assert math.isfinite(ev[-1]["t"])
