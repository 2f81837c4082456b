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
from helpers.flights import (
    OnBrush,
    events,
    fly,
    low_rtl_args,
    reactions,
    strokes_done,
    tiny_mission,
)


def _phases(tmp: Path) -> list[str]:
    return [e["phase"] for e in events(tmp) if e["kind"] == "phase"]


#: the widths (m) of the two-panel mission: 3 and 2 strokes (helpers.flights.STROKES_BY_WIDTH)
TWO_PANELS = (0.20, 0.10)


@pytest.fixture(scope="module")
def two_panels(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """The two-panel tiny mission flown once, with nothing injected: the phases test reads
    it, and the kill-and-resume test compares its resumed flight with it (one flight for both:
    each asserts different things about the same uninterrupted flight). Three strokes and two
    (:data:`TWO_PANELS`; they were five and three): the phases need a reposition between
    strokes and two panels, the kill after two strokes still falls inside the first panel, so
    the resumed run finishes a panel begun by the killed one and then flies another."""
    d = tmp_path_factory.mktemp("two_panels")
    return fly(d, panels=2, widths=TWO_PANELS), d


@pytest.mark.slow
def test_phases_of_a_clean_mission(two_panels):
    s, tmp_path = two_panels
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

    tlog = read_tlog(tmp_path / "f" / "flight.tlog")
    texts = [m.text for m in tlog if m.get_type() == "STATUSTEXT"]
    assert any("panel T1 stroke 1/" in t for t in texts)
    # the simulated autopilot flew the test flights' low RTL (fly --sim-param, LOW_RTL): back
    # at the 3 m transit height, not ArduCopter's default 15 m, and landed
    alts = [m.relative_alt / 1000 for m in tlog if m.get_type() == "GLOBAL_POSITION_INT"
            and m.get_srcComponent() == 1]
    assert 2.5 < max(alts) < 3.5 and alts[-1] < 0.3


@pytest.mark.slow
def test_pilot_takeover_stops_arm_in_one_period_and_auto_resumes(tmp_path: Path):
    hook = OnBrush("pilot_mode_change", "LOITER", delay=2.0,
                   then=("pilot_mode_change", ("GUIDED",)), then_after=10.0)
    # two strokes: the takeover comes during the first, the resume must finish both
    s = fly(tmp_path, hook=hook, auto_resume=True, narrow=True)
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


#: how much less of a panel a killed-and-resumed flight may report cleaned than the same
#: mission flown without a break (absolute fraction): the approach of a resumed run starts from
#: the ground again, so the strokes are flown a little differently; a kill mid-stroke brushes
#: part of that stroke twice, which can only add
RESUME_COVERAGE_TOLERANCE = 0.02


@pytest.mark.slow
def test_kill_and_the_same_command_resumes_and_reports_the_whole_flight(tmp_path: Path,
                                                                       two_panels):
    """SIGKILL `panelsweep fly --sim` mid-mission, run the same command again: it finds the
    flight by mission and plan digest in the state dir and resumes it in the same flight dir;
    the two runs brush every planned stroke exactly once (a stroke cut off by the kill is
    brushed again: it was never journalled as done), and the summary covers both runs: every
    stroke counted once, each panel's cleaned fraction that of an uninterrupted flight."""
    ref = two_panels[0]                           # the same mission, no break
    work = tmp_path / "run"
    mission = tiny_mission(work, panels=2, widths=TWO_PANELS)
    exe = str(Path(sys.executable).with_name("panelsweep"))
    cmd = [exe, "fly", "--sim", str(mission), "--quiet", "--no-plots", "--takeoff-alt", "2",
           *low_rtl_args(), "--summary", str(work / "s.json")]
    state = Path(os.environ["XDG_STATE_HOME"]) / "panelsweep" / "flights"
    p1 = subprocess.Popen(cmd, cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + 1800      # a hang guard: a loaded machine is slow, not wrong
    try:
        while time.monotonic() < t_end:
            time.sleep(0.2)
            journals = list(state.glob("*.sim.journal.json")) if state.exists() else []
            if journals:
                try:
                    if len(json.loads(journals[0].read_text())["done"]) >= 2:
                        break
                except ValueError:
                    pass
            assert p1.poll() is None, "first run ended before it could be killed"
        p1.send_signal(signal.SIGKILL)
    finally:
        p1.wait()
    from companion.journal import StrokeKey

    (jpath,) = state.glob("*.sim.journal.json")
    first = [str(StrokeKey.from_list(v)) for v in json.loads(jpath.read_text())["done"]]
    (flight,) = (work / "flights").iterdir()
    # what the killed run finished is what its journal says (its event log may lack the very
    # last stroke if the kill fell between the journal write and the log line)
    logged = [e["key"] for e in read_events(flight / "events.jsonl")
              if e["kind"] == "stroke_done"]
    assert len(first) >= 2 and logged == first[:len(logged)]
    r2 = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=1800)
    assert r2.returncode == 0, r2.stderr
    note = [ln for ln in r2.stderr.splitlines() if "resuming" in ln]
    assert len(note) == 1 and str(flight.resolve()) in note[0], r2.stderr
    assert f"{len(first)} of " in note[0]
    assert [p.name for p in (work / "flights").iterdir()] == [flight.name]   # one flight dir
    from mission.loader import load_mission
    from mission.planner import plan_mission

    plan = plan_mission(load_mission(mission))
    planned = [str(k) for k, *_ in iter_plan_strokes(plan)]
    j = json.loads(jpath.read_text())
    assert [str(StrokeKey.from_list(v)) for v in j["done"]] == planned   # each once, in order
    assert j["complete"] is True and j["finished"] is True
    ev = read_events(flight / "events.jsonl")         # both runs, one time axis
    done_ev = [e["key"] for e in ev if e["kind"] == "stroke_done"]
    assert len(done_ev) == len(set(done_ev)) and set(done_ev) <= set(planned)
    assert not set(done_ev[len(logged):]) & set(first)       # the second run: nothing twice
    assert [e["run"] for e in ev if e["kind"] == "start"] == [1, 2]
    k2 = [i for i, e in enumerate(ev) if e["kind"] == "start"][1]
    assert min(e["t"] for e in ev[k2:]) > max(e["t"] for e in ev[:k2])   # run 2 after run 1
    s2 = json.loads((work / "s.json").read_text())
    assert s2["run"] == 2 and s2["service_runs"] == 2 and s2["panels_cleaned"] == 2
    assert s2["strokes_this_run"] == planned[len(first):]
    by_id = {p["id"]: p for p in ref["panels"]}
    for pan in s2["panels"]:
        assert pan["strokes_done"] == pan["strokes_planned"] == by_id[pan["id"]]["strokes_done"]
        assert pan["cleaned_fraction"] >= (by_id[pan["id"]]["cleaned_fraction"]
                                           - RESUME_COVERAGE_TOLERANCE), (pan, by_id[pan["id"]])
    # the logs hold both runs: the flight took longer than the uninterrupted one
    assert s2["flight_time_s"] > ref["flight_time_s"]
    log = read_control_csv(flight / "control.csv")
    assert np.all(np.diff(log["t"]) > 0)
