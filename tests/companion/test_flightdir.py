"""Resume by default (issue 13): which flight a run continues, found in the state directory by
mission identity and plan digest (companion/flightdir.py); the logs of a resumed flight's runs
on one time axis (companion/summary.py); the simulator's contact record streamed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.flightdir import ContactStream, locate_flight, open_flight, state_journal
from companion.journal import Journal, JournalError, StrokeKey, plan_digest
from companion.summary import (
    RUN_GAP_S,
    ControlLog,
    EventLog,
    continued_time,
    read_contact_csv,
    read_control_csv,
    read_events,
)
from helpers.journal import small_plan


def _open(tmp: Path, plan, *, name: str = "roof", sim: bool = True, **kw):
    notes: list[str] = []
    fd, j = open_flight(mission_name=name, plan=plan, sim=sim, state_dir=tmp / "state",
                        flights_root=tmp / "flights", say=notes.append, **kw)
    return fd, j, notes


def test_the_same_mission_resumes_its_unfinished_flight(tmp_path):
    plan = small_plan()
    fd1, j1, notes = _open(tmp_path, plan)
    assert notes == [] and j1.runs == 1 and fd1.parent == tmp_path / "flights"
    assert j1.path == state_journal(tmp_path / "state", "roof", plan_digest(plan), True)
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    fd2, j2, notes = _open(tmp_path, plan)
    assert fd2 == fd1 and j2.runs == 2 and j2.is_done(StrokeKey("P0", 0, 0))
    assert len(notes) == 1 and "resuming" in notes[0] and "1 of 24 strokes done" in notes[0]
    assert "--fresh" in notes[0]


def test_fresh_starts_a_new_flight(tmp_path):
    plan = small_plan()
    fd1, j1, _ = _open(tmp_path, plan)
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    fd2, j2, notes = _open(tmp_path, plan, fresh=True)
    assert fd2 != fd1 and j2.runs == 1 and not j2.done and notes == []
    assert json.loads(j2.path.read_text())["flight_dir"] == str(fd2.resolve())


def test_a_finished_flight_is_not_resumed(tmp_path):
    plan = small_plan()
    fd1, j1, _ = _open(tmp_path, plan)
    j1.mark_complete()
    # complete but its summary not written (killed on the way home): still resumed
    fd2, j2, _ = _open(tmp_path, plan)
    assert fd2 == fd1 and j2.complete
    j2.mark_finished()
    fd3, j3, notes = _open(tmp_path, plan)
    assert fd3 != fd1 and j3.runs == 1 and not j3.complete
    assert len(notes) == 1 and "finished: starting a new one" in notes[0]


def test_a_changed_plan_is_one_line_and_a_new_flight_and_the_old_journal_stays(tmp_path):
    old, new = small_plan(strokes=4), small_plan(strokes=3)
    assert plan_digest(old) != plan_digest(new)
    fd1, j1, _ = _open(tmp_path, old)
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    fd2, j2, notes = _open(tmp_path, new)
    assert fd2 != fd1 and not j2.done and j2.runs == 1
    assert len(notes) == 1 and "\n" not in notes[0]
    assert "plan changed" in notes[0] and plan_digest(old) in notes[0] \
        and plan_digest(new) in notes[0] and "not resuming" in notes[0]
    # the old plan's flight still resumes from its journal
    fd3, j3, _ = _open(tmp_path, old)
    assert fd3 == fd1 and j3.is_done(StrokeKey("P0", 0, 0))


def test_simulated_and_real_flights_never_share_a_journal(tmp_path):
    plan = small_plan()
    _, js, _ = _open(tmp_path, plan, sim=True)
    js.mark_stroke_done(StrokeKey("P0", 0, 0))
    _, jr, notes = _open(tmp_path, plan, sim=False)
    assert jr.path != js.path and not jr.done and notes == []


def test_another_mission_name_is_another_flight(tmp_path):
    plan = small_plan()
    fd1, j1, _ = _open(tmp_path, plan, name="a/b")
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    fd2, j2, notes = _open(tmp_path, plan, name="a b")
    assert fd2 != fd1 and not j2.done and notes == []


def test_an_explicit_journal_of_another_plan_is_refused_not_overwritten(tmp_path):
    fd = tmp_path / "f"
    _, j1, _ = _open(tmp_path, small_plan(strokes=4), flight_dir=str(fd))
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    before = (fd / "journal.json").read_text()
    with pytest.raises(JournalError, match="another plan"):
        _open(tmp_path, small_plan(strokes=3), flight_dir=str(fd))
    assert (fd / "journal.json").read_text() == before
    _, j2, _ = _open(tmp_path, small_plan(strokes=3), flight_dir=str(fd), fresh=True)
    assert not j2.done


def test_an_explicit_journal_remembers_its_flight_dir(tmp_path):
    plan = small_plan()
    jp = tmp_path / "j.json"
    fd1, j1, _ = _open(tmp_path, plan, journal=str(jp))
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    fd2, j2, notes = _open(tmp_path, plan, journal=str(jp))
    assert fd2 == fd1 and j2.runs == 2 and "resuming" in notes[0]


def test_a_journal_whose_flight_dir_is_gone_still_resumes_its_progress(tmp_path):
    plan = small_plan()
    fd1, j1, _ = _open(tmp_path, plan)
    j1.mark_stroke_done(StrokeKey("P0", 0, 0))
    for p in fd1.iterdir():
        p.unlink()
    fd1.rmdir()
    fd2, j2, notes = _open(tmp_path, plan)
    assert fd2.is_dir() and j2.is_done(StrokeKey("P0", 0, 0)) and "gone" in notes[0]


def test_a_corrupt_state_journal_is_one_line_and_leaves_no_flight_dir(tmp_path):
    plan = small_plan()
    jp = state_journal(tmp_path / "state", "roof", plan_digest(plan), True)
    jp.parent.mkdir(parents=True)
    jp.write_text('{"version": 1, "plan_dig')
    with pytest.raises(JournalError, match="cannot be read") as ei:
        _open(tmp_path, plan)
    assert "\n" not in str(ei.value) and "--fresh" in str(ei.value)
    assert not (tmp_path / "flights").exists() or not any((tmp_path / "flights").iterdir())


def test_two_fresh_flights_in_one_second_get_two_dirs(tmp_path):
    plan = small_plan()
    a = locate_flight(mission_name="roof", plan=plan, sim=True, state_dir=tmp_path,
                      flights_root=tmp_path / "fl", stamp="20260101-000000")
    a.flight_dir.mkdir(parents=True)
    b = locate_flight(mission_name="roof", plan=plan, sim=True, state_dir=tmp_path,
                      flights_root=tmp_path / "fl", stamp="20260101-000000", fresh=True)
    assert b.flight_dir != a.flight_dir and b.flight_dir.name.endswith("-2")


def test_the_journal_flushes_before_it_writes(tmp_path):
    order: list[str] = []
    j = Journal.open(tmp_path / "j.json", small_plan())
    j.before_save.append(lambda: order.append("flush"))
    j.mark_stroke_done(StrokeKey("P0", 0, 0))
    assert order == ["flush"]


# ---- the logs of a resumed flight: every run, one time axis ----------------------------------
def _row(t: float) -> dict:
    return {"t": t, "phase": "clean", "panel": "P0", "stroke": "1", "pitch_err": 0.01}


def test_a_resumed_runs_logs_follow_the_earlier_runs_on_one_time_axis(tmp_path):
    log = ControlLog(tmp_path / "control.csv")
    ev = EventLog(tmp_path / "events.jsonl", append=False)
    for t in (0.0, 0.02, 50.0):
        log.write(_row(t))
    ev.write(50.5, "stroke_done", key="P0/0/0")
    log.close()
    ev.close()
    # the simulator's clock starts at 0 again; the kill left a torn row and a torn event
    with open(tmp_path / "control.csv", "a") as f:
        f.write("50.1,cle")
    with open(tmp_path / "events.jsonl", "a") as f:
        f.write('{"t": 50.6, "ki')
    off = continued_time(tmp_path, now=0.0)
    assert off == pytest.approx(50.5 + RUN_GAP_S)
    log = ControlLog(tmp_path / "control.csv", append=True, t_offset=off)
    ev = EventLog(tmp_path / "events.jsonl", append=True, t_offset=off)
    log.write(_row(0.0))
    log.write(_row(1.0))
    ev.write(1.0, "stroke_done", key="P0/0/1")
    log.close()
    ev.close()
    c = read_control_csv(tmp_path / "control.csv")
    assert c["t"].tolist() == pytest.approx([0.0, 0.02, 50.0, 51.5, 52.5])
    assert np.all(np.diff(c["t"]) > 0)
    keys = [e["key"] for e in read_events(tmp_path / "events.jsonl")
            if e["kind"] == "stroke_done"]
    assert keys == ["P0/0/0", "P0/0/1"]
    # a fresh run starts its logs empty
    ControlLog(tmp_path / "control.csv").close()
    EventLog(tmp_path / "events.jsonl", append=False).close()
    assert read_control_csv(tmp_path / "control.csv")["t"].size == 0
    assert read_events(tmp_path / "events.jsonl") == []


class _Record:
    """A contact record shaped like sim_bridge.arm_plant.ArmPlant's."""

    def __init__(self):
        self.rows: dict[str, list[tuple[float, ...]]] = {}

    def add(self, pid, t, x, y, f, duty=1.0):
        self.rows.setdefault(pid, []).append((t, x, y, f, duty))

    def contact_panels(self):
        return sorted(self.rows)

    def contact_path(self, pid):
        a = np.array(self.rows.get(pid, []), dtype=float).reshape(-1, 5)
        return {"t": a[:, 0], "x_s": a[:, 1], "y_s": a[:, 2], "force": a[:, 3],
                "duty": a[:, 4]}


def test_the_contact_stream_appends_what_is_new_and_every_run_is_kept(tmp_path):
    p = tmp_path / "contact.csv"
    rec = _Record()
    s = ContactStream(rec, p, append=False)
    rec.add("P,1", 1.0, 0.1, 0.2, 5.0)
    rec.add("P,1", 1.1, 0.2, 0.2, 5.0, duty=0.0)   # brush stopped: not cleaning
    s.flush()
    s.flush()                                       # nothing new: nothing written twice
    rec2 = _Record()                                # the next run: a new simulated world
    s2 = ContactStream(rec2, p, append=True, t_offset=100.0)
    rec2.add("P,1", 0.5, 0.3, 0.2, 6.0)
    s2.flush()
    ct = read_contact_csv(p)["P,1"]
    assert ct["t"].tolist() == pytest.approx([1.0, 1.1, 100.5])
    assert ct["force"].tolist() == pytest.approx([5.0, 0.0, 6.0])


def test_a_resumed_flight_with_every_stroke_done_writes_the_summary_without_flying(tmp_path):
    """Killed after its last stroke (on the way home), before its summary: the same command
    flies nothing (no simulator, no link) and writes the summary of every run; the flight is
    then finished and the next start is a new flight."""
    from companion.cli.fly import FlyConfig
    from companion.cli.fly.config import _report_if_all_done
    from companion.journal import iter_plan_strokes
    from helpers.flights import tiny_mission
    from mission.loader import load_mission
    from mission.planner import plan_mission

    mission = load_mission(tiny_mission(tmp_path, panels=1))
    plan = plan_mission(mission)
    fd, j, _ = _open(tmp_path, plan, name=mission.name)
    log = ControlLog(fd / "control.csv")
    for i in range(100):
        log.write({"t": i * 0.02, "phase": "clean", "panel": "T1", "stroke": "1",
                   "q1": 0.1, "q2": 0.2, "d_c": 0.05, "pitch_err": 0.001,
                   "battery_v": 16.0, "battery_a": 20.0, "motor_imbalance": 0.01})
    log.close()
    EventLog(fd / "events.jsonl", append=False).write(0.0, "start", run=1)
    keys = [k for k, *_ in iter_plan_strokes(plan)]
    for k in keys:
        j.mark_stroke_done(k)
    j.mark_panel("T1", "cleaned")
    j.mark_complete()
    fd2, j2, notes = _open(tmp_path, plan, name=mission.name)
    assert fd2 == fd and "resuming" in notes[0]
    cfg = FlyConfig(mission="m.yaml", sim=True)
    s = _report_if_all_done(cfg, mission, plan, fd2, j2, "sim")
    assert s is not None and s["completed"] is True and s["flown_this_run"] is False
    assert s["panels"][0]["strokes_done"] == s["panels"][0]["strokes_planned"] == len(keys)
    assert s["panels"][0]["status"] == "cleaned"
    assert json.loads((fd / "summary.json").read_text())["run"] == 2
    assert json.loads(j2.path.read_text())["finished"] is True
    fd3, j3, notes = _open(tmp_path, plan, name=mission.name)
    assert fd3 != fd and not j3.done and "finished" in notes[0]
    # with strokes left there is something to fly: nothing is written
    assert _report_if_all_done(cfg, mission, plan, fd3, j3, "sim") is None
