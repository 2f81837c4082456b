"""Journal: atomic, durable progress; resume after a kill with nothing done twice or skipped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from companion.journal import (
    Journal,
    JournalError,
    StrokeKey,
    atomic_write_text,
    iter_plan_strokes,
    plan_digest,
)
from helpers.journal import small_plan


def test_iter_skips_infeasible_and_orders():
    keys = [k for k, *_ in iter_plan_strokes(small_plan(3, 2, infeasible="P1"))]
    assert keys == [StrokeKey("P0", 0, 0), StrokeKey("P0", 0, 1), StrokeKey("P0", 1, 0),
                    StrokeKey("P0", 1, 1), StrokeKey("P2", 0, 0), StrokeKey("P2", 0, 1),
                    StrokeKey("P2", 1, 0), StrokeKey("P2", 1, 1)]


def test_digest_changes_with_plan():
    assert plan_digest(small_plan()) == plan_digest(small_plan())
    assert plan_digest(small_plan()) != plan_digest(small_plan(strokes=5))
    assert plan_digest(small_plan()) != plan_digest(small_plan(infeasible="P2"))


def test_roundtrip_and_resume(tmp_path: Path):
    plan = small_plan()
    path = tmp_path / "j.json"
    j = Journal.open(path, plan, "m")
    all_keys = j.remaining(plan)
    assert len(all_keys) == 24
    for k in all_keys[:5]:
        j.mark_stroke_done(k)
    j.mark_panel("P0", "cleaned")  # a panel over: its other strokes are not remaining
    j2 = Journal.open(path, plan, "m")
    assert j2.runs == 2
    assert j2.done == all_keys[:5]
    assert j2.remaining(plan) == [k for k in all_keys if k.panel_id != "P0"]
    with pytest.raises(JournalError, match="already journalled"):
        j2.mark_stroke_done(all_keys[0])


def test_refuses_other_plan_and_corrupt(tmp_path: Path):
    path = tmp_path / "j.json"
    Journal.open(path, small_plan(), "m")
    with pytest.raises(JournalError, match="another plan"):
        Journal.open(path, small_plan(strokes=3), "m")
    fresh = Journal.open(path, small_plan(strokes=3), "m", fresh=True)
    assert fresh.done == [] and fresh.runs == 1
    path.write_text("{not json")
    with pytest.raises(JournalError, match="cannot be read"):
        Journal.open(path, small_plan(), "m")


def test_atomic_write_leaves_no_temp(tmp_path: Path):
    p = tmp_path / "sub" / "x.json"
    atomic_write_text(p, "a")
    atomic_write_text(p, "b")
    assert p.read_text() == "b"
    assert [f.name for f in p.parent.iterdir()] == ["x.json"]


_WORKER = textwrap.dedent("""
    import sys, time
    from types import SimpleNamespace
    sys.path.insert(0, {root!r})
    sys.path.insert(0, {tests!r})
    from companion.journal import Journal
    from helpers.journal import small_plan
    plan = small_plan()
    j = Journal.open(sys.argv[1], plan, "m")
    log = open(sys.argv[2], "a")
    for k in j.remaining(plan):
        log.write(f"start {{k}}\\n"); log.flush()
        time.sleep(0.02)            # "brushing"
        j.mark_stroke_done(k)
        log.write(f"done {{k}}\\n"); log.flush()
""")


def test_kill_and_restart_does_every_stroke_once(tmp_path: Path):
    """SIGKILL a worker at arbitrary points, restart it until done: the journalled strokes are
    exactly the plan's, in order, none twice; only a stroke cut off by a kill is started again."""
    root = str(Path(__file__).resolve().parents[2])
    script = tmp_path / "w.py"
    tests = str(Path(__file__).absolute().parents[1])   # tests/, where helpers/ is
    script.write_text(_WORKER.format(root=root, tests=tests))
    jpath, log = tmp_path / "j.json", tmp_path / "log.txt"
    kills = 0
    for extra in (3, 5, 4, 6):  # kill once `extra` more strokes have started
        n0 = len(log.read_text().splitlines()) if log.exists() else 0
        proc = subprocess.Popen([sys.executable, str(script), str(jpath), str(log)],
                                env={**os.environ, "PYTHONPATH": root})
        t_end = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < t_end:
            lines = log.read_text().splitlines() if log.exists() else []
            if sum(ln.startswith("start") for ln in lines[n0:]) >= extra:
                break
            time.sleep(0.005)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait()
    subprocess.run([sys.executable, str(script), str(jpath), str(log)], check=True,
                   env={**os.environ, "PYTHONPATH": root}, timeout=60)
    data = json.loads(jpath.read_text())
    plan_keys = [str(k) for k, *_ in iter_plan_strokes(small_plan())]
    done = [str(StrokeKey.from_list(v)) for v in data["done"]]
    assert done == plan_keys
    events = [ln.split() for ln in log.read_text().splitlines()]
    done_lines = [k for e, k in events if e == "done"]
    assert len(done_lines) == len(set(done_lines))  # nothing finished twice
    for key in plan_keys:  # a stroke started again only if its earlier start was cut off
        idx = [i for i, (e, k) in enumerate(events) if k == key and e == "start"]
        assert idx, f"{key} never started"
        for i in idx[:-1]:
            assert events[i + 1] != ["done", key]
    assert data["runs"] >= 2
    assert kills >= 1
