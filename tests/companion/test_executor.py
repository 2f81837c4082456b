"""The mission executor against the simulator: phases, pilot takeover, resume after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.journal import iter_plan_strokes
from companion.summary import read_control_csv, read_events
from helpers.flights import OnBrush, events, fly, reactions, strokes_done, tiny_mission


def _phases(tmp: Path) -> list[str]:
    return [e["phase"] for e in events(tmp) if e["kind"] == "phase"]


@pytest.mark.slow
def test_phases_of_a_clean_mission(tmp_path: Path):
    s = fly(tmp_path, panels=2)
    ph = _phases(tmp_path)
    # wait, take off, then per panel transit -> approach -> settle -> clean ... -> retract
    assert ph[:5] == ["wait_vehicle", "takeoff", "transit", "approach", "settle"]
    assert ph[-2:] == ["return", "done"]
    for pid in ("T1", "T2"):
        seq = [e["phase"] for e in events(tmp_path) if e["kind"] == "phase"
               and e.get("panel") == pid]
        assert "clean" in seq and "retract" in seq
        assert seq.index("approach") < seq.index("settle") < seq.index("clean")
    assert s["ended_by"] == "rtl" and s["completed"]
    # between strokes the drone re-positions as the plan says
    assert "reposition" in ph
    done = strokes_done(tmp_path)
    assert len(done) == len(set(done)) == sum(p["strokes_planned"] for p in s["panels"])
    # STATUSTEXT with the phase went to the ground station
    from companion.link import read_tlog

    texts = [m.text for m in read_tlog(tmp_path / "f" / "flight.tlog")
             if m.get_type() == "STATUSTEXT"]
    assert any("panel T1 stroke 1/" in t for t in texts)


@pytest.mark.slow
def test_pilot_takeover_stops_arm_in_one_period_and_auto_resumes(tmp_path: Path):
    hook = OnBrush("pilot_mode_change", "LOITER", delay=2.0,
                   then=("pilot_mode_change", ("GUIDED",)), then_after=10.0)
    s = fly(tmp_path, hook=hook, auto_resume=True)
    r = [x for x in reactions(tmp_path) if x["fault"] == "pilot_takeover"]
    assert r and r[0]["action"] == "stow_wait" and r[0]["severity"] == "WARNING"
    log = read_control_csv(tmp_path / "f" / "control.csv")
    lost = np.flatnonzero(log["ctl"] == 0)
    lost = lost[log["t"][lost] > hook.t]
    k = int(lost[0])  # the first tick that saw the mode change
    # within one control period: at that very tick the stroke is no longer followed (the
    # joints hold, or already head for the stow pose) and the brush is off
    frozen = log["q1"][k] == log["q1"][k - 1] and log["q2"][k] == log["q2"][k - 1]
    assert frozen or log["phase"][k] == "paused"
    assert log["brush"][k] == 0.0 and log["brush"][k - 1] == 1.0
    assert log["phase"][k - 1] == "clean"
    # noticed within one heartbeat (1 s) of the pilot's switch
    assert log["t"][k] - hook.t <= 1.1
    # stowed while the pilot flies (the joints move towards the stow pose, no brushing)
    from companion.loops import stow_pose
    from mission.airframe import load_airframe

    stow = stow_pose(load_airframe("f550"))
    paused = (log["t"] > log["t"][k]) & (log["t"] < hook.t_then)
    q = np.stack([log["q1"][paused], log["q2"][paused]], axis=1)
    assert np.allclose(q[-1], stow, atol=1e-6)
    assert np.all(log["brush"][paused] == 0)
    # resumed once the mode came back, and finished the panel, nothing done twice
    assert s["panels"][0]["status"] == "cleaned"
    done = strokes_done(tmp_path)
    assert len(done) == len(set(done)) == s["panels"][0]["strokes_planned"]


@pytest.mark.slow
def test_pilot_takeover_waits_for_the_operator(tmp_path: Path):
    """Without --auto-resume, the mode coming back is not enough; the pilot then lands."""
    hook = OnBrush("pilot_mode_change", "LOITER", delay=2.0,
                   then=("pilot_mode_change", ("GUIDED",)), then_after=5.0)

    def hooks(world):
        hook(world)
        state = {"landed_cmd": False}

        def step(w):
            if hook.t_then is not None and not state["landed_cmd"] and w.t > hook.t_then + 15:
                w.faults.pilot_mode_change("LAND")
                state["landed_cmd"] = True
        world.on_step(step)

    s = fly(tmp_path, hook=hooks)
    ev = events(tmp_path)
    assert not [e for e in ev if e["kind"] == "stroke_start" and e["t"] > hook.t]
    assert s["ended_by"] == "none" and s["completed"] is False
    assert s["panels"][0]["status"] != "cleaned"
    assert _phases(tmp_path)[-2:] == ["return", "done"]


@pytest.mark.slow
def test_kill_and_restart_resumes_with_the_first_stroke_not_done(tmp_path: Path):
    """SIGKILL `panelsweep fly --sim` mid-mission, start it again on the same journal: the two
    runs together brush every planned stroke exactly once (a stroke cut off by the kill is
    brushed again: it was never journalled as done)."""
    mission = tiny_mission(tmp_path, panels=2)
    journal = tmp_path / "journal.json"
    exe = str(Path(sys.executable).with_name("panelsweep"))
    base = [exe, "fly", "--sim", str(mission), "--quiet", "--takeoff-alt", "2",
            "--journal", str(journal)]
    p1 = subprocess.Popen([*base, "--flight-dir", str(tmp_path / "run1")],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + 120
    try:
        while time.monotonic() < t_end:
            time.sleep(0.2)
            if journal.exists():
                try:
                    if len(json.loads(journal.read_text())["done"]) >= 2:
                        break
                except ValueError:
                    pass
            assert p1.poll() is None, "first run ended before it could be killed"
        p1.send_signal(signal.SIGKILL)
    finally:
        p1.wait()
    # what the killed run finished is what its journal says (its event log may lack the very
    # last stroke if the kill fell between the journal write and the log line)
    from companion.journal import StrokeKey

    first = [str(StrokeKey.from_list(v)) for v in json.loads(journal.read_text())["done"]]
    logged = [e["key"] for e in read_events(tmp_path / "run1" / "events.jsonl")
              if e["kind"] == "stroke_done"]
    assert len(first) >= 2 and logged == first[:len(logged)]
    r2 = subprocess.run([*base, "--flight-dir", str(tmp_path / "run2"), "--summary",
                         str(tmp_path / "s2.json")], capture_output=True, text=True,
                        timeout=300, env={**os.environ})
    assert r2.returncode == 0, r2.stderr
    second = [e["key"] for e in read_events(tmp_path / "run2" / "events.jsonl")
              if e["kind"] == "stroke_done"]
    from mission.loader import load_mission
    from mission.planner import plan_mission

    plan = plan_mission(load_mission(mission))
    planned = [str(k) for k, *_ in iter_plan_strokes(plan)]
    assert not set(first) & set(second)          # nothing done twice
    assert first + second == planned             # nothing skipped, in order
    s2 = json.loads((tmp_path / "s2.json").read_text())
    assert s2["run"] == 2 and s2["panels_cleaned"] == 2
    assert json.loads(journal.read_text())["complete"] is True


@pytest.mark.slow
def test_px4_flavour_flies_offboard(tmp_path: Path):
    s = fly(tmp_path, flavor="px4")
    assert s["flavor"] == "px4"
    assert s["panels"][0]["status"] == "cleaned"
    from companion.link import read_tlog
    from companion.vehicle import decode_mode

    modes = {decode_mode("px4", m.base_mode, m.custom_mode) for m in
             read_tlog(tmp_path / "f" / "flight.tlog")
             if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1}
    assert "OFFBOARD" in modes
