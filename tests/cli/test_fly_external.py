"""`panelsweep fly --connect URL --hardware sim` against a separately started simulator.

The simulated autopilot runs as its own process (`panelsweep sim`, as ArduPilot SITL would) and
the companion connects to it over loopback UDP with the standalone simulated arm, so the whole
real-flight path (link, heartbeats, message intervals, GUIDED set-points, the journal, the
summary with the contact path estimated from the plan) runs between two processes on the wall
clock. The simulator runs at 3x wall speed to keep the test short: the companion's own phases
(slider homing, arm stow, strokes) are timed by its wall clock and dominate the run anyway.
Also: `--hardware pi` on a machine without a Pi ends in one line naming what is missing.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.link import read_tlog
from companion.summary import read_events
from helpers.flights import LOW_RTL, PANEL, TINY

ROOT = Path(__file__).resolve().parents[2]

# one panel of two strokes (the narrowest a 0.10 m brush cleans) on the tiny mission's site
MISSION = (TINY.replace("name: tiny", "name: external")
           + PANEL.format(pid="E1", east=1.0, w=0.10, length=0.15))


def _cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "companion", *args], cwd=ROOT, **kw)


def _bound_port(err_path: Path, proc: subprocess.Popen, timeout_s: float = 30.0) -> int:
    """The UDP port the simulator bound (it prints `udpin URL -> HOST:PORT` on stderr)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        m = re.search(r"udpin \S+ -> 127\.0\.0\.1:(\d+)", err_path.read_text())
        if m:
            return int(m.group(1))
        assert proc.poll() is None, f"simulator exited: {err_path.read_text()}"
        time.sleep(0.1)
    raise AssertionError(f"simulator did not report its port: {err_path.read_text()}")


@pytest.mark.slow
def test_fly_against_an_external_simulator_process(tmp_path: Path):
    mission = tmp_path / "external.yaml"
    mission.write_text(MISSION)
    fd = tmp_path / "flight"
    out = tmp_path / "summary.json"
    sim_err = tmp_path / "sim.err"
    with open(sim_err, "w") as err:
        # the test flights' low RTL (helpers.flights.LOW_RTL) on the simulator's own --param
        sim = _cli("sim", "--world", str(mission), "--listen", "udpin:127.0.0.1:0",
                   "--speedup", "3", *(a for it in LOW_RTL["arducopter"] for a in ("--param", it)),
                   stdout=subprocess.DEVNULL, stderr=err, text=True)
    try:
        port = _bound_port(sim_err, sim)
        fly = _cli("fly", str(mission), "--connect", f"udpout://127.0.0.1:{port}",
                   "--hardware", "sim", "--takeoff-alt", "2", "--quiet", "--no-plots",
                   "--flight-dir",
                   str(fd), "--journal", str(fd / "journal.json"), "--summary", str(out),
                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            f_out, f_err = fly.communicate(timeout=900)   # a hang guard, not a bound
        finally:
            if fly.poll() is None:
                fly.kill()
                fly.communicate()
        assert fly.returncode == 0, f_err[-3000:]
        assert sim.poll() is None, "the simulator must outlive the flight"
        sim.send_signal(signal.SIGTERM)   # stops cleanly: counters printed, exit 0
        sim.wait(timeout=20)
        assert sim.returncode == 0, sim_err.read_text()[-2000:]
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    s_err = sim_err.read_text()
    rx = int(re.search(r"done: (\d+) messages in, (\d+) malformed", s_err).group(1))
    assert rx > 100
    assert "panels: 1 cleaned (of 1)" in f_out

    # the summary: a real-flight summary, cleaned from the plan's brush path
    s = json.loads(out.read_text())
    assert s["completed"] is True and s["sim"] is False and s["ended_by"] == "rtl"
    assert s["contact_source"] == "estimate"
    assert s["panels_cleaned"] == 1 and s["panels_skipped"] == 0 and s["faults"] == {}
    (p,) = s["panels"]
    assert p["id"] == "E1" and p["status"] == "cleaned"
    assert p["strokes_done"] == p["strokes_planned"] == 2
    assert p["cleaned_fraction"] > 0.95
    assert json.loads((fd / "summary.json").read_text())["completed"] is True

    # the journal and the events: every stroke once, through every phase of the mission
    ev = read_events(fd / "events.jsonl")
    done = [e["key"] for e in ev if e["kind"] == "stroke_done"]
    assert done == ["E1/0/0", "E1/0/1"]
    phases = [e["phase"] for e in ev if e["kind"] == "phase"]
    for ph in ("wait_vehicle", "takeoff", "transit", "approach", "settle", "clean", "retract",
               "return", "done"):
        assert ph in phases, (ph, phases)
    j = json.loads((fd / "journal.json").read_text())
    assert j["done"] == [["E1", 0, 0], ["E1", 0, 1]] and j["complete"] is True

    # the MAVLink record: armed in GUIDED, took off, RTL, back on the ground
    msgs = [m for m in read_tlog(fd / "flight.tlog") if m.get_srcComponent() == 1]
    hbs = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    armed = [m for m in hbs if m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED]
    assert armed and {4, 6} <= {m.custom_mode for m in armed}   # GUIDED and RTL, armed
    alts = [m.relative_alt / 1000 for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    assert max(alts) > 1.8
    assert alts[-1] < 0.3
    ess = [m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE"]
    assert ess[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_hardware_pi_without_a_pi_is_one_line_naming_what_is_missing(tmp_path: Path, capsys):
    from companion.cli import main

    mission = tmp_path / "external.yaml"
    mission.write_text(MISSION)
    t0 = time.monotonic()
    # nothing listens on the URL: the machine is checked before the link is waited for, so the
    # run ends well inside the link's wait (60 s here: long enough that loading and planning
    # on a loaded machine never come near it, and a run that waited would take all of it)
    rc = main(["fly", str(mission), "--connect", "udpout://127.0.0.1:9", "--hardware", "pi",
               "--connect-timeout", "60", "--quiet", "--flight-dir", str(tmp_path / "f"),
               "--journal", str(tmp_path / "j.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert time.monotonic() - t0 < 60
    assert "waiting for the autopilot" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("panelsweep: error: --hardware pi: ")
    # this machine: no GPIO device (or, without the pi extra installed, the libraries)
    assert "/dev/gpiochip" in lines[0] or "pip install" in lines[0], lines[0]
    assert "--hardware sim" in lines[0]
    assert not (tmp_path / "f").exists() and not (tmp_path / "j.json").exists()


def test_no_heartbeat_says_what_it_waits_for_and_leaves_no_flight_dir(tmp_path: Path):
    """`--connect` to a port where nothing answers: the wait is announced at once with the URL
    and counted down; the run ends in one error line (exit 2) and leaves no flight directory."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION)
    fdir = tmp_path / "flight"
    url = f"udpin://127.0.0.1:{port}"
    p = _cli("fly", str(mission), "--connect", url, "--hardware", "sim", "--flight-dir",
             str(fdir), "--journal", str(tmp_path / "j.json"), "--connect-timeout", "12",
             "--quiet", stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _out, err = p.communicate(timeout=120)
    lines = err.splitlines()
    assert p.returncode == 2, err
    assert lines[0] == f"panelsweep: waiting for the autopilot's heartbeat on {url} (12 s)"
    assert f"panelsweep: still waiting for {url}: 7 s left" in lines
    assert "no autopilot HEARTBEAT within 12 s" in lines[-1]
    assert not fdir.exists()


def test_no_heartbeat_with_the_default_paths_leaves_no_flight_dir_nor_journal(tmp_path: Path):
    """The same with the state directory's journal (resume by default): a run that never
    reached the autopilot leaves neither a flight directory nor a journal to resume."""
    import os
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION)
    p = subprocess.Popen([sys.executable, "-m", "companion", "fly", str(mission), "--connect",
                          f"udpin://127.0.0.1:{port}", "--hardware", "sim",
                          "--connect-timeout", "2", "--quiet"], cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(ROOT)},
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _out, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    assert not (tmp_path / "flights").exists() or not any((tmp_path / "flights").iterdir())
    state = Path(os.environ["XDG_STATE_HOME"]) / "panelsweep" / "flights"
    assert not state.exists() or not list(state.glob("*.journal.json"))
