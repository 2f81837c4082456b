"""Kill -9 at random moments: `panelsweep fly --sim` resumed until the mission is done.

Each trial flies a small mission (one or more 0.30 × 0.25 m panels, the tests' tiny mission;
``--quick``: one trial with one kill, the panels 0.10 m wide, two strokes each, and the test
flights' low RTL, ``--sim-param RTL_ALT=300 --sim-param RTL_LOIT_TIME=0``)
with the same command line every time, in its own working and state directory: the process is
sent SIGKILL at a random wall-clock moment, started again with the same command (which resumes
the mission: companion/flightdir.py), killed again, and so on up to ``--kills`` times, then left
to finish. Checked in every trial:

* the last run exits 0 and writes its summary; every resumed run said it was resuming;
* no stroke lost or done twice: the journal's strokes are the plan's, in order, each once;
  every ``stroke_done`` event of the flight's (appended) event log is a journalled stroke and
  appears at most once (a kill between the journal write and the log line leaves none);
* the summary is complete: each panel cleaned, ``strokes_done`` = planned, the service's
  runs counted, and each panel's cleaned fraction at least the uninterrupted reference
  flight's minus ``--tolerance`` (a kill mid-stroke brushes part of a stroke twice, so a
  resumed flight may clean more, never less);
* one flight directory for all runs.

    nice -n 10 /work/venv/bin/python bench/resume.py --trials 100 [--panels 1] [--kills 3]
        [--budget-s S] [--keep DIR] [--quick]

One trial costs one to two flights of the mission (about 1.5 CPU minutes per flight of one
panel here): 100 trials are hours of CPU on a 2-core machine shared with others.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.journal import StrokeKey, iter_plan_strokes  # noqa: E402
from companion.summary import read_events  # noqa: E402

MISSION = """\
name: resume-bench
origin: {{lat: 24.4539, lon: 54.3773}}
airframe: f550
cleaning:
  passes: 1
  stroke_speed_m_s: max
  hover_offset_y_m: auto
  hover_offset_z_m: auto
  transit_alt_m: 3.0
panels:
{panels}"""
PANEL = """\
  - id: T{i}
    corner: {{east_m: {east}, north_m: 2.0, up_m: 0.3}}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: {w}
    length_m: 0.25
"""


def write_mission(d: Path, panels: int, narrow: bool = False) -> Path:
    """The tiny mission; ``narrow``: every panel 0.10 m wide (two strokes: one before a kill,
    one after it, is all a resume needs)."""
    text = MISSION.format(panels="".join(
        PANEL.format(i=i + 1, east=1.0 + 0.6 * i,
                     w=0.10 if narrow else (0.30 if i == 0 else 0.20))
        for i in range(panels)))
    d.mkdir(parents=True, exist_ok=True)
    p = d / "mission.yaml"
    p.write_text(text)
    return p


#: --quick: the test flights' low RTL (tests/helpers/flights.py LOW_RTL): return at the
#: mission's 3 m, no loiter over home, instead of ArduCopter's 15 m and 5 s
LOW_RTL_ARGS = ["--sim-param", "RTL_ALT=300", "--sim-param", "RTL_LOIT_TIME=0"]


def command(mission: Path, quick: bool = False) -> list[str]:
    exe = str(Path(sys.executable).with_name("panelsweep"))
    # --no-plots: the trials check the journal, the events and the summary, not the PNGs
    return ["nice", "-n", "10", exe, "fly", "--sim", str(mission), "--quiet", "--no-plots",
            "--takeoff-alt", "2", *(LOW_RTL_ARGS if quick else []), "--summary",
            "summary.json"]


def env_for(d: Path) -> dict[str, str]:
    return {**os.environ, "XDG_STATE_HOME": str(d / "state"), "MAVLINK20": "1",
            "PYTHONPATH": str(ROOT)}


def reference(d: Path, panels: int, narrow: bool = False) -> tuple[dict[str, float], float]:
    """One uninterrupted flight: cleaned fraction per panel, wall seconds."""
    m = write_mission(d, panels, narrow)
    t0 = time.monotonic()
    r = subprocess.run(command(m, narrow), cwd=d, env=env_for(d), capture_output=True, text=True,
                       timeout=1800)
    wall = time.monotonic() - t0
    if r.returncode != 0:
        raise SystemExit(f"reference flight failed ({r.returncode}): {r.stderr[-2000:]}")
    s = json.loads((d / "summary.json").read_text())
    return {p["id"]: p["cleaned_fraction"] for p in s["panels"]}, wall


def trial(d: Path, panels: int, kills: int, wall_ref: float, rng: random.Random,
          ref: dict[str, float], tol: float, narrow: bool = False) -> dict[str, object]:
    m = write_mission(d, panels, narrow)
    cmd, env = command(m, narrow), env_for(d)
    killed_at: list[float] = []
    resumed_said: list[bool] = []
    t0 = time.monotonic()
    code = None
    for run in range(kills + 1):
        err = d / f"stderr-{run + 1}.txt"
        with open(err, "w") as ef:
            p = subprocess.Popen(cmd, cwd=d, env=env, stdout=subprocess.DEVNULL, stderr=ef,
                                 start_new_session=True)
            try:
                if run < kills:
                    at = rng.uniform(0.05, 1.0) * wall_ref
                    try:
                        code = p.wait(timeout=at)
                    except subprocess.TimeoutExpired:
                        os.killpg(p.pid, signal.SIGKILL)   # the process and nice's child
                        p.wait()
                        killed_at.append(round(at, 1))
                        if _finished(d):
                            # killed after the flight was over (summary written, journal
                            # finished: the same command would fly a new flight): done
                            code = 0
                            break
                        continue
                else:
                    code = p.wait(timeout=1800)
            finally:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
        if run > 0:
            resumed_said.append("resuming" in err.read_text())
        break
    wall = time.monotonic() - t0
    problems = check(d, m, ref, tol, kills=len(killed_at), code=code,
                     resumed_said=all(resumed_said))
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() \
        else {}
    return {"kills": killed_at, "runs": int(summary.get("service_runs", 0)),
            "wall_s": round(wall, 1),
            "cover": {p["id"]: p["cleaned_fraction"] for p in summary.get("panels", [])},
            "problems": problems}


def _finished(d: Path) -> bool:
    """The trial's flight is over: its journal says finished (its summary is written)."""
    for p in (d / "state" / "panelsweep" / "flights").glob("*.journal.json"):
        try:
            return bool(json.loads(p.read_text()).get("finished"))
        except ValueError:
            return False
    return False


def check(d: Path, mission: Path, ref: dict[str, float], tol: float, *, kills: int,
          code: int | None, resumed_said: bool) -> list[str]:
    """What is wrong with the trial in ``d`` (module docstring); [] when nothing."""
    from mission.loader import load_mission
    from mission.planner import plan_mission

    problems: list[str] = []
    if code != 0:
        problems.append(f"last run exit {code}")
    if not resumed_said:
        problems.append("a resumed run did not say it resumed")
    flights = sorted((d / "flights").iterdir()) if (d / "flights").exists() else []
    if len(flights) != 1:
        problems.append(f"{len(flights)} flight dirs")
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() \
        else {}
    if not summary:
        problems.append("no summary")
    plan = plan_mission(load_mission(mission))
    planned = [str(k) for k, *_ in iter_plan_strokes(plan)]
    journals = list((d / "state" / "panelsweep" / "flights").glob("*.journal.json"))
    done: list[str] = []
    if len(journals) == 1:
        j = json.loads(journals[0].read_text())
        done = [str(StrokeKey.from_list(v)) for v in j["done"]]
        if not j.get("finished"):
            problems.append("journal not finished")
    else:
        problems.append(f"{len(journals)} journals")
    if done != planned:
        problems.append(f"journal strokes {done} != planned {planned}")
    logged = [e["key"] for e in read_events(flights[0] / "events.jsonl")
              if e.get("kind") == "stroke_done"] if flights else []
    if len(logged) != len(set(logged)) or not set(logged) <= set(planned):
        problems.append(f"stroke_done events {logged}")
    for pan in summary.get("panels", []):
        if pan["status"] != "cleaned" or pan["strokes_done"] != pan["strokes_planned"]:
            problems.append(f"panel {pan['id']}: {pan['status']} "
                            f"{pan['strokes_done']}/{pan['strokes_planned']}")
        if pan["cleaned_fraction"] < ref.get(pan["id"], 1.0) - tol:
            problems.append(f"panel {pan['id']}: cleaned {pan['cleaned_fraction']:.3f} < "
                            f"reference {ref[pan['id']]:.3f} - {tol}")
    runs = int(summary.get("service_runs", 0))
    if summary and not 1 <= runs <= kills + 1:
        problems.append(f"service_runs {runs} with {kills} kills")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=None, help="default 3 (--quick: 1)")
    ap.add_argument("--panels", type=int, default=1)
    ap.add_argument("--kills", type=int, default=None,
                    help="kills per trial (then it finishes); default 3 (--quick: 1)")
    ap.add_argument("--tolerance", type=float, default=0.02,
                    help="cleaned fraction below the reference that still passes")
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--keep", metavar="DIR", default=None, help="keep the trials' files here")
    ap.add_argument("--budget-s", type=float, default=None, metavar="S",
                    help="start no trial after S wall seconds (the count run is printed)")
    ap.add_argument("--quick", action="store_true",
                    help="two-stroke panels, the tests' low RTL, one trial, one kill (unless "
                         "given)")
    a = ap.parse_args(argv)
    if a.trials is None:
        a.trials = 1 if a.quick else 3
    if a.kills is None:
        a.kills = 1 if a.quick else 3
    rng = random.Random(a.seed)
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="resume-bench-"))
    base.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    ref, wall_ref = reference(base / "reference", a.panels, a.quick)
    print(f"reference (uninterrupted): cleaned {ref}, {wall_ref:.0f} s wall")
    passed = 0
    run = 0
    for n in range(a.trials):
        if a.budget_s is not None and time.monotonic() - t_start > a.budget_s:
            print(f"budget of {a.budget_s:.0f} s spent: stopping after {run} trials")
            break
        run += 1
        r = trial(base / f"trial-{n + 1:03d}", a.panels, a.kills, wall_ref, rng, ref,
                  a.tolerance, a.quick)
        ok = not r["problems"]
        if ok and not r["kills"]:
            # never killed: one whole flight at today's load; later kill times scale to it
            # (under a falling load a fixed scale lets the flights finish before any kill)
            wall_ref = float(r["wall_s"])
        passed += ok
        print(f"trial {n + 1:3d}: {'pass' if ok else 'FAIL'}  killed at {r['kills']} s, "
              f"{r['runs']} runs, {r['wall_s']:.0f} s wall, cleaned {r['cover']}"
              + ("" if ok else f"  {r['problems']}"), flush=True)
    total = time.monotonic() - t_start
    print(f"trials run {run}, passed {passed}, failed {run - passed}; "
          f"{total:.0f} s wall in all (files: {base})")
    return 0 if passed == run else 1


if __name__ == "__main__":
    raise SystemExit(main())
