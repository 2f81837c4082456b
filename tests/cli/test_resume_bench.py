"""bench/resume.py (issue 13): `fly --sim` killed with SIGKILL at random moments and resumed by
the same command until done, checked in every trial; and its checker finds what it must."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench" / "resume.py"


def _bench():
    spec = importlib.util.spec_from_file_location("resume_bench", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_a_few_kill_9_trials_all_pass_and_the_checker_catches_a_lost_or_twice_done_stroke(
        tmp_path):
    keep = tmp_path / "trials"
    # --quick: two-stroke panels (a kill falls before, during or after either stroke; the
    # resume logic is per stroke, so two of them show it), the trials and kills as given
    r = subprocess.run([sys.executable, str(BENCH), "--quick", "--trials", "2", "--kills", "2",
                        "--keep", str(keep)], capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "trials run 2, passed 2, failed 0" in r.stdout, r.stdout
    bench = _bench()
    trial = keep / "trial-001"
    ref = {"T1": 1.0}
    args = dict(kills=2, code=0, resumed_said=True)
    assert bench.check(trial, trial / "mission.yaml", ref, 1.0, **args) == []
    # a stroke done twice (logged twice), a stroke lost (not in the journal), no summary:
    # each one is a failed trial
    bad = tmp_path / "bad"
    shutil.copytree(trial, bad)
    (flight,) = (bad / "flights").iterdir()
    ev = flight / "events.jsonl"
    line = next(ln for ln in ev.read_text().splitlines() if '"stroke_done"' in ln)
    ev.write_text(ev.read_text() + line + "\n")
    assert any("stroke_done events" in p
               for p in bench.check(bad, bad / "mission.yaml", ref, 1.0, **args))
    shutil.rmtree(bad)
    shutil.copytree(trial, bad)
    (jp,) = (bad / "state" / "panelsweep" / "flights").glob("*.journal.json")
    j = json.loads(jp.read_text())
    j["done"] = j["done"][:-1]
    jp.write_text(json.dumps(j))
    assert any("journal strokes" in p
               for p in bench.check(bad, bad / "mission.yaml", ref, 1.0, **args))
    (bad / "summary.json").unlink()
    assert "no summary" in bench.check(bad, bad / "mission.yaml", ref, 1.0, **args)
    assert bench.check(trial, trial / "mission.yaml", ref, 1.0, kills=2, code=137,
                       resumed_said=True) == ["last run exit 137"]
