"""Run a real autopilot SITL and the companion in one fresh network namespace (the optional
real-autopilot tests): SITLs listen on every interface, ``unshare -n`` keeps them on loopback.
:func:`fly_beside_autopilot` is the whole run both tests make."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def run_in_netns(script: str, cwd: Path, timeout_s: float) -> None:
    """``bash -c script`` in a new network namespace with this tree on PYTHONPATH; after
    ``timeout_s`` the whole process group gets SIGTERM, then SIGKILL 10 s later."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")
    proc = subprocess.Popen(["unshare", "-n", "bash", "-c", script], cwd=cwd, env=env,
                            start_new_session=True)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        pass
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def read_or_empty(path: Path) -> str:
    """The file's text, or "" when the run did not write it."""
    return path.read_text(errors="replace") if path.exists() else ""


def fly_beside_autopilot(tmp_path: Path, mission: Path, connect: str, autopilot: str,
                         timeout_s: float, *, cwd: Path | None = None, wait: str = "",
                         fly_args: tuple[str, ...] = ()) -> dict[str, Any]:
    """Start the shell command ``autopilot`` in the background (in ``cwd``, default
    ``tmp_path``; its output to ``tmp_path/autopilot.log``), run ``wait`` (a shell line, e.g.
    until its port listens), then ``panelsweep fly mission --connect connect --hardware sim``
    with a 2 m take-off, ``--auto-resume`` and ``fly_args``, all in one fresh network namespace
    (:func:`run_in_netns`); the autopilot is SIGKILLed when the flight ends (a SITL waiting for
    JSON physics outlives a SIGTERM). Returns the record: ``rc`` (None if the flight never
    ended), ``out``, ``err``, ``autopilot`` (its log), ``fd`` (the flight dir) and ``summary``
    (None if not written)."""
    fd = tmp_path / "flight"
    fd.mkdir()
    summary = tmp_path / "summary.json"
    fly = [sys.executable, "-m", "companion", "fly", str(mission), "--connect", connect,
           "--hardware", "sim", "--takeoff-alt", "2", "--quiet", "--auto-resume",
           "--flight-dir", str(fd), "--journal", str(fd / "journal.json"),
           "--summary", str(summary), *fly_args]
    here, log = shlex.quote(str(cwd or tmp_path)), shlex.quote(str(tmp_path / "autopilot.log"))
    script = f"""
set -u
ip link set lo up
mkdir -p {here}
cd {here}
{autopilot} > {log} 2>&1 &
AP_PID=$!
trap 'kill -KILL $AP_PID 2>/dev/null; wait $AP_PID 2>/dev/null' EXIT TERM INT
cd {shlex.quote(str(tmp_path))}
{wait}
{shlex.join(fly)} > fly.out 2> fly.err
echo $? > fly.rc
"""
    run_in_netns(script, tmp_path, timeout_s)
    rc = read_or_empty(tmp_path / "fly.rc").strip()
    return {"rc": int(rc) if rc else None, "out": read_or_empty(tmp_path / "fly.out"),
            "err": read_or_empty(tmp_path / "fly.err"),
            "autopilot": read_or_empty(tmp_path / "autopilot.log"), "fd": fd,
            "summary": json.loads(summary.read_text()) if summary.exists() else None}
